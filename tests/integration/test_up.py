"""`zennav up`: the whole stack as separate processes over real Zenoh on loopback, to the goal;
and a bad stack config stopping it before it starts anything."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader

from common.kinematics import RobotParams
from common.stack import endpoint, free_port_base
from common.topics import REGISTRY
from sim.scenario import load_scenario

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
PAPER_MAP = REPO_ROOT / "maps" / "paper_fusion.yaml"  # its known map
SERVICES = [
    "map_server",
    "global_planner",
    "keypoint_manager",
    "local_planner",
    "world_sim",
    "recorder",
]


def write_stack(path: Path, **overrides: Any) -> Path:
    """A stack config of the whole sim on this host; ``overrides`` replace top-level keys (a
    value None removes the key)."""
    doc: dict[str, Any] = {
        "namespace": "itest",
        "time_base": "sim",
        "services": list(SERVICES),
        "robot": {},
        "map_server": {"map": str(PAPER_MAP)},
        "global_planner": {},
        "keypoint_manager": {},
        "local_planner": {},
        "world_sim": {"scenario": str(SCENARIO)},
        "recorder": {"out": str(path.parent / "recordings" / "r-{time}.mcap")},  # without --out
    }
    for key, value in overrides.items():
        if value is None:
            doc.pop(key, None)
        else:
            doc[key] = value
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def run_up(
    args: list[str], timeout: float, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    # `zennav up` stops its own children in a finally; the timeout here kills only a hung up.
    return subprocess.run(
        [sys.executable, "-m", "zennav", "up", *args],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_up_drives_the_paper_scenario_to_the_goal(tmp_path: Path, rrd_reader: Any) -> None:
    # 3x real time: fast, with room for a loaded machine (a command older than 0.5 s of sim
    # time stops the robot, which is under 0.2 s of wall time here). The point-robot route
    # (the paper's costmap) runs into the scenario's unknown obstacles, so this run also
    # replans end to end; the robot-sized default passes beside them.
    cfg = write_stack(
        tmp_path / "stack.yaml",
        world_sim={"scenario": str(SCENARIO), "speedup": 3.0},
        global_planner={"costmap": "paper"},
        timeout=80.0,
        services=[*SERVICES, "rerun_sink"],
        rerun_sink={},
    )
    out = tmp_path / "out"
    r = run_up(
        ["--config", str(cfg), "--headless", "--until-goal", "--json", "--out", str(out)], 110.0
    )
    assert r.returncode == 0, r.stderr[-3000:]
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(doc) == {
        "reached",
        "collisions",
        "time_s",
        "goal",
        "services",
        "cross_track",
        "vehicle",
        "recording",
        "rerun",
    }
    assert doc["vehicle"] is None  # no MAVLink bridge in this stack
    assert doc["reached"] is True
    assert doc["collisions"] == 0
    track = doc["cross_track"]  # from the planned path: the DWA's detours round the unknown
    assert set(track) == {"max_m", "p95_m", "mean_m"}
    assert 0.0 < track["mean_m"] <= track["p95_m"] <= track["max_m"] < 3.0
    # Sim time: the fusion goes round the cup by the east side (~45 s) or, when the mover
    # holds it up there, by the west (~100 s); either way within the scenario's own timeout.
    assert 20.0 < doc["time_s"] < load_scenario(SCENARIO).timeout(RobotParams())
    goal = doc["goal"]
    assert isinstance(goal["id"], int)
    assert 0 < goal["id"] < 2**31
    assert goal["state"] in ("succeeded", "active")  # the sim may say "reached" first
    assert goal["reason"] == ""
    services = doc["services"]
    assert set(services) == {*SERVICES, "rerun_sink"}
    pids = [s["pid"] for s in services.values()]
    assert len(set(pids)) == len(pids)
    assert all(isinstance(p, int) for p in pids)
    assert all(s["restarts"] == 0 for s in services.values())
    assert all(s["state"] == "ready" for s in services.values())
    assert doc["recording"] == str(out / "recording.mcap")
    assert f"zennav up: recording to {out / 'recording.mcap'}" in r.stderr
    # --headless: the rerun_sink's .rrd in --out, which rerun reads and which holds the view
    rrd = out / "rerun.rrd"
    assert doc["rerun"] == str(rrd.resolve())
    rrd_reader.verify(rrd)
    rows = rrd_reader.entities(rrd)
    for entity in ("/world/map", "/world/path/key_points", "/world/robot", "/world/scan"):
        assert rows.get(entity, 0) > 0, (entity, sorted(rows))
    assert rows["/world/robot"] > 100  # ~45 s of poses at 20 Hz, throttled to 20 Hz
    assert "/plots/v" in rows
    assert "/world/candidates" in rows
    # it ends by saying where the run is: the recording, the .rrd and a figure of the drive
    assert (out / "drive.png").stat().st_size > 10_000
    rerun = Path(sys.executable).parent / "rerun"  # the full path: no venv to activate
    assert f"zennav up:   rerun      {rrd.resolve()} (open: {rerun} {rrd.resolve()})" in r.stderr
    assert f"zennav up:   figure     {out / 'drive.png'}" in r.stderr
    assert json.loads((out / "summary.json").read_text()) == doc
    check_recording(out / "recording.mcap")
    for name in services:
        assert "stopped" in (out / "logs" / f"{name}.log").read_text()
    # progress once a second on stderr, with the distance to the goal
    progress = [line for line in r.stderr.splitlines() if line.startswith("zennav up: t=")]
    assert len(progress) >= 5
    assert all(" dist " in line and " speed " in line for line in progress)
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
    assert any(re.search(r": ok\b", line) for line in replans)


def check_recording(path: Path) -> None:
    """The run's recording, finished on SIGTERM: a channel per key the stack published, every
    reliable key complete by its sequence numbers, and the Foxglove views."""
    info = subprocess.run(
        [sys.executable, "-m", "zennav", "info", str(path), "--json"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60.0,
        check=False,
    )
    assert info.returncode == 0, info.stderr
    channels = {c["topic"]: c for c in json.loads(info.stdout)["channels"]}
    for topic in ("map", "pose", "cmd_vel", "scan", "path", "goal", "goal_status", "clock"):
        assert channels[topic]["count"] > 0, topic
    for name in SERVICES:
        if name != "recorder":  # its own status may end with the recording
            assert channels[f"status/{name}"]["count"] > 0, name
    for view in ("view/map", "view/pose", "view/tf", "view/scan", "view/path", "view/robot"):
        assert channels[view]["count"] > 0, view
    reliable = {t.name for t in REGISTRY if t.delivery == "reliable"}
    for topic, c in channels.items():
        if topic.split("/")[0] in reliable and not topic.startswith("view/"):
            assert c["missing"] == 0, (topic, c)
    # the Foxglove app opens it: JSON messages with JSON Schemas
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert {ch.message_encoding for ch in summary.channels.values()} == {"json"}
    assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}


def test_up_with_explicit_endpoints_reaches_the_config_goal(tmp_path: Path) -> None:
    """endpoints given: the children read theirs from the file; up listens on "up"."""
    base = free_port_base(len(SERVICES) + 1)
    eps = {"up": endpoint(base)} | {n: endpoint(base + 1 + i) for i, n in enumerate(SERVICES)}
    cfg = write_stack(
        tmp_path / "stack.yaml",
        namespace="itest-eps",
        endpoints=eps,
        goal=[4.5, 1.5],  # 3 m east of the start, in the open
        world_sim={"scenario": str(SCENARIO), "speedup": 3.0},
        timeout=60.0,
    )
    out = tmp_path / "out"
    r = run_up(["--config", str(cfg), "--until-goal", "--json", "--out", str(out)], 90.0)
    assert r.returncode == 0, r.stderr[-3000:]
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert doc["reached"] is True
    assert doc["collisions"] == 0
    assert 0.0 < doc["time_s"] < 30.0
    for name in SERVICES:
        log = (out / "logs" / f"{name}.log").read_text()
        assert f"listen {eps[name]}," in log, name  # its own endpoint, from the file


def one_line_exit_2(r: subprocess.CompletedProcess[str], cfg: Path, *words: str) -> str:
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("zennav: error: ")
    assert str(cfg) in lines[0]
    for w in words:
        assert w in lines[0], lines[0]
    assert r.stdout == ""
    return lines[0]


BAD_CONFIGS: dict[str, tuple[dict[str, Any], tuple[str, ...]]] = {
    "missing key": ({"robot": None}, ("missing key 'robot'",)),
    "unknown launch key": ({"speedup": 3.0}, ("unknown key 'speedup'",)),
    "unknown service": (
        {"services": [*SERVICES, "teleporter"], "teleporter": {}},
        ("services", "'teleporter'"),
    ),
    "service without its section": ({"local_planner": None}, ("local_planner",)),
    "unknown key in a section": (
        {"world_sim": {"scenario": str(SCENARIO), "speedupp": 5}},
        ("world_sim", "unknown key 'speedupp'"),
    ),
    "bad value in a section": (
        {"global_planner": {"algorithm": "dijkstra"}},
        ("global_planner.algorithm",),
    ),
    "a required section key": ({"world_sim": {"speedup": 2.0}}, ("world_sim", "'scenario'")),
    "map_server without a map": ({"map_server": {}}, ("map_server", "'map'")),
    "map_server given a scenario": (
        {"map_server": {"scenario": str(SCENARIO)}},
        ("map_server", "unknown key 'scenario'"),
    ),
    "a missing map file": ({"map_server": {"map": "nope.yaml"}}, ("map_server.map", "nope.yaml")),
    "a blocked goal": ({"goal": [2.5, 17.5]}, ("goal",)),
    "a missing scenario file": (
        {"world_sim": {"scenario": "nope.yaml"}},
        ("world_sim.scenario", "nope.yaml"),
    ),
    "a sensors-only sim on sim time": (
        {"world_sim": {"scenario": str(SCENARIO), "sensors_only": True}},
        ("world_sim", "sensors_only: true needs time_base: wall"),
    ),
    "a vehicle that is no simulation": (
        {"vehicle": {"module": "os.path"}},
        (".vehicle: module must be a module of the sim package",),
    ),
    "a missing vehicle module": (
        {"vehicle": {"module": "sim.nope"}},
        ("vehicle.module", "no module 'sim.nope'"),
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_a_bad_config_stops_up_before_it_starts_anything(tmp_path: Path, case: str) -> None:
    overrides, words = BAD_CONFIGS[case]
    cfg = write_stack(tmp_path / "bad.yaml", **overrides)
    run = tmp_path / "run"
    run.mkdir()
    out = tmp_path / "out"
    env = {**os.environ, "XDG_RUNTIME_DIR": str(run)}
    r = run_up(["--config", str(cfg), "--until-goal", "--json", "--out", str(out)], 30.0, env)
    one_line_exit_2(r, cfg, *words)
    assert not out.exists()  # no logs: no service was started
    assert list(run.iterdir()) == []  # no runtime file: no bus was joined


def test_until_goal_needs_a_goal_without_a_sim(tmp_path: Path) -> None:
    cfg = write_stack(
        tmp_path / "nosim.yaml",
        services=["map_server", "global_planner"],
        local_planner=None,
        keypoint_manager=None,
        world_sim=None,
        recorder=None,
    )
    r = run_up(["--config", str(cfg), "--until-goal"], 30.0)
    one_line_exit_2(r, cfg, "goal", "--until-goal")


def test_up_waits_for_the_remote_services_and_says_what_each_waits_for(tmp_path: Path) -> None:
    """Only the services of `services` start here; a remote one of `endpoints` is waited for."""
    base = free_port_base(3)
    eps = {"up": endpoint(base), "global_planner": endpoint(base + 1)}
    eps["map_server"] = endpoint(base + 2)  # on another host, which never comes
    cfg = write_stack(
        tmp_path / "stack.yaml",
        namespace="itest-remote",
        services=["global_planner"],
        endpoints=eps,
        goal=[4.5, 1.5],
        ready_timeout=4.0,
        map_server=None,
        keypoint_manager=None,
        local_planner=None,
        world_sim=None,
        recorder=None,
    )
    out = tmp_path / "out"
    r = run_up(["--config", str(cfg), "--until-goal", "--json", "--out", str(out)], 60.0)
    assert r.returncode == 1, r.stderr[-3000:]
    assert sorted(p.name for p in (out / "logs").iterdir()) == ["global_planner.log"]
    last = [ln for ln in r.stderr.splitlines() if "not ready after" in ln]
    assert len(last) == 1, r.stderr[-3000:]
    assert "map_server: not on the bus" in last[0]
    assert "global_planner: starting (waiting for: " in last[0]
    assert "service map_server" in last[0]
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert doc["reached"] is False
    assert doc["goal"] == {"id": None, "state": None, "reason": ""}
    assert set(doc["services"]) == {"global_planner", "map_server"}
    assert doc["services"]["map_server"] == {
        "pid": None,
        "restarts": None,
        "hangs": None,
        "state": None,
    }
    assert doc["services"]["global_planner"]["restarts"] == 0
