"""The stack split over two hosts (network namespaces joined by a veth pair, conftest.py).

The robot host runs world_sim and local_planner and has only the scenario; the compute host
runs map_server, global_planner and keypoint_manager and has only a ROS map_server map of the
known world. Each host's services start by hand from that host's own config file, as
`python -m services.<name> --config FILE`; nothing else is shared. The robot reaches the goal
(in the scenario's own sim time, leaving out the time the cuts held it).

With the link cut mid-run (the veth down, a drop rule both ways, or one way only: a half-open
link), the robot's chain from the compute host (its key point) goes stale: the robot host's
local planner holds the robot, which stops and stays put, every process lives on, and once the
link is back the stack reconnects by itself and the robot reaches the goal. A recorder on the
robot host (robot_probe.py) hears what the robot's sim hears, and the figures come from it; a
second one on the compute host tells when that side has lost the robot's services.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import pytest
import yaml

import common
from common.kinematics import RobotParams
from common.maps.rosmap import save_ros_map
from sim.scenario import load_scenario

CODE_ROOT = Path(common.__file__).resolve().parents[1]
SCENARIO = CODE_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
ROBOT_SERVICES = ["world_sim", "local_planner"]
COMPUTE_SERVICES = ["map_server", "global_planner", "keypoint_manager"]
PORTS = {"up": 7447, "map_server": 7448, "global_planner": 7449, "keypoint_manager": 7450}
PORTS |= {"local_planner": 7451, "world_sim": 7452}
SPEEDUP = 3.0  # [-] sim seconds per wall second
GOAL_TIMEOUT = 600.0  # [s] wall, for stack_goal.py; only reached on failure
WAIT = 60.0  # [s] wall, for anything else to happen; only reached on failure
APART_WAIT = 180.0  # [s] wall, for every session across a cut link to close; only on failure
CRUISING = 0.3  # [m/s] a robot this fast is under way (a cut starts only then)
# [m] from the goal, the robot past it before each cut in turn: the cuts spread over the course
CUT_WITHIN = [20.0, 15.0, 10.0, 6.0]
HELD = 1.0  # [s] sim at rest before a robot counts as stopped
STOP_LIMIT = 0.5  # [s] sim, from its chain's last command to the robot's stop command
LONG_RUN = 900.0  # [s] sim, the scenario's timeout: the cuts' sim time must not end the run
DT = 0.1  # [s] sim, the scenario's step


def child_env() -> dict[str, str]:
    paths = [str(CODE_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    # a crash in native code (zenoh, numba) leaves its traceback in the service's log
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths), "PYTHONFAULTHANDLER": "1"}


def write_config(
    folder: Path, services: list[str], sections: dict[str, Any], eps: dict[str, str]
) -> Path:
    doc = {
        "namespace": "robot0",
        "time_base": "sim",
        "services": services,
        "endpoints": eps,
        "robot": {},
        **sections,
    }
    folder.mkdir(parents=True)
    path = folder / "stack.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@dataclass
class Stack:
    """The five services started by hand, two on the robot host and three on the compute host."""

    robot_cfg: Path
    compute_cfg: Path
    eps: dict[str, str]
    procs: dict[str, subprocess.Popen[Any]]
    logs: Path  # the folder of each service's <name>.log
    goal: tuple[float, float]

    def texts(self) -> str:
        return "\n".join(
            f"--- {n}\n{(self.logs / f'{n}.log').read_text(errors='replace')[-1500:]}"
            for n in self.procs
        )

    def dead(self) -> list[str]:
        return [f"{n} (exit {p.returncode})" for n, p in self.procs.items() if p.poll() is not None]


@contextmanager
def stack(two_hosts: Any, tmp_path: Path, timeout: float | None = None) -> Iterator[Stack]:
    """The stack over the two hosts; ``timeout`` [s] sim replaces the scenario's."""
    robot, compute = two_hosts.a, two_hosts.b
    home = dict.fromkeys(ROBOT_SERVICES, robot) | dict.fromkeys(COMPUTE_SERVICES, compute)
    home["up"] = compute
    eps = {name: home[name].endpoint(port) for name, port in PORTS.items()}

    robot_dir = tmp_path / "robot"
    scenario_copy = robot_dir / "world" / "scenario.yaml"
    world_sim = {"scenario": "world/scenario.yaml", "speedup": SPEEDUP}
    robot_cfg = write_config(
        robot_dir, ROBOT_SERVICES, {"world_sim": world_sim, "local_planner": {}}, eps
    )
    scenario_copy.parent.mkdir()
    shutil.copy(SCENARIO, scenario_copy)
    if timeout is not None:
        doc = yaml.safe_load(SCENARIO.read_text())
        scenario_copy.write_text(yaml.safe_dump({**doc, "timeout": timeout}, sort_keys=False))

    compute_dir = tmp_path / "compute"
    compute_cfg = write_config(
        compute_dir,
        COMPUTE_SERVICES,
        {"map_server": {"map": "maps/known.yaml"}, "global_planner": {}, "keypoint_manager": {}},
        eps,
    )
    sc = load_scenario(SCENARIO)
    (compute_dir / "maps").mkdir()
    save_ros_map(sc.grid, compute_dir / "maps" / "known.yaml")

    procs = {}
    with ExitStack() as files:
        for name, host in home.items():
            if name == "up":
                continue
            cfg = robot_cfg if host is robot else compute_cfg
            log = files.enter_context((tmp_path / f"{name}.log").open("wb"))
            # each waits for the other host's services, so its status says when it lost them
            there = [n for n, h in home.items() if n != "up" and h is not host]
            procs[name] = host.popen(
                [sys.executable, "-m", f"services.{name}", "--config", str(cfg)]
                + [a for n in there for a in ("--peer", n)],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=child_env(),
                cwd=str(tmp_path),  # neither host's folder: each finds its files from its config
            )
        yield Stack(robot_cfg, compute_cfg, eps, procs, tmp_path, sc.goal)


def goal_argv(s: Stack) -> list[str]:
    script = str(Path(__file__).with_name("stack_goal.py"))
    return [sys.executable, script, str(s.compute_cfg), *map(str, s.goal)]


# --- the link cut ------------------------------------------------------------------------------


class ProbeLines:
    """The JSON lines a probe script has written so far (a line still being written is left
    for later), read as the file grows."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._recs: list[dict[str, Any]] = []
        self._done = 0  # bytes parsed so far

    def records(self) -> list[dict[str, Any]]:
        if self.path.exists():
            with self.path.open("rb") as f:
                f.seek(self._done)
                chunk = f.read()
            whole = chunk[: chunk.rfind(b"\n") + 1]
            self._done += len(whole)
            self._recs += [json.loads(line) for line in whole.splitlines()]
        return self._recs


class Records(ProbeLines):
    """What robot_probe.py has written so far."""

    def all(self, kind: str | None = None, since: float = -math.inf) -> list[dict[str, Any]]:
        return [
            r for r in self.records() if (kind is None or r["k"] == kind) and r["wall"] >= since
        ]

    def alive(self, until: float = math.inf) -> set[str]:
        """The services whose token the robot host sees, as of wall time ``until``."""
        names: set[str] = set()
        for r in self.all("alive"):
            if r["wall"] <= until:
                (names.add if r["alive"] else names.discard)(r["name"])
        return names


def wait_for(what: str, predicate: Callable[[], Any], s: Stack, timeout: float = WAIT) -> Any:
    """predicate()'s first truthy value; fails (with the logs) after ``timeout`` [s] wall, or
    at once when a service dies."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        assert not s.dead(), f"waiting for {what}: {s.dead()} died\n{s.texts()}"
        assert time.monotonic() < deadline, f"no {what} within {timeout:g} s\n{s.texts()}"
        time.sleep(0.05)


@dataclass(frozen=True)
class Fault:
    """One way to cut the link, and to heal it. A long cut lasts until every service on each
    host has lost every service of the other (zenoh's lease ran out on both sides: every session
    across the link closed and must be made again); a short one only until the robot has
    stopped (TCP carries on after it). A long cut healed while some service still holds its
    session can leave zenoh mapping keys wrongly for good (docs/stack.md, "Two machines")."""

    name: str
    cut: Callable[[Any], None]
    heal: Callable[[Any], None]
    long: bool


def drop(incoming: bool, outgoing: bool) -> Callable[[Any], None]:
    return lambda h: h.drop(h.a, incoming, outgoing)  # on the robot host's end


def undrop(h: Any) -> None:
    h.undrop(h.a)


# One run of the stack, cut four times: the link gone (down, or dropped both ways), and the
# link half-open (dropped one way, then the other).
FAULTS = [
    Fault("veth down", lambda h: h.set_link(False), lambda h: h.set_link(True), True),
    Fault("drop both ways", drop(True, True), undrop, False),
    Fault("drop robot to compute", drop(False, True), undrop, False),
    Fault("drop compute to robot", drop(True, False), undrop, True),
]


@dataclass(frozen=True)
class Stopped:
    """How the robot stopped during one cut; times in sim [s] on the robot host."""

    cut: float  # the sim time at the cut
    last_kp: float  # the last key point from the compute host arrived
    last_drive: float  # the stamp of the last cmd_vel that was not (0, 0)
    v_drive: float  # [m/s] the robot's speed then
    at_rest: float  # the stamp of the first odometry at rest after it
    wall: float  # [s] wall, from the cut to that odometry

    def __str__(self) -> str:
        return (
            f"stop command {self.last_drive - self.last_kp:.2f} s after the last key point, "
            f"at rest {self.at_rest - self.last_drive:.2f} s later (from {self.v_drive:.2f} m/s):"
            f" {self.at_rest - self.cut:.2f} s sim, {self.wall:.2f} s wall after the cut"
        )


def stopped(rec: Records, cut: float) -> Stopped | None:
    """The robot's stop after the cut at wall ``cut``, once it has been at rest HELD s."""
    odom = rec.all("odom")
    before = [r for r in odom if r["wall"] < cut]
    drives = [r for r in rec.all("cmd") if r["v"] != 0.0 or r["w"] != 0.0]
    kps = rec.all("kp")
    if not before or not drives or not kps:
        return None
    drive = drives[-1]
    after = [r for r in odom if r["t"] > drive["t"]]
    moving = [i for i, r in enumerate(after) if r["v"] != 0.0 or r["w"] != 0.0]
    rest = after[moving[-1] + 1 :] if moving else after  # at rest ever since
    if not rest or rest[-1]["t"] - rest[0]["t"] < HELD:
        return None
    v = [r["v"] for r in odom if r["t"] <= drive["t"]]
    wall = rest[0]["wall"] - cut
    return Stopped(before[-1]["t"], kps[-1]["t"], drive["t"], v[-1], rest[0]["t"], wall)


def waits_for(rec: Records, services: list[str], others: list[str]) -> bool:
    """Whether each of ``services`` says, in its newest status in ``rec``, that it waits for
    every one of ``others`` (it has lost their tokens)."""
    newest = {r["name"]: r["detail"] for r in rec.all("status")}
    return all(all(f"service {o}" in newest.get(n, "") for o in others) for n in services)


def cruising(rec: Records, goal: tuple[float, float], within: float) -> bool:
    """Whether the robot is under way, within ``within`` [m] of the goal."""
    odom, pose = rec.all("odom"), rec.all("pose")
    near = bool(pose) and math.dist((pose[-1]["x"], pose[-1]["y"]), goal) < within
    return near and bool(odom) and odom[-1]["v"] >= CRUISING


def under_way(rec: Records, since: float) -> dict[str, Any] | None:
    """The first odometry at CRUISING speed since wall ``since``."""
    fast = [r for r in rec.all("odom", since=since) if r["v"] >= CRUISING]
    return fast[0] if fast else None


def tokens_back(rec: Records, since: float) -> float | None:
    """The wall time since ``since`` by which the robot host held every compute token."""
    if not rec.alive() >= set(COMPUTE_SERVICES):
        return None
    back = [r["wall"] for r in rec.all("alive", since=since) if r["alive"]]
    return max(back, default=since)


def first_kp(rec: Records, since: float) -> float | None:
    kps = rec.all("kp", since=since)
    return kps[0]["wall"] if kps else None


@dataclass(frozen=True)
class Healed:
    """[s] wall from the heal to: every compute token back on the robot host, the first key
    point there, the robot under way again."""

    tokens: float
    kp: float
    drive: float

    def __str__(self) -> str:
        return (
            f"after the heal: tokens {self.tokens:.2f} s, key point {self.kp:.2f} s,"
            f" under way {self.drive:.2f} s wall"
        )


def test_the_robot_stops_when_the_link_is_cut_and_goes_on_when_it_is_back(
    two_hosts: Any, tmp_path: Path
) -> None:
    """One run, the cuts of FAULTS in turn, each while the robot is under way. In each the
    robot is commanded to stop within STOP_LIMIT of its last key point, brakes at the
    profile's rate to rest and stays there; once healed the stack reconnects and drives on.
    The run then reaches the goal with every process alive (none was restarted), within the
    scenario's own timeout once the sim time the cuts held it (from each cut to under way
    again) is left out. The figures go to stdout (pytest -s)."""
    if two_hosts.packet_filter() is None:
        pytest.skip("no packet filter (nft or iptables) to drop the link's traffic with")
    robot, compute = two_hosts.a, two_hosts.b
    rec = Records(tmp_path / "probe.jsonl")
    report, problems = [], []
    held = 0.0  # [s] sim, from each cut to the robot under way again
    profile = RobotParams()  # the configs' robot: {}
    with stack(two_hosts, tmp_path, timeout=LONG_RUN) as s, ExitStack() as files:
        script = str(Path(__file__).with_name("robot_probe.py"))
        probe = robot.popen(
            [sys.executable, script, str(s.robot_cfg), str(rec.path)]
            + [s.eps[n] for n in ROBOT_SERVICES],
            stdout=files.enter_context((tmp_path / "robot_probe.log").open("wb")),
            stderr=subprocess.STDOUT,
            env=child_env(),
        )
        s.procs["robot_probe"] = probe
        other = Records(tmp_path / "compute_probe.jsonl")  # what the compute host hears
        s.procs["compute_probe"] = compute.popen(
            [sys.executable, script, str(s.compute_cfg), str(other.path)]
            + [s.eps[n] for n in COMPUTE_SERVICES],
            stdout=files.enter_context((tmp_path / "compute_probe.log").open("wb")),
            stderr=subprocess.STDOUT,
            env=child_env(),
        )

        def apart() -> bool:
            return waits_for(rec, ROBOT_SERVICES, COMPUTE_SERVICES) and waits_for(
                other, COMPUTE_SERVICES, ROBOT_SERVICES
            )

        sender = compute.popen(
            goal_argv(s),
            stdout=files.enter_context((tmp_path / "goal.log").open("wb")),
            stderr=subprocess.STDOUT,
            env=child_env(),
        )
        for fault, within in zip(FAULTS, CUT_WITHIN, strict=True):
            going_on = partial(cruising, rec, s.goal, within)
            wait_for(f"the robot under way, {within:g} m from the goal", going_on, s, GOAL_TIMEOUT)
            fault.cut(two_hosts)
            cut = time.monotonic()  # the link is surely cut by now
            stop = wait_for(f"the robot at rest ({fault.name})", partial(stopped, rec, cut), s)
            if fault.long:
                # each session's lease runs out in its turn: seen to take over a minute
                closed = f"every session across the link closed ({fault.name})"
                wait_for(closed, apart, s, APART_WAIT)
            lost = sorted(set(COMPUTE_SERVICES) - rec.alive())
            moved = [r for r in rec.all("odom") if r["t"] > stop.at_rest and (r["v"] or r["w"])]
            healed = time.monotonic()
            fault.heal(two_hosts)
            tokens = wait_for("the tokens back", partial(tokens_back, rec, healed), s)
            kp = wait_for("key points again", partial(first_kp, rec, healed), s)
            going = wait_for("the robot under way again", partial(under_way, rec, healed), s)
            back = Healed(tokens - healed, kp - healed, going["wall"] - healed)
            held += going["t"] - stop.cut
            report.append(f"{fault.name}: {stop}; tokens lost {lost}; {back}")
            print(report[-1], flush=True)
            if moved:
                problems.append(f"{fault.name}: the robot moved while cut off: {moved[:3]}")
            if stop.last_drive - stop.last_kp > STOP_LIMIT + 1e-6:
                problems.append(f"{fault.name}: stopped late: {stop}")
            # braking at the profile's rate: from v_drive, plus what the last command added
            brake = (stop.v_drive + profile.max_accel * DT) / profile.max_brake + 3 * DT
            if stop.at_rest - stop.last_drive > brake + 1e-6:
                problems.append(f"{fault.name}: braked slower than {brake:.2f} s: {stop}")
        code = sender.wait(timeout=GOAL_TIMEOUT)
        result = (tmp_path / "goal.log").read_text()
        assert code == 0, f"{result}\n{s.texts()}"
        assert not s.dead(), f"a process died: {s.dead()}\n{s.texts()}"
        assert not problems, "\n".join([*problems, *report])
        reached = json.loads(result.strip().splitlines()[-1])
        assert reached["state"] == "reached", result
        driving = reached["time_s"] - held  # [s] sim the run took, the cuts left out
        print(f"reached at {reached['time_s']:.1f} s sim, {held:.1f} s of it held by the cuts")
        timeout = load_scenario(SCENARIO).timeout(profile)
        assert driving <= timeout, (driving, timeout, report)
