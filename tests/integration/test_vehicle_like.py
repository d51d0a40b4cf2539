"""The stack without a simulator, as on a vehicle: real service processes over Zenoh on
loopback, time_base wall, the inputs from outside publishers.

1. A vehicle-like robot: the pose from one publisher (20 Hz) and the scan from another
   (10 Hz), each its own Zenoh session with its own sequence numbers and jittered stamps on
   the vehicle's clock, no tracker, no odometry. Commands flow; then the pose stops and the
   local planner commands a stop and says why in its status.
2. No world_sim at all: a map file, a robot profile and a fake pose publisher: the stack
   plans (a Path for the goal) and commands motion toward it.
3. `zennav up --until-goal` on a fake rover that integrates the commands: it ends on the goal
   status alone, with no sim to say "reached".
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from common.bus import ZenohBus
from common.kinematics import RobotParams, RobotState, step
from common.maps.rosmap import save_ros_map
from common.messages import (
    Goal,
    GoalStatus,
    Header,
    PathMsg,
    Pose2D,
    PoseStamped,
    Scan,
    ServiceStatus,
    Twist,
)
from common.stack import UP, free_port_base, mesh
from common.topics import Topics
from services.keypoint_manager.manager import KeypointConfig
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
SERVICES = ["map_server", "global_planner", "keypoint_manager", "local_planner"]
TOPICS = Topics("rover")
TIMEOUT = 60.0  # [s] for anything to happen; reached only on failure


def wait_for(predicate: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


class Stack:
    """The four services as processes, from one config file on wall time."""

    def __init__(self, tmp: Path, local_planner: dict[str, Any]) -> None:
        base = free_port_base(len(SERVICES) + 1)
        self.endpoints = {UP: f"tcp/127.0.0.1:{base}"} | {
            s: f"tcp/127.0.0.1:{base + 1 + i}" for i, s in enumerate(SERVICES)
        }
        save_ros_map(load_scenario(SCENARIO).grid, tmp / "map.yaml")
        doc = {
            "namespace": TOPICS.robot,
            "time_base": "wall",
            "services": SERVICES,
            "endpoints": self.endpoints,
            "robot": {"radius": 0.25},
            "map_server": {"map": "map.yaml"},
            "global_planner": {},
            "keypoint_manager": {},
            "local_planner": local_planner,
        }
        self.config = tmp / "rover.yaml"
        self.config.write_text(yaml.safe_dump(doc))
        self.logs = {s: tmp / f"{s}.log" for s in SERVICES}
        self.files = [self.logs[s].open("wb") for s in SERVICES]
        self.procs = [
            subprocess.Popen(
                [sys.executable, "-m", f"services.{s}", "--config", str(self.config)],
                stdout=subprocess.DEVNULL,
                stderr=f,
                cwd=tmp,
            )
            for s, f in zip(SERVICES, self.files, strict=True)
        ]
        self.status: dict[str, ServiceStatus] = {}
        self.cmds: list[tuple[float, Twist]] = []  # (receive time [s], command)
        self.paths: list[PathMsg] = []
        self.goal: list[GoalStatus] = []
        listen, connect = mesh(self.endpoints, UP)
        self.bus = ZenohBus.open(listen, connect)
        self.lock = threading.Lock()
        self.bus.subscribe(TOPICS.status_all, ServiceStatus, self._status)
        self.bus.subscribe(TOPICS.cmd_vel, Twist, self._cmd)
        self.bus.subscribe(TOPICS.path, PathMsg, self.paths.append)
        self.bus.subscribe(TOPICS.goal_status, GoalStatus, self.goal.append)

    def _status(self, m: ServiceStatus) -> None:
        with self.lock:
            self.status[m.name] = m

    def _cmd(self, m: Twist) -> None:
        with self.lock:
            self.cmds.append((time.monotonic(), m))

    def detail(self, name: str) -> str:
        with self.lock:
            st = self.status.get(name)
        return st.detail if st is not None else ""

    def all_ready(self) -> bool:
        with self.lock:
            return all(self.status.get(s) and self.status[s].state == "ready" for s in SERVICES)

    def logs_text(self) -> str:
        return "\n".join(f"--- {s}\n{p.read_text()[-2000:]}" for s, p in self.logs.items())

    def close(self) -> None:
        self.bus.close()
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in self.files:
            f.close()


@pytest.fixture
def stack_factory(tmp_path: Path) -> Iterator[Callable[[dict[str, Any]], Stack]]:
    made: list[Stack] = []

    def make(local_planner: dict[str, Any]) -> Stack:
        s = Stack(tmp_path, local_planner)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


class Publisher(threading.Thread):
    """One sensor: its own Zenoh session, rate and sequence numbers, stamps on the vehicle's
    clock (offset from ours, jittered)."""

    def __init__(self, stack: Stack, period: float, make: Callable[[Header], Any], key: str):
        super().__init__(daemon=True)
        _, connect = mesh(stack.endpoints, UP)
        self.bus = ZenohBus.open([], connect)
        self.period, self.make, self.key = period, make, key
        self.running = threading.Event()
        self.running.set()
        self.done = threading.Event()
        self.seq = int(np.random.default_rng(hash(key) & 0xFFFF).integers(1000, 90000))
        self.rng = np.random.default_rng(self.seq)
        self.last_sent = -math.inf

    def run(self) -> None:
        next_t = time.monotonic()
        while not self.done.is_set():
            if self.running.is_set():
                self.seq += 1
                stamp = 5000.0 + time.monotonic() + float(self.rng.uniform(-0.01, 0.01))
                self.bus.publish(self.key, self.make(Header(stamp, self.seq)))
                self.last_sent = time.monotonic()
            next_t += self.period
            self.done.wait(max(0.0, next_t - time.monotonic()))
        self.bus.close()


def pose_at(x: float, y: float, yaw: float) -> Callable[[Header], PoseStamped]:
    return lambda h: PoseStamped(h, Pose2D(x, y, yaw))


def free_scan(h: Header) -> Scan:
    return Scan(h, -math.pi, 2 * math.pi / 180, 6.0, np.full(180, 6.0, dtype=np.float32))


def test_vehicle_like_inputs_command_then_a_stale_pose_stops(
    stack_factory: Callable[[dict[str, Any]], Stack],
) -> None:
    st = stack_factory({})
    sc = load_scenario(SCENARIO)
    pose = Publisher(st, 0.05, pose_at(*sc.start, sc.start_yaw), TOPICS.pose)
    scan = Publisher(st, 0.1, free_scan, TOPICS.scan)
    pose.start()
    scan.start()
    try:
        assert wait_for(st.all_ready), st.logs_text()
        st.bus.publish(TOPICS.goal, Goal(Header(0.0, 1), *sc.goal, None, 42))
        moving = lambda: any(abs(c.v) > 0.01 or abs(c.w) > 0.01 for _, c in st.cmds)  # noqa: E731
        assert wait_for(moving), f"no motion commanded\n{st.logs_text()}"
        assert st.paths
        assert st.paths[-1].goal_id == 42
        pose.running.clear()
        stopped_at = pose.last_sent

        def stopped() -> bool:
            with st.lock:
                after = [(t, c) for t, c in st.cmds if t > stopped_at + 0.05]
            return bool(after) and after[-1][1].v == 0.0 and after[-1][1].w == 0.0

        assert wait_for(stopped), f"no stop after the pose went stale\n{st.logs_text()}"
        assert wait_for(lambda: "pose stale" in st.detail("local_planner")), st.detail(
            "local_planner"
        )
    finally:
        for p in (pose, scan):
            p.done.set()
            p.join(timeout=5)


def test_no_world_sim_plans_and_commands(
    stack_factory: Callable[[dict[str, Any]], Stack],
) -> None:
    st = stack_factory({"use_scan": False})  # a robot with no range sensor
    sc = load_scenario(SCENARIO)
    pose = Publisher(st, 0.05, pose_at(*sc.start, sc.start_yaw), TOPICS.pose)
    pose.start()
    try:
        assert wait_for(st.all_ready), st.logs_text()
        st.bus.publish(TOPICS.goal, Goal(Header(0.0, 1), *sc.goal, None, 7))
        assert wait_for(lambda: any(p.goal_id == 7 for p in st.paths)), st.logs_text()
        assert wait_for(lambda: any(g.id == 7 and g.state == "active" for g in st.goal))
        assert wait_for(lambda: any(c.v > 0.01 or abs(c.w) > 0.01 for _, c in st.cmds)), (
            st.logs_text()
        )
    finally:
        pose.done.set()
        pose.join(timeout=5)


class FakeRover(threading.Thread):
    """A vehicle without a simulator: it integrates the newest velocity command (unicycle,
    the robot profile's limits) and publishes its pose at 20 Hz on its own clock; a command
    older than 0.5 s means stop, as a vehicle's failsafe would."""

    PERIOD = 0.05  # [s]

    def __init__(self, endpoints: list[str], start: tuple[float, float, float]) -> None:
        super().__init__(daemon=True)
        self.bus = ZenohBus.open([], endpoints)
        self.state = RobotState(*start)
        self.cmd: tuple[float, Twist] | None = None
        self.done = threading.Event()
        self.track: list[tuple[float, float]] = []  # [m] every pose it published
        self.bus.subscribe(TOPICS.cmd_vel, Twist, self._cmd)

    def _cmd(self, m: Twist) -> None:
        self.cmd = (time.monotonic(), m)

    def run(self) -> None:
        seq = 0
        next_t = time.monotonic()
        while not self.done.is_set():
            c = self.cmd
            v, w = (c[1].v, c[1].w) if c and time.monotonic() - c[0] < 0.5 else (0.0, 0.0)
            self.state = step(self.state, v, w, self.PERIOD, RobotParams())
            seq += 1
            s = self.state
            self.track.append((s.x, s.y))
            pose = PoseStamped(Header(time.monotonic(), seq), Pose2D(s.x, s.y, s.yaw))
            self.bus.publish(TOPICS.pose, pose)
            next_t += self.PERIOD
            self.done.wait(max(0.0, next_t - time.monotonic()))
        self.bus.close()


def test_up_on_a_rover_without_a_sim_reaches_the_goal(tmp_path: Path) -> None:
    """`zennav up --until-goal` ends on the goal status alone: no world_sim, no scan."""
    base = free_port_base(len(SERVICES) + 1)
    eps = {UP: f"tcp/127.0.0.1:{base}"} | {
        s: f"tcp/127.0.0.1:{base + 1 + i}" for i, s in enumerate(SERVICES)
    }
    sc = load_scenario(SCENARIO)
    save_ros_map(sc.grid, tmp_path / "map.yaml")
    goal = (3.5, 5.5)  # a few metres from the start, round a block
    doc = {
        "namespace": TOPICS.robot,
        "time_base": "wall",
        "services": SERVICES,
        "endpoints": eps,
        "goal": list(goal),
        "timeout": 120.0,
        "robot": {},
        "map_server": {"map": "map.yaml"},
        "global_planner": {},
        "keypoint_manager": {},
        "local_planner": {"use_scan": False},
    }
    config = tmp_path / "rover.yaml"
    config.write_text(yaml.safe_dump(doc))
    rover = FakeRover(list(eps.values()), (*sc.start, sc.start_yaw))
    rover.start()
    try:
        argv = ["up", "--config", str(config), "--until-goal", "--json"]
        out = subprocess.run(
            [sys.executable, "-m", "zennav", *argv, "--out", str(tmp_path / "out")],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=180,
            check=False,
        )
    finally:
        rover.done.set()
        rover.join(timeout=5)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["reached"] is True
    assert summary["goal"]["state"] == "succeeded"
    # The arrival was judged on a pose within goal_tolerance; the rover then stops, on its
    # own clock, within the braking distance of the speed it had (0.52 m once, at 0.5 m).
    robot, tolerance = RobotParams(), KeypointConfig().goal_tolerance
    assert min(math.dist(p, goal) for p in rover.track) <= tolerance
    stop = robot.max_speed**2 / (2 * robot.max_brake)
    assert math.dist((rover.state.x, rover.state.y), goal) <= tolerance + stop
