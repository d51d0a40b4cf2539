"""Faults under `zennav up`, on real processes over real Zenoh on loopback: every service
SIGKILLed in turn mid-run, then the local planner stopped (SIGSTOP) as a laptop lid or a
debugger would, and the robot still reaches the goal.

Each restarted service is back when its own status says so (up's "is back" line, with the new
pid); world_sim resumes from its checkpoint (the same run, the clock going on); an observer's
death unreadies nobody else; the stopped planner is found hung by its heartbeat's deadline,
killed and restarted.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from common.messages import PoseStamped
from services.recorder.salvage import salvage
from zennav.recording import read_recording
from zennav.registry import producers

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
PAPER_MAP = REPO_ROOT / "maps" / "paper_fusion.yaml"
ROBOT = ["map_server", "global_planner", "keypoint_manager", "local_planner", "world_sim"]
KILLED = [*ROBOT, "recorder"]  # in this order, each once the one before is back
TIMEOUT = 60.0  # [s] for one step of the run (a restart, the goal); reached only on failure


class Up:
    """`zennav up` running, with its stderr lines as they come."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "zennav", "up", *args],
            cwd=REPO_ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: list[str] = []
        self.lock = threading.Lock()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            with self.lock:
                self.lines.append(line.rstrip("\n"))

    def seen(self) -> list[str]:
        with self.lock:
            return list(self.lines)

    def wait_line(self, pattern: str, after: int = 0, timeout: float = TIMEOUT) -> int:
        """The index of the first line from ``after`` on that matches ``pattern``."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            lines = self.seen()
            for i in range(after, len(lines)):
                if rx.search(lines[i]):
                    return i
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        tail = "\n".join(self.seen()[-40:])
        raise AssertionError(f"no line matching {pattern!r} from line {after}:\n{tail}")


def pid_of(name: str, config: Path) -> int:
    """The pid of ``python -m services.<name> --config CONFIG`` (of this run's config only)."""
    want = [f"services.{name}", str(config)]
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        words = [a.decode(errors="replace") for a in argv]
        if all(w in words for w in want):
            return int(entry.name)
    raise AssertionError(f"no process of {name} with {config}")


def test_every_service_killed_in_turn_and_a_stopped_one_and_the_robot_still_arrives(
    tmp_path: Path,
) -> None:
    cfg = tmp_path / "stack.yaml"
    services = [*ROBOT, "recorder"]
    doc = {
        "namespace": "faults",
        "time_base": "sim",
        "services": services,
        "robot": {},
        "timeout": 240.0,
        "map_server": {"map": str(PAPER_MAP)},
        "global_planner": {},
        "keypoint_manager": {},
        "local_planner": {},
        "world_sim": {"scenario": str(SCENARIO)},
        "recorder": {},
    }
    cfg.write_text(json.dumps(doc))
    out = tmp_path / "out"
    up = Up(["--config", str(cfg), "--headless", "--until-goal", "--json", "--out", str(out)])
    try:
        at = up.wait_line(r"goal \d+ active")
        for name in KILLED:
            victim = pid_of(name, cfg)
            os.kill(victim, signal.SIGKILL)
            at = up.wait_line(rf"{name} \(pid {victim}\) exited with -9", at)
            back = up.wait_line(rf"{name} is back: ready \(pid (\d+)\)", at)
            new_pid = int(re.search(r"pid (\d+)", up.seen()[back]).group(1))  # type: ignore[union-attr]
            assert new_pid != victim
            # while it was away, only the services that consume from it waited for it
            consumers = {n for n in services if name in producers(n, services)}
            for line in up.seen()[at:back]:
                if "ready;" in line:
                    missing = set(re.findall(r"(\w+): (?:starting|not on the bus)", line))
                    assert missing <= {name, *consumers}, line
            at = back
        # a stopped process: it holds its token until its lease ends, but its heartbeat stops
        stopped = pid_of("local_planner", cfg)
        os.kill(stopped, signal.SIGSTOP)
        at = up.wait_line(rf"local_planner \(pid {stopped}\) hung: no heartbeat for", at)
        up.wait_line(r"local_planner is back: ready", at)
        assert up.proc.wait(timeout=240.0) == 0, "\n".join(up.seen()[-40:])
    finally:
        if up.proc.poll() is None:
            up.proc.send_signal(signal.SIGINT)
            up.proc.wait(timeout=30.0)
        up.reader.join(timeout=10.0)
        assert up.proc.stdout is not None
        assert up.proc.stderr is not None
        stdout = up.proc.stdout.read()
        up.proc.stdout.close()
        up.proc.stderr.close()
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["reached"] is True
    assert summary["collisions"] == 0
    assert summary["goal"]["state"] in ("succeeded", "active")  # the sim may say reached first
    for name in KILLED:
        assert summary["services"][name]["restarts"] >= 1, name
    assert summary["services"]["local_planner"]["hangs"] >= 1
    lines = up.seen()
    (tmp_path / "up.log").write_text("\n".join(lines))
    # only the goal holder's own death loses the goal, and its client sends it again, once
    again = [line for line in lines if "sent again" in line]
    assert len(again) == 1, again
    assert "keypoint_manager restarted and does not hold goal" in again[0]
    assert not [line for line in lines if "lost" in line]
    log = (out / "logs" / "world_sim.log").read_text()
    assert re.search(r"resumed from .*world_sim\.checkpoint\.json at t=\d+\.\d+ s: running", log)
    # The sim's clock went on across its restart: in each recording (the killed recorder's,
    # salvaged, and its successor's) the poses' stamps never go back.
    files = sorted(out.glob("recording*.mcap"))
    assert len(files) >= 2  # the restarted recorder starts a file of its own, never overwrites
    total = 0
    for path in files:
        whole = tmp_path / f"salvaged-{path.name}"
        salvage(path, whole)
        stamps = pose_stamps(whole)
        assert stamps == sorted(stamps), path
        total += len(stamps)
    assert total > 100


def pose_stamps(path: Path) -> list[float]:
    return [
        r.msg.header.stamp
        for r in read_recording(path)
        if r.topic == "pose" and isinstance(r.msg, PoseStamped)
    ]
