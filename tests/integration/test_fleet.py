"""`zennav up --robots N`: a fleet on one bus, each robot its own stack of processes, all of
them Zenoh clients of one router, in one shared world where the robots are each other's
moving obstacles. The router is SIGKILLed mid-run: the fleet restarts it, every client
reconnects by itself, and every robot still reaches its goal."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.integration.test_up import REPO_ROOT, SCENARIO, write_stack

ROBOTS = 3
WAIT = 120.0  # [s] wall, for anything to happen; only reached on failure


def router_pid(root: int) -> int | None:
    """The pid of the `zennav router` among ``root``'s children."""
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
            argv = Path(f"/proc/{d}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == root and b"router" in argv:
            return int(d)
    return None


def wait_for(what: str, predicate, proc: subprocess.Popen[str]):  # type: ignore[no-untyped-def]
    end = time.monotonic() + WAIT
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        assert proc.poll() is None, f"the fleet ended before {what}: {proc.stderr.read()[-3000:]}"  # type: ignore[union-attr]
        time.sleep(0.1)
    raise AssertionError(f"no {what} within {WAIT} s")


def test_a_fleet_shares_its_world_and_outlives_its_router(tmp_path: Path) -> None:
    cfg = write_stack(
        tmp_path / "stack.yaml",
        namespace="robot0",
        world_sim={"scenario": str(SCENARIO), "speedup": 2.0},
        timeout=150.0,
    )
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "zennav", "up", "--config", str(cfg), "--robots", str(ROBOTS)]
    argv += ["--until-goal", "--json", "--out", str(out)]
    proc = subprocess.Popen(
        argv, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        pid = wait_for("a router", lambda: router_pid(proc.pid), proc)
        wait_for("the goals", (out / "fleet-sync" / "go").exists, proc)
        os.kill(pid, signal.SIGKILL)  # while every robot drives
        back = wait_for("a new router", lambda: (router_pid(proc.pid) or pid) != pid, proc)
        assert back
        stdout, stderr = proc.communicate(timeout=WAIT * 2)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr[-3000:]
    doc = json.loads(stdout.strip().splitlines()[-1])
    assert doc["robots"] == ROBOTS
    assert doc["reached"] == ROBOTS, stderr[-3000:]
    assert doc["collisions"] == {"robot": 0, "other": 0}
    assert doc["router"] == {"restarts": 1}
    names = [f"robot{i}" for i in range(ROBOTS)]
    assert sorted(doc["members"]) == names
    for name in names:
        member = doc["members"][name]
        assert member["reached"] is True
        assert member["collisions"] == 0
        # the observers are one robot's: a fleet's members run the robot's services only
        assert sorted(member["services"]) == sorted(
            ["map_server", "global_planner", "keypoint_manager", "local_planner", "world_sim"]
        )
        assert all(s["restarts"] == 0 for s in member["services"].values())
        assert (out / name / "drive.png").is_file()
    # the worlds exchanged their robots: robots that came within the tracker's range (6 m)
    # tracked each other (which ones do is the placement's: seed 0 brings two of them close)
    assert sum(1 for n in names if doc["saw"][n] >= 1) >= 2, doc["saw"]
    assert doc["closest_m"] is not None
    assert doc["closest_m"] >= 0.5
