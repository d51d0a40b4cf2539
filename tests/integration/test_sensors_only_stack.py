"""world_sim in sensors_only mode between real processes: `zennav up --until-goal` runs the
whole stack on wall time with world_sim supplying the world around a vehicle whose pose comes
from outside (a fake rover here, integrating the commands with the car-like robot profile and
publishing its pose on its own clock, as the MAVLink bridge does). The local planner avoids
with world_sim's scan and movers, and world_sim judges the run: it says ``reached``."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

from common.bus import ZenohBus
from common.config import build
from common.kinematics import RobotParams, RobotState, step
from common.messages import Header, Pose2D, PoseStamped, Scan, SimOutcome, Twist
from common.stack import UP, free_port_base
from common.topics import Topics
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
PAPER_MAP = ROOT / "maps" / "paper_fusion.yaml"  # its known map
SERVICES = ["map_server", "global_planner", "keypoint_manager", "local_planner", "world_sim"]
TOPICS = Topics("vehicle")
ROBOT = {"kinematics": "car", "min_turn_radius": 0.9}


class Vehicle(threading.Thread):
    """Integrates the newest velocity command (the robot profile's kinematics and limits) and
    publishes its pose at 20 Hz on its own clock; a command older than 0.5 s means stop."""

    PERIOD = 0.05  # [s]

    def __init__(self, endpoints: list[str], start: tuple[float, float, float]) -> None:
        super().__init__(daemon=True)
        self.bus = ZenohBus.open([], endpoints)
        self.robot = build(RobotParams, ROBOT)
        self.state = RobotState(*start)
        self.cmd: tuple[float, Twist] | None = None
        self.turned_at_rest = 0  # commands with w != 0 at v = 0 (a car must send none)
        self.outcomes: list[SimOutcome] = []
        self.scans = 0
        self.published: set[tuple[float, float]] = set()
        self.done = threading.Event()
        self.bus.subscribe(TOPICS.cmd_vel, Twist, self._cmd)
        self.bus.subscribe(TOPICS.sim_outcome, SimOutcome, self.outcomes.append)
        self.bus.subscribe(TOPICS.scan, Scan, self._scan)

    def _cmd(self, m: Twist) -> None:
        self.cmd = (time.monotonic(), m)
        self.turned_at_rest += m.v == 0.0 and m.w != 0.0

    def _scan(self, _: Scan) -> None:
        self.scans += 1

    def run(self) -> None:
        seq = 0
        next_t = time.monotonic()
        while not self.done.is_set():
            c = self.cmd
            v, w = (c[1].v, c[1].w) if c and time.monotonic() - c[0] < 0.5 else (0.0, 0.0)
            self.state = step(self.state, v, w, self.PERIOD, self.robot)
            seq += 1
            s = self.state
            self.published.add((s.x, s.y))
            stamp = 7000.0 + time.monotonic()  # the vehicle's clock, not ours
            self.bus.publish(TOPICS.pose, PoseStamped(Header(stamp, seq), Pose2D(s.x, s.y, s.yaw)))
            next_t += self.PERIOD
            self.done.wait(max(0.0, next_t - time.monotonic()))
        self.bus.close()


def test_up_with_a_sensors_only_world_sim_around_a_vehicle_reaches_the_goal(
    tmp_path: Path,
) -> None:
    base = free_port_base(len(SERVICES) + 1)
    eps = {UP: f"tcp/127.0.0.1:{base}"} | {
        s: f"tcp/127.0.0.1:{base + 1 + i}" for i, s in enumerate(SERVICES)
    }
    sc = load_scenario(SCENARIO)
    goal = (3.5, 5.5)  # a few metres from the start, round a block
    doc = {
        "namespace": TOPICS.robot,
        "time_base": "wall",
        "services": SERVICES,
        "endpoints": eps,
        "goal": list(goal),
        "timeout": 120.0,
        "robot": ROBOT,
        "map_server": {"map": str(PAPER_MAP)},
        "global_planner": {},
        "keypoint_manager": {},
        "local_planner": {},
        "world_sim": {"scenario": str(SCENARIO), "sensors_only": True},
    }
    config = tmp_path / "vehicle.yaml"
    config.write_text(yaml.safe_dump(doc))
    vehicle = Vehicle(list(eps.values()), (*sc.start, sc.start_yaw))
    vehicle.start()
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
        vehicle.done.set()
        vehicle.join(timeout=5)
    logs = "\n".join(
        f"--- {p.name}\n{p.read_text()[-1500:]}" for p in sorted((tmp_path / "out").glob("*.log"))
    )
    assert out.returncode == 0, out.stderr[-3000:] + logs
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["reached"] is True
    assert summary["collisions"] == 0
    assert vehicle.scans > 0
    # world_sim judged the run all along, where the vehicle was. `up` ends on whichever says
    # so first, the goal status or world_sim's "reached", so the last verdict world_sim sent
    # may be from just before: at most a sensing period plus a pose period (0.15 s) at full
    # speed (1 m/s) short of the goal's tolerance.
    states = {o.state for o in vehicle.outcomes}
    assert states <= {"paused", "running", "reached"}, states
    last = vehicle.outcomes[-1]
    assert last.state == "reached" or last.distance_to_goal <= sc.spec.goal_tolerance + 0.15
    assert (last.x, last.y) in vehicle.published  # judged at a pose the vehicle sent
    assert vehicle.turned_at_rest == 0
