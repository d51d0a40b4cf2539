"""services.local_planner.node on the in-memory bus with a stepped sim clock, fed the way a
vehicle feeds it: the pose from the autopilot and the scan from the lidar, two publishers with
unrelated sequence numbers, their own clock's jittered stamps and their own rates; no tracker
and no odometry. It commands on every new pose, and stops (saying why) when an input it needs
goes stale."""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.clock import SimClock
from common.grid import OccupancyGrid
from common.kinematics import RobotParams
from common.messages import (
    Candidates,
    FollowState,
    GoalStatus,
    Header,
    KeyPoint,
    LocalPlannerStatus,
    LocalState,
    MapMsg,
    PathMsg,
    Pose2D,
    PoseStamped,
    ReplanRequest,
    Scan,
    Twist,
)
from common.node import NodeContext
from common.topics import Topics
from services.local_planner.config import LocalPlannerConfig
from services.local_planner.controller import LocalCommand
from services.local_planner.node import LocalPlannerNode

T = Topics()
STEP = 0.005  # [s] node clock between ticks
POSE_PERIOD = 0.05  # [s] the autopilot at 20 Hz
SCAN_PERIOD = 0.1  # [s] the lidar at 10 Hz ...
SCAN_OFFSET = 0.03  # [s] ... sweeping 30 ms after the poses
KP_PERIOD = 0.2  # [s] the key-point manager
EPOCH = 1000.0  # [s] the vehicle's clock: not the node's
RANGE_MAX = 8.0  # [m]
BEAMS = 72
GOAL = (14.5, 2.5)
OPEN = OccupancyGrid(np.zeros((5, 16), dtype=np.bool_))  # 16 m x 5 m, nothing in the way


@dataclass
class Vehicle:
    """The node and what a vehicle sends it; the robot drives the commands it gets."""

    cfg: LocalPlannerConfig = field(default_factory=LocalPlannerConfig)
    serve_map: bool = True

    def __post_init__(self) -> None:
        self.net = MemoryNetwork()
        self.clock = SimClock()
        self.rng = np.random.default_rng(7)
        self.autopilot = MemoryBus(self.net)
        self.lidar = MemoryBus(self.net)
        self.manager = MemoryBus(self.net)
        self.server = MemoryBus(self.net)
        if self.serve_map:
            self.server.serve(T.map, lambda: MapMsg.from_grid(Header(0.0, 1), OPEN, 0))
        self.cmds: list[Twist] = []
        self.replans: list[ReplanRequest] = []
        self.manager.subscribe(T.cmd_vel, Twist, self.cmds.append)
        self.manager.subscribe(T.replan, ReplanRequest, self.replans.append)
        ctx = NodeContext(
            "local_planner",
            MemoryBus(self.net),
            T,
            self.clock,
            self.cfg,
            RobotParams(),
            "sim",
            Path.cwd(),
            logging.getLogger("test.local_planner"),
        )
        self.node = LocalPlannerNode(ctx)
        self.node.start()
        self.x, self.y, self.yaw = 1.5, 2.5, 0.0
        self.pose_seq, self.scan_seq, self.kp_seq = 1000, 0, 0
        self.t = 0.0
        self.last_pose = self.last_scan = self.last_kp = -math.inf  # [s] node clock, sent
        self.kp_state: FollowState = "following"
        self.lidar_offset = 0.0  # [s] the lidar's clock minus the autopilot's

    def stamp(self, offset: float = 0.0) -> float:
        """The vehicle clock now, as a sensor stamps it (a few ms of jitter)."""
        return EPOCH + offset + self.t + float(self.rng.uniform(-0.004, 0.004))

    def send_pose(self) -> None:
        self.pose_seq += 1
        msg = PoseStamped(Header(self.stamp(), self.pose_seq), Pose2D(self.x, self.y, self.yaw))
        self.autopilot.publish(T.pose, msg)
        self.last_pose = self.t

    def send_scan(self) -> None:
        self.scan_seq += 1
        ranges = np.full(BEAMS, RANGE_MAX, dtype=np.float32)
        inc = 2 * math.pi / BEAMS
        self.lidar.publish(
            T.scan,
            Scan(
                Header(self.stamp(self.lidar_offset), self.scan_seq),
                -math.pi,
                inc,
                RANGE_MAX,
                ranges,
            ),
        )
        self.last_scan = self.t

    def send_keypoint(self) -> None:
        self.kp_seq += 1
        d = math.dist((self.x, self.y), GOAL)
        msg = KeyPoint(Header(self.t, self.kp_seq), 1, *GOAL, 0.0, d, self.kp_state)
        self.manager.publish(T.keypoint, msg)
        self.last_kp = self.t

    def run(
        self, seconds: float, pose: bool = True, scan: bool = True, keypoint: bool = True
    ) -> None:
        """``seconds`` of node clock, 5 ms a tick; the robot follows the newest command."""
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.t = round(self.t + STEP, 9)
            self.clock.advance(self.t)
            k = round(self.t / STEP)
            if pose and k % round(POSE_PERIOD / STEP) == 0:
                self.send_pose()
            if scan and (k - round(SCAN_OFFSET / STEP)) % round(SCAN_PERIOD / STEP) == 0:
                self.send_scan()
            if keypoint and k % round(KP_PERIOD / STEP) == 0:
                self.send_keypoint()
            self.node.tick()
            v, w = (self.cmds[-1].v, self.cmds[-1].w) if self.cmds else (0.0, 0.0)
            self.yaw += w * STEP
            self.x += v * math.cos(self.yaw) * STEP
            self.y += v * math.sin(self.yaw) * STEP

    def cmds_after(self, t: float) -> list[Twist]:
        return [c for c in self.cmds if c.header.stamp > t + 1e-9]


def is_stop(c: Twist) -> bool:
    return (c.v, c.w) == (0.0, 0.0)


@pytest.fixture(scope="module")
def driving() -> Vehicle:
    """Two seconds of driving toward the key point."""
    v = Vehicle()
    v.run(2.0)
    return v


def test_commands_flow_on_every_new_pose_toward_the_key_point(driving: Vehicle) -> None:
    v = driving
    assert v.node.detail == ""
    n_poses = v.pose_seq - 1000
    assert n_poses == 40
    # the key point first arrives at 0.2 s: a command per pose from then on
    assert len(v.cmds) == len([t for t in np.arange(1, 41) * POSE_PERIOD if t >= 0.2 - 1e-9])
    stamps = [c.header.stamp for c in v.cmds]
    assert stamps == sorted(stamps)
    assert all(c.header.stamp == pytest.approx(round(c.header.stamp / 0.05) * 0.05) for c in v.cmds)
    assert [c.header.seq for c in v.cmds] == list(range(1, len(v.cmds) + 1))
    assert v.cmds[-1].v > 0.5  # under way, straight at it
    assert abs(v.cmds[-1].w) < 0.2
    assert v.x > 2.0  # it drove east, toward the key point
    assert abs(v.y - 2.5) < 0.1


def pose_stopped() -> Vehicle:
    v = Vehicle()
    v.run(2.0)
    assert v.cmds[-1].v > 0.5
    assert v.last_pose == 2.0
    v.run(0.5, pose=False)
    return v


def test_a_stale_pose_stops_the_robot_within_half_a_second() -> None:
    v = pose_stopped()
    last = v.last_pose
    after = v.cmds_after(last)
    assert after, "no command after the pose stopped coming"
    assert is_stop(after[-1])  # 0.5 s after the last pose: stopped ...
    assert v.node.detail.startswith("stopped: pose stale (")  # ... and it says why
    first_stop = next(c for c in after if is_stop(c))
    assert all(not is_stop(c) for c in after if c.header.stamp < first_stop.header.stamp)
    assert all(is_stop(c) for c in after if c.header.stamp >= first_stop.header.stamp)
    # it keeps saying stop, every control period, while the pose stays away
    v.run(1.0, pose=False)
    tail = [c for c in v.cmds_after(last) if c.header.stamp >= first_stop.header.stamp]
    assert all(is_stop(c) for c in tail)
    assert len(tail) >= 10
    gaps = np.diff([c.header.stamp for c in tail])
    assert max(gaps) <= v.cfg.dwa.control_period + STEP + 1e-9
    assert v.node.detail.startswith("stopped: pose stale (")


def test_when_the_pose_comes_back_it_drives_again() -> None:
    v = pose_stopped()
    v.run(1.0)
    assert v.node.detail == ""
    assert v.cmds[-1].v > 0.0


def test_a_stale_scan_stops_the_robot() -> None:
    v = Vehicle()
    v.run(2.0)
    assert v.cmds[-1].v > 0.5
    v.run(1.0, scan=False)
    last = v.last_scan
    after = v.cmds_after(last)
    first_stop = next(c for c in after if is_stop(c))
    # scan_max_age is 0.5 s; the next pose (20 Hz) then stops it
    assert last + v.cfg.scan_max_age < first_stop.header.stamp <= last + 0.5 + POSE_PERIOD + 0.01
    assert all(is_stop(c) for c in after if c.header.stamp >= first_stop.header.stamp)
    assert v.node.detail.startswith("stopped: scan stale (")


def test_a_stale_key_point_stops_the_robot() -> None:
    v = Vehicle()
    v.run(2.0)
    v.run(1.5, keypoint=False)
    last = v.last_kp
    first_stop = next(c for c in v.cmds_after(last) if is_stop(c))
    # the next pose after keypoint_max_age stops it
    limit = last + v.cfg.keypoint_max_age + POSE_PERIOD + 0.01
    assert last + v.cfg.keypoint_max_age < first_stop.header.stamp <= limit
    assert v.node.detail.startswith("stopped: keypoint stale (")


def test_a_robot_held_by_a_stale_key_point_drives_on_without_a_recovery() -> None:
    v = Vehicle()
    v.run(2.0)
    statuses: list[LocalPlannerStatus] = []
    v.manager.subscribe(T.local_status, LocalPlannerStatus, statuses.append)
    held = 2 * v.cfg.controller.stuck_time  # [s] the key points cut off, the robot at rest
    v.run(held, keypoint=False)
    assert v.node.detail.startswith("stopped: keypoint stale (")
    v.run(1.0)
    assert v.cmds[-1].v > 0.5  # the time held counted, it would turn on the spot (a recovery)
    assert all(s.state is LocalState.DRIVING for s in statuses), statuses


def test_idle_without_a_key_point_publishes_nothing() -> None:
    v = Vehicle()
    v.run(1.5, keypoint=False)
    assert v.cmds == []
    assert v.node.detail == "idle: no goal under way"
    assert v.node.waiting_for() == []


def test_scans_on_another_clock_are_never_paired_with_the_poses() -> None:
    """A lidar stamping on its own clock (not the autopilot's) gives no scan to drive on."""
    v = Vehicle()
    v.run(1.0)
    assert v.cmds[-1].v > 0.0
    v.lidar_offset = 50.0
    v.run(0.6)
    assert is_stop(v.cmds[-1])
    assert v.node.detail == "stopped: no pose at the scan's stamp"
    v.lidar_offset = 0.0
    v.run(0.6)
    assert v.node.detail == ""
    assert not is_stop(v.cmds[-1])


def test_arrived_and_a_goal_that_is_over_hold_the_robot() -> None:
    v = Vehicle()
    v.run(1.0)
    v.kp_state = "arrived"
    v.run(0.5)
    assert is_stop(v.cmds[-1])
    assert v.node.detail == "holding: arrived"
    v.kp_state = "following"
    v.run(0.5)
    assert not is_stop(v.cmds[-1])
    st = GoalStatus(Header(v.t, 1), 1, *GOAL, None, "succeeded", "")
    v.manager.publish(T.goal_status, st)
    v.run(0.5)
    assert is_stop(v.cmds[-1])
    assert v.node.detail == "holding: the goal is over"


def test_without_a_map_it_stops_and_waits_for_one() -> None:
    v = Vehicle(serve_map=False)
    assert v.node.waiting_for() == ["map"]
    v.run(0.5)
    assert v.cmds
    assert all(is_stop(c) for c in v.cmds)
    assert v.node.detail == "stopped: no map yet"
    v.server.publish(T.map, MapMsg.from_grid(Header(0.0, 1), OPEN, 0))
    assert v.node.waiting_for() == []
    v.run(1.0)
    assert v.cmds[-1].v > 0.0


def test_a_new_path_resets_the_planner_and_odometry_is_used_when_fresh() -> None:
    v = Vehicle()
    v.run(1.0)
    v.manager.publish(T.path, PathMsg(Header(v.t, 1), np.zeros((2, 2)), np.zeros((2, 2)), 0, 1))
    v.run(0.2)
    assert v.node.path_used == 1
    assert v.cmds[-1].v > 0.0
    # odometry reporting a standstill: the dynamic window starts from it, not the last command
    before = v.cmds[-1].v
    v.manager.publish(T.odom, Twist(Header(v.t, 1), 0.0, 0.0))
    v.run(0.05)
    assert v.cmds[-1].v < before


def test_rollouts_go_out_at_a_lower_rate() -> None:
    v = Vehicle()
    sets: list[Candidates] = []
    v.manager.subscribe(T.candidates, Candidates, sets.append)
    v.run(1.3)
    period = v.cfg.candidates_period
    driven = 1.3 - 0.2  # commands from the first key point (0.2 s) on
    assert len(sets) == 1 + int(driven // period + 1e-9)
    c = sets[0]
    n = c.trajectories.shape[0]
    assert n == v.cfg.dwa.v_samples * v.cfg.dwa.w_samples
    assert c.trajectories.shape[2] == 2
    assert 0 <= c.best < n
    assert c.admissible[c.best] == 1
    assert c.scores[c.best] == c.scores.max()


def test_with_a_lookahead_it_steers_along_a_path_heard_before_the_first_key_point() -> None:
    # The path swings north of the straight line to the key point: a robot steering for the
    # key point keeps y = 2.5; one steering 2 m along the path turns north with it.
    v = Vehicle(cfg=LocalPlannerConfig(lookahead=2.0))
    xs = np.linspace(1.5, 14.5, 131)
    route = np.column_stack((xs, 2.5 + 1.5 * np.sin(np.pi * (xs - 1.5) / 13.0)))
    v.manager.publish(T.path, PathMsg(Header(0.0, 1), route, route[[0, -1]], 0, 1))
    v.run(0.3, keypoint=False)  # the path first; nothing drives yet
    assert v.cmds == []
    v.run(2.0)
    assert v.y > 2.7  # it followed the path's bend north
    plain = Vehicle()
    plain.manager.publish(T.path, PathMsg(Header(0.0, 1), route, route[[0, -1]], 0, 1))
    plain.run(0.3, keypoint=False)
    plain.run(2.0)
    assert abs(plain.y - 2.5) < 0.05  # the key point dead ahead: straight on


def test_the_state_machine_is_published_when_it_changes_and_served() -> None:
    """A key point behind the robot: it turns on the spot to face it, then drives; each status
    differs from the one before (sent on change), and a late joiner is served the newest."""
    v = Vehicle()
    statuses: list[LocalPlannerStatus] = []
    v.manager.subscribe(T.local_status, LocalPlannerStatus, statuses.append)
    v.yaw = math.pi  # facing west, the key point east
    v.run(6.0)
    seen = [(s.state, s.transition) for s in statuses]
    assert seen[:2] == [("rotating", "faces_away"), ("rotating", "keeps_turning")]
    assert seen[-1] == ("driving", "drives")
    assert all(a != b for a, b in itertools.pairwise(seen))
    assert all((s.recoveries, s.refused) == (0, 0) for s in statuses)
    assert [s.header.seq for s in statuses] == list(range(1, len(statuses) + 1))
    assert v.manager.get(T.local_status, LocalPlannerStatus, timeout=1.0) == statuses[-1]


def test_a_non_finite_command_from_the_core_is_never_published() -> None:
    """Should the core ever compute NaN or inf, the node brakes and says why (the Twist could
    not hold it: without the check the node would die), and drives again once it is finite."""
    v = Vehicle()
    v.run(1.0)
    assert v.cmds[-1].v > 0.0
    assert v.node.local is not None
    step = v.node.local.step
    for bad in (math.nan, math.inf, -math.inf):

        def broken(*args: object, bad: float = bad) -> LocalCommand:
            cmd = step(*args)  # type: ignore[arg-type]
            return dataclasses.replace(cmd, v=bad)

        v.node.local.step = broken  # type: ignore[method-assign]
        n = len(v.cmds)
        v.run(0.2)
        assert len(v.cmds) > n
        assert all(is_stop(c) for c in v.cmds[n:])
        assert v.node.detail.startswith("stopped: the planner's command was not finite (")
    v.node.local.step = step  # type: ignore[method-assign]
    v.run(0.5)
    assert v.node.detail == ""
    assert v.cmds[-1].v > 0.0
    assert all(math.isfinite(c.v) and math.isfinite(c.w) for c in v.cmds)
