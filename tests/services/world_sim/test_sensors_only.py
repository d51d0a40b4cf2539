"""world_sim with sensors_only on the in-memory bus: the robot is a vehicle whose pose comes
from the bus; the node supplies the world around it (scan, tracked movers, verdict) on wall
time (a fake clock here), stamped with the pose's own stamp."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.config import ConfigError
from common.kinematics import RobotParams
from common.messages import (
    Goal,
    Header,
    Message,
    Pose2D,
    PoseStamped,
    Scan,
    SimOutcome,
    TrackedObstacles,
    Twist,
)
from common.node import NodeContext
from common.topics import Topics
from services.world_sim.config import WorldSimConfig
from services.world_sim.node import SensorsOnlyNode, WorldSimNode, make_node

T = Topics()
DT = 0.125  # [s] the scenario's dt: the sensing period
# a wall across column 4, rows 9-11 (x in [4, 5], y in [0, 3])
WALLED = ["." * 12] * 9 + ["....@......."] * 3
# a mover at (8, 6) heading west at 0.5 m/s
MOVER = "moving_obstacles:\n  - {id: 7, radius: 0.25, start: [8.0, 6.0], velocity: [-0.5, 0.0]}\n"


class FakeClock:
    def __init__(self) -> None:
        self.t = 50.0  # [s]

    def now(self) -> float:
        return self.t


class Rig:
    def __init__(self, tmp_path: Path, extra: str = "", time_base: str = "wall", **cfg: object):
        p = tmp_path / "world.yaml"
        p.write_text(
            "grid: |\n"
            + "".join(f"  {row}\n" for row in WALLED)
            + "start: [1.5, 1.5]\ngoal: [10.5, 1.5]\n"
            + "scanner: {beams: 8, max_range: 6.0}\n"
            + f"dt: {DT}\n"
            + extra
        )
        self.net = MemoryNetwork()
        self.clock = FakeClock()
        config = WorldSimConfig(scenario="world.yaml", sensors_only=True, **cfg)  # type: ignore[arg-type]
        self.ctx = NodeContext(
            "world_sim",
            MemoryBus(self.net),
            T,
            self.clock,
            config,
            RobotParams(radius=0.25),
            time_base,  # type: ignore[arg-type]
            tmp_path,
            logging.getLogger("test.world_sim"),
        )
        node = make_node(self.ctx)
        assert isinstance(node, SensorsOnlyNode)
        self.node = node
        self.vehicle = MemoryBus(self.net)  # the bridge and everybody else
        self.frames: list[tuple[str, Message]] = []
        for key, cls in (
            (T.clock, Header),
            (T.obstacles, TrackedObstacles),
            (T.scan, Scan),
            (T.odom, Twist),
            (T.sim_outcome, SimOutcome),
        ):
            self.vehicle.subscribe(key, cls, lambda m, k=key: self.frames.append((k, m)))
        self.poses: list[PoseStamped] = []  # on the pose key: only the vehicle's own
        self.vehicle.subscribe(T.pose, PoseStamped, self.poses.append)
        self.node.start()
        self.seq = 0
        self.sent: list[PoseStamped] = []

    def pose(self, x: float, y: float, yaw: float = 0.0, stamp: float | None = None) -> None:
        """The vehicle's pose, stamped on its own clock (1000 s ahead of ours)."""
        self.seq += 1
        t = self.clock.t + 1000.0 if stamp is None else stamp
        msg = PoseStamped(Header(t, self.seq), Pose2D(x, y, yaw))
        self.sent.append(msg)
        self.vehicle.publish(T.pose, msg)

    def drive(self, x: float, y: float, yaw: float = 0.0) -> None:
        """One sensing period later, the vehicle at (x, y, yaw): sensed once."""
        self.clock.t += DT
        self.pose(x, y, yaw)
        self.node.tick()

    def goal(self, x: float = 10.5, y: float = 1.5, gid: int = 1) -> None:
        self.vehicle.publish(T.goal, Goal(Header(0.0, gid), x, y, None, gid))

    def of(self, cls: type[Message]) -> list[Message]:
        return [m for _, m in self.frames if isinstance(m, cls)]

    def outcome(self) -> SimOutcome:
        out = self.of(SimOutcome)[-1]
        assert isinstance(out, SimOutcome)
        return out


def test_it_needs_the_wall_time_base_and_the_sim_robot_the_sim_one(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="sensors_only: true needs time_base: wall"):
        Rig(tmp_path, time_base="sim")
    rig = Rig(tmp_path)
    ctx = rig.ctx
    ctx.config = WorldSimConfig(scenario="world.yaml")
    with pytest.raises(ConfigError, match="the sim's own robot needs time_base: sim"):
        WorldSimNode(ctx)


def test_nothing_is_sensed_until_a_pose_arrives(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    assert rig.node.waiting_for() == ["pose"]
    rig.clock.t += 1.0
    rig.node.tick()
    assert rig.frames == []
    assert rig.node.detail == "not sensing: no pose yet"


def test_a_pose_in_gives_one_frame_around_it_stamped_with_the_poses_stamp(
    tmp_path: Path,
) -> None:
    rig = Rig(tmp_path)
    rig.pose(3.0, 1.5, 0.0, stamp=1234.5)
    assert rig.node.waiting_for() == []
    rig.node.tick()
    # no clock, pose or odometry of its own: the vehicle has those
    assert [k for k, _ in rig.frames] == [T.obstacles, T.scan, T.sim_outcome]
    assert rig.poses == rig.sent
    assert {m.header.stamp for _, m in rig.frames} == {1234.5}  # type: ignore[attr-defined]
    (scan,) = rig.of(Scan)
    assert isinstance(scan, Scan)
    assert scan.ranges[3] == pytest.approx(1.0)  # forward: the wall's face at x = 4
    assert scan.ranges[7] == pytest.approx(3.0)  # behind: the map's edge at x = 0
    out = rig.outcome()
    assert (out.state, out.x, out.y, out.distance_to_goal) == ("paused", 3.0, 1.5, 7.5)
    # turned round, the wall is behind it
    rig.drive(3.0, 1.5, math.pi)
    scan = rig.of(Scan)[-1]
    assert isinstance(scan, Scan)
    assert scan.ranges[7] == pytest.approx(1.0)
    assert scan.ranges[3] == pytest.approx(3.0)


def test_it_senses_each_new_pose_at_most_once_per_period(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    rig.pose(1.5, 1.5)
    rig.node.tick()
    rig.pose(1.6, 1.5)  # within the period: not yet
    rig.node.tick()
    assert len(rig.of(Scan)) == 1
    rig.clock.t += DT
    rig.node.tick()  # the newest pose, sensed now
    assert len(rig.of(Scan)) == 2
    assert rig.outcome().x == 1.6
    rig.clock.t += DT
    rig.node.tick()  # no newer pose: nothing new to sense
    assert len(rig.of(Scan)) == 2


def test_a_stale_pose_is_not_sensed_around(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    rig.drive(1.5, 1.5)
    rig.clock.t += 0.75  # older than pose_max_age (0.5 s)
    rig.node.tick()
    assert len(rig.of(Scan)) == 1
    assert rig.node.detail.startswith("not sensing: pose stale")
    rig.drive(1.5, 1.5)
    assert len(rig.of(Scan)) == 2
    assert rig.node.detail == ""


def test_the_movers_wait_for_the_goal_then_move_on_wall_time(tmp_path: Path) -> None:
    rig = Rig(tmp_path, extra=MOVER)
    rig.drive(3.0, 5.0)
    rig.clock.t += 5.0  # paused: the mover stands at its start
    rig.drive(3.0, 5.0)
    obs = rig.of(TrackedObstacles)[-1]
    assert isinstance(obs, TrackedObstacles)
    assert (obs.obstacles[0].id, obs.obstacles[0].x, obs.obstacles[0].vx) == (7, 8.0, -0.5)
    rig.goal()
    assert rig.node.state == "running"
    rig.clock.t += 2.0 - DT
    rig.drive(3.0, 5.0)  # 2 s of wall time since the goal
    obs = rig.of(TrackedObstacles)[-1]
    assert isinstance(obs, TrackedObstacles)
    assert obs.obstacles[0].x == pytest.approx(7.0)
    assert rig.outcome().state == "running"


def test_reaching_the_goal_is_judged_and_a_new_goal_runs_again(tmp_path: Path) -> None:
    rig = Rig(tmp_path, extra="goal_tolerance: 0.5\n")
    rig.goal(6.5, 1.5)
    rig.drive(5.5, 1.5)
    assert rig.outcome().state == "running"
    rig.drive(6.125, 1.5)
    out = rig.outcome()
    assert (out.state, out.distance_to_goal, out.hit) == ("reached", 0.375, "")
    rig.goal(10.5, 1.5, gid=2)
    rig.drive(6.5, 1.5)
    assert rig.outcome().state == "running"


def test_a_collision_is_judged_latched_and_the_sensing_goes_on(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    rig.drive(3.5, 1.5)
    rig.drive(3.75, 1.5)  # overlaps the wall before the run starts: not judged yet
    assert rig.outcome().state == "paused"
    rig.goal()
    rig.drive(3.5, 1.5)
    assert rig.outcome().state == "running"
    rig.drive(3.875, 1.5)  # the disc reaches 0.125 m into the wall
    out = rig.outcome()
    assert (out.state, out.hit) == ("collision", "static")
    rig.goal()
    rig.drive(3.0, 1.5)  # the vehicle backs off: still sensed, still a collision
    out = rig.outcome()
    assert (out.state, out.x) == ("collision", 3.0)
    scan = rig.of(Scan)[-1]
    assert isinstance(scan, Scan)
    assert scan.ranges[3] == pytest.approx(1.0)


def test_the_scenario_timeout_is_in_wall_seconds_since_the_goal(tmp_path: Path) -> None:
    rig = Rig(tmp_path, extra="timeout: 2.0\n")
    rig.clock.t += 100.0  # waiting for the goal does not count
    rig.goal()
    rig.drive(1.5, 1.5)
    assert rig.outcome().state == "running"
    rig.clock.t += 2.0
    rig.drive(1.5, 1.5)
    assert rig.outcome().state == "timeout"


def test_a_bad_pose_is_dropped_and_counted(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    rig.vehicle.publish_raw(T.pose, b"\x93garbage")
    assert rig.node.bus.dropped_total == 1
    rig.clock.t += 1.0
    rig.node.tick()
    assert rig.frames == []
    rig.drive(1.5, 1.5)
    assert len(rig.of(Scan)) == 1
