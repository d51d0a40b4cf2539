"""`zennav up`: the whole stack as separate processes, on the paper scenario, to the goal."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from zennav.scenario import load_scenario

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"


def run_up(args: list[str], timeout: float) -> subprocess.CompletedProcess[str]:
    # `zennav up` stops its own children in a finally; the timeout here kills only a hung up.
    return subprocess.run(
        [sys.executable, "-m", "zennav", "up", *args],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_up_drives_the_paper_scenario_to_the_goal(tmp_path: Path) -> None:
    cfg = tmp_path / "stack.yaml"
    # 3x real time: fast, with room for a loaded machine (a command older than 0.5 s of sim
    # time stops the robot, which is under 0.2 s of wall time here).
    cfg.write_text(f"robot: itest\nscenario: {SCENARIO}\nspeedup: 3.0\ntimeout: 80.0\n")
    out = tmp_path / "out"
    r = run_up(
        ["--config", str(cfg), "--headless", "--until-goal", "--json", "--out", str(out)], 110.0
    )
    assert r.returncode == 0, r.stderr[-3000:]
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert doc["reached"] is True
    assert doc["collisions"] == 0
    # Sim time: the fusion goes round the cup by the east side (~45 s) or, when the mover
    # holds it up there, by the west (~100 s); either way within the scenario's own timeout.
    assert 20.0 < doc["time_s"] < load_scenario(SCENARIO).timeout
    services = doc["services"]
    assert set(services) == {
        "map_server",
        "global_planner",
        "keypoint_manager",
        "local_planner",
        "world_sim",
    }
    pids = [s["pid"] for s in services.values()]
    assert len(set(pids)) == len(pids)
    assert all(isinstance(p, int) for p in pids)
    assert all(s["restarts"] == 0 for s in services.values())
    assert doc["recording"] is None
    assert doc["rerun"] is None
    assert json.loads((out / "summary.json").read_text()) == doc
    for name in services:
        assert "stopped" in (out / "logs" / f"{name}.log").read_text()
    # Replanning end to end: the unknown obstacle on the first path is sensed, the key-point
    # manager reports the path blocked, and the global planner replans on the updated grid;
    # the robot still reached the goal (above).
    assert "blocked new obstacle" in (out / "logs" / "keypoint_manager.log").read_text()
    replans = [
        line
        for line in (out / "logs" / "global_planner.log").read_text().splitlines()
        if "replan:" in line
    ]
    assert replans
    assert any(": ok," in line for line in replans)


def test_a_bad_config_stops_up_before_it_starts_anything(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(f"scenario: {SCENARIO}\nspeedupp: 5\n")
    r = run_up(["--config", str(cfg), "--until-goal", "--json"], 30.0)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "unknown key 'speedupp'" in lines[0]
    assert r.stdout == ""


def test_an_unknown_service_is_a_config_error(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(f"scenario: {SCENARIO}\nservices: [map_server, teleporter]\n")
    r = run_up(["--config", str(cfg)], 30.0)
    assert r.returncode == 2
    assert "teleporter" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
