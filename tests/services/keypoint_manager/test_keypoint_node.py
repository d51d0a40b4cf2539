"""services.keypoint_manager.node on the in-memory bus with a stepped sim clock: it holds the
goal (GoalStatus accepted -> active -> succeeded or aborted, published and served), walks the
robot along the newest path of that goal, and asks for a replan while the path is blocked."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.clock import SimClock
from common.grid import OccupancyGrid
from common.kinematics import RobotParams
from common.messages import (
    Goal,
    GoalStatus,
    Header,
    KeyPoint,
    MapMsg,
    PathMsg,
    PlanResult,
    Pose2D,
    PoseStamped,
    ReplanRequest,
    Scan,
    VehicleStatus,
)
from common.node import NodeContext
from common.topics import Topics
from services.keypoint_manager.config import KeypointManagerConfig
from services.keypoint_manager.node import KeypointManagerNode

T = Topics()
FREE = 6.0  # [m] range_max: no return
OPEN = OccupancyGrid(np.zeros((10, 10), dtype=np.bool_))
KPS = np.array([[1.5, 1.5], [8.5, 1.5]])  # along y = 1.5 to the goal (8.5, 1.5)


class Rig:
    """The manager, a fake map server, a sender of goals and paths, and the robot's sensors."""

    def __init__(self, serve_map: bool = True, **cfg: float) -> None:
        self.net = MemoryNetwork()
        self.clock = SimClock()
        self.maps = {0: MapMsg.from_grid(Header(0.0, 1), OPEN, 0)}
        self.server = MemoryBus(self.net)
        if serve_map:
            self.server.serve(T.map, lambda: self.maps[max(self.maps)])
        self.other = MemoryBus(self.net)
        self.statuses: list[GoalStatus] = []
        self.kps: list[KeyPoint] = []
        self.replans: list[ReplanRequest] = []
        self.other.subscribe(T.goal_status, GoalStatus, self.statuses.append)
        self.other.subscribe(T.keypoint, KeyPoint, self.kps.append)
        self.other.subscribe(T.replan, ReplanRequest, self.replans.append)
        ctx = NodeContext(
            "keypoint_manager",
            MemoryBus(self.net),
            T,
            self.clock,
            KeypointManagerConfig(**cfg),
            RobotParams(),
            "sim",
            Path.cwd(),
            logging.getLogger("test.keypoint_manager"),
        )
        self.node = KeypointManagerNode(ctx)
        self.node.start()
        self.seq = 0

    def next(self) -> Header:
        self.seq += 1
        return Header(self.clock.now(), self.seq)

    def map(self, version: int, grid: OccupancyGrid) -> None:
        self.maps[version] = MapMsg.from_grid(self.next(), grid, version)
        self.server.publish(T.map, self.maps[version])

    def goal(self, goal_id: int, x: float = 8.5, y: float = 1.5) -> None:
        self.other.publish(T.goal, Goal(self.next(), x, y, None, goal_id))

    def path(self, goal_id: int, map_version: int = 0, kps: np.ndarray = KPS) -> None:
        self.other.publish(T.path, PathMsg(self.next(), kps, kps, map_version, goal_id))

    def frame(self, x: float, ranges: tuple[float, ...] = (FREE,) * 4) -> None:
        """The robot at (x, 1.5) facing east; its scan stamped like its pose."""
        h = self.next()
        r = np.array(ranges, dtype=np.float32)
        self.other.publish(T.scan, Scan(h, 0.0, math.pi / 2, FREE, r))
        self.other.publish(T.pose, PoseStamped(h, Pose2D(x, 1.5, 0.0)))

    def step(self, dt: float, x: float, ranges: tuple[float, ...] = (FREE,) * 4) -> None:
        self.clock.advance(self.clock.now() + dt)
        self.frame(x, ranges)
        self.node.tick()

    def served(self) -> GoalStatus | None:
        return self.other.get(T.goal_status, GoalStatus, timeout=1.0)

    def states(self) -> list[str]:
        return [s.state for s in self.statuses]


@pytest.fixture
def rig() -> Rig:
    return Rig()


def test_it_waits_for_the_map() -> None:
    rig = Rig(serve_map=False)
    assert rig.node.waiting_for() == ["map"]
    rig.map(0, OPEN)
    assert rig.node.waiting_for() == []


def test_a_goal_is_accepted_published_and_served(rig: Rig) -> None:
    assert rig.served() is None  # no goal yet
    rig.goal(5, 8.5, 1.5)
    rig.node.tick()
    (st,) = rig.statuses
    assert (st.id, st.x, st.y, st.yaw, st.state, st.reason) == (5, 8.5, 1.5, None, "accepted", "")
    assert st.open
    served = rig.served()
    assert served is not None
    assert (served.id, served.state) == (5, "accepted")
    assert rig.kps == []  # no path yet: nothing to follow


def test_a_path_for_the_goal_makes_it_active_and_key_points_flow(rig: Rig) -> None:
    rig.goal(5)
    rig.node.tick()
    rig.path(4)  # an old goal's path: not this goal's
    rig.step(0.1, 1.5)
    assert rig.states() == ["accepted"]
    assert rig.kps == []
    rig.path(5)
    rig.step(0.1, 1.6)
    assert rig.states() == ["accepted", "active"]
    served = rig.served()
    assert served is not None
    assert served.state == "active"
    kp = rig.kps[-1]
    assert (kp.state, kp.index, kp.x, kp.y) == ("following", 1, 8.5, 1.5)
    assert kp.remaining == pytest.approx(6.9)
    assert kp.header.stamp == rig.clock.now()
    n = len(rig.kps)
    rig.step(0.1, 1.7)
    assert len(rig.kps) == n + 1  # one per new pose
    assert [k.header.seq for k in rig.kps] == list(range(1, len(rig.kps) + 1))


def test_arrival_succeeds_the_goal(rig: Rig) -> None:
    rig.goal(5)
    rig.node.tick()
    rig.path(5)
    rig.step(0.1, 1.5)
    rig.step(0.1, 8.4)  # within the goal tolerance (0.3 m)
    assert rig.kps[-1].state == "arrived"
    assert rig.states() == ["accepted", "active", "succeeded"]
    served = rig.served()
    assert served is not None
    assert (served.id, served.state, served.open) == (5, "succeeded", False)
    n = len(rig.kps)
    rig.step(0.1, 8.4)
    assert len(rig.kps) == n  # the goal is over: nothing more to follow


def test_a_failed_plan_for_the_goal_aborts_it_with_the_reason(rig: Rig) -> None:
    rig.goal(5)
    rig.node.tick()
    empty = np.zeros((0, 2))
    rig.other.publish(T.plan_result, PlanResult(rig.next(), "ok", "", 7.0, 9, 0.5, KPS, 5))
    rig.other.publish(
        T.plan_result, PlanResult(rig.next(), "no_path", "other goal", 0, 0, 0, empty, 4)
    )
    rig.node.tick()
    assert rig.states() == ["accepted"]
    rig.other.publish(
        T.plan_result, PlanResult(rig.next(), "no_path", "goal walled off", 0, 0, 0, empty, 5)
    )
    rig.node.tick()
    assert rig.states() == ["accepted", "aborted"]
    assert rig.statuses[-1].reason == "no_path: goal walled off"
    served = rig.served()
    assert served is not None
    assert (served.state, served.reason) == ("aborted", "no_path: goal walled off")


def test_a_new_goal_replaces_the_old_one(rig: Rig) -> None:
    rig.goal(5)
    rig.node.tick()
    rig.path(5)
    rig.step(0.1, 1.5)
    rig.goal(6, 1.5, 8.5)
    rig.step(0.1, 1.6)
    assert [(s.id, s.state) for s in rig.statuses] == [
        (5, "accepted"),
        (5, "active"),
        (6, "accepted"),
    ]
    rig.path(5)  # a late path of the old goal is not adopted
    rig.step(0.1, 1.7)
    assert rig.statuses[-1].state == "accepted"


def test_a_goal_and_its_path_in_one_tick_go_out_as_both_transitions(rig: Rig) -> None:
    rig.goal(5)
    rig.path(5)
    rig.step(0.1, 1.5)
    assert rig.states() == ["accepted", "active"]  # every transition, in order
    assert rig.kps[-1].state == "following"


def test_a_new_obstacle_on_the_path_blocks_it_and_asks_for_replans(rig: Rig) -> None:
    rig.goal(5)
    rig.path(5)
    rig.step(0.1, 1.5)
    assert rig.kps[-1].state == "following"
    wall = (2.9, FREE, FREE, FREE)  # a hit at (4.5, 1.5) ahead, not on the plan's map
    rig.step(0.1, 1.6, wall)
    assert rig.kps[-1].state == "blocked"
    assert len(rig.replans) == 1
    assert "new obstacle" in rig.replans[0].reason
    rig.step(0.1, 1.6, wall)  # request_period is 0.2 s: not yet
    assert len(rig.replans) == 1
    rig.step(0.1, 1.6, wall)
    assert len(rig.replans) == 2
    assert rig.statuses[-1].state == "active"  # blocked is the path's state, not the goal's


def test_hits_the_paths_map_version_explains_do_not_block(rig: Rig) -> None:
    blocked = np.zeros((10, 10), dtype=np.bool_)
    blocked[8, 4] = True  # the map server marked (4.5, 1.5): map v1
    rig.map(1, OccupancyGrid(blocked))
    wall = (2.9, FREE, FREE, FREE)
    rig.goal(5)
    detour = np.array([[1.5, 1.5], [3.5, 3.5], [8.5, 1.5]])
    rig.path(5, map_version=1, kps=detour)  # planned on v1, which has the obstacle
    rig.step(0.1, 1.5, wall)
    assert rig.kps[-1].state == "following"
    assert rig.replans == []
    rig.path(5, map_version=0)  # a path planned on v0 does not know it
    rig.step(0.1, 1.5, wall)
    assert rig.kps[-1].state == "blocked"
    assert len(rig.replans) == 1


def test_the_status_is_repeated_every_status_period(rig: Rig) -> None:
    rig.goal(5)
    rig.node.tick()
    assert len(rig.statuses) == 1
    rig.clock.advance(0.5)
    rig.node.tick()
    assert len(rig.statuses) == 1
    rig.clock.advance(1.0)  # status_period is 1 s
    rig.node.tick()
    assert len(rig.statuses) == 2
    a, b = rig.statuses
    assert (b.id, b.state) == (a.id, a.state)
    assert b.header.seq == a.header.seq + 1  # no gap: ticks that sent nothing used no seq
    assert b.header.stamp == 1.0
    rig.clock.advance(2.0)
    rig.node.tick()
    rig.clock.advance(2.5)
    rig.node.tick()
    assert [s.header.seq for s in rig.statuses] == [1, 2, 3]


def test_no_key_points_without_a_fresh_pose(rig: Rig) -> None:
    rig.goal(5)
    rig.path(5)
    rig.step(0.1, 1.5)
    n = len(rig.kps)
    rig.clock.advance(1.1)  # pose_max_age is 0.5 s: the last pose (at 0.1 s) is stale
    late = Header(0.1, 99)  # a late scan, swept where that pose was
    rig.other.publish(T.scan, Scan(late, 0.0, math.pi / 2, FREE, np.full(4, FREE, np.float32)))
    rig.node.tick()
    assert len(rig.kps) == n
    assert rig.node.detail == "not following: pose stale (1.00 s)"
    rig.step(0.1, 1.6)
    assert len(rig.kps) == n + 1
    assert rig.node.detail == ""


def test_the_same_goal_again_changes_nothing(rig: Rig) -> None:
    rig.goal(5)
    rig.path(5)
    rig.step(0.1, 1.5)
    assert rig.states() == ["accepted", "active"]
    rig.goal(5)  # goal_cmd sends the same goal again when it heard no status for it
    rig.step(0.1, 1.6)
    assert rig.states() == ["accepted", "active"]


def test_a_new_goal_never_follows_the_old_path(rig: Rig) -> None:
    rig.goal(5)
    rig.node.tick()
    rig.path(5)
    rig.step(0.1, 8.0)
    n = len(rig.kps)
    rig.goal(6, 1.5, 8.5)  # a new goal while the robot is near the old one
    rig.step(0.1, 8.4)  # within the old goal's tolerance
    assert rig.statuses[-1].id == 6
    assert rig.statuses[-1].state == "accepted"  # not succeeded: it has no path yet
    assert len(rig.kps) == n  # nothing to follow until goal 6's path arrives


def changes(rig: Rig) -> list[str]:
    """The goal's states in order, each once (the status is also sent again, unchanged)."""
    out: list[str] = []
    for state in rig.states():
        if not out or out[-1] != state:
            out.append(state)
    return out


def vehicle(stage: str, preflight: str = "") -> VehicleStatus:
    return VehicleStatus(Header(0.0, 1), "up", 0.1, "tcp:127.0.0.1:5760", "HOLD", 1, 3, None,
                         None, 0, 0, 0, 0, 0.0, 0.0, preflight, "", stage)  # fmt: skip


def test_a_goal_whose_vehicle_cannot_drive_for_vehicle_wait_is_aborted_with_why() -> None:
    rig = Rig(vehicle_wait=5.0)
    rig.goal(5)
    rig.node.tick()
    rig.path(5)
    rig.step(0.1, 1.5)
    held = "the pilot has it (mode HOLD, armed): mode changed to HOLD by the pilot"
    rig.other.publish(T.vehicle, vehicle("pilot", held))
    rig.step(0.5, 1.5)  # the wait starts at the first tick that hears it
    for _ in range(9):  # 4.5 s: still waiting
        rig.step(0.5, 1.5)
    assert changes(rig) == ["accepted", "active"]
    rig.step(0.5, 1.5)  # 5 s
    assert changes(rig) == ["accepted", "active", "aborted"]
    assert rig.statuses[-1].reason == f"the vehicle could not drive for 5 s: {held}"


def test_a_vehicle_that_drives_again_in_time_keeps_the_goal() -> None:
    rig = Rig(vehicle_wait=5.0)
    rig.goal(5)
    rig.node.tick()
    rig.path(5)
    rig.other.publish(T.vehicle, vehicle("arming", "not armed: arming"))
    for _ in range(40):
        rig.step(0.1, 1.5)
    rig.other.publish(T.vehicle, vehicle("driving"))
    for _ in range(80):
        rig.step(0.1, 1.5)
    assert changes(rig) == ["accepted", "active"]
    waits = Rig()  # vehicle_wait 0: it waits however long
    waits.goal(5)
    waits.node.tick()
    waits.path(5)
    waits.other.publish(T.vehicle, vehicle("no_link", "no heartbeat for 60.0 s"))
    for _ in range(100):
        waits.step(1.0, 1.5)
    assert changes(waits) == ["accepted", "active"]


def test_an_accepted_goal_without_a_path_asks_for_one_every_path_wait(rig: Rig) -> None:
    # the path went out while the router between them restarted: nobody sends it again unasked
    rig.goal(7)
    rig.step(0.0, 1.5)
    rig.step(1.9, 1.5)
    assert rig.replans == []
    rig.step(0.1, 1.5)  # path_wait (2 s) since the goal
    assert [r.reason for r in rig.replans] == ["no path for goal 7"]
    rig.step(1.0, 1.5)
    assert len(rig.replans) == 1
    rig.step(1.0, 1.5)  # path_wait again
    assert len(rig.replans) == 2
    rig.path(7)
    rig.step(0.1, 1.5)
    rig.step(5.0, 1.6)
    assert rig.states()[-1] == "active"
    assert len(rig.replans) == 2  # a goal with its path asks no more
