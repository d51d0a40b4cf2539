"""services.global_planner.node on the in-memory bus with a stepped sim clock: it follows the
open GoalStatus (served to a late joiner), plans on the map server's newest map from a fresh
pose, and says so in a PlanResult either way."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.clearance import known_map_field
from common.clock import SimClock
from common.grid import OccupancyGrid
from common.kinematics import RobotParams
from common.maps import parse_ascii_grid
from common.messages import (
    GoalState,
    GoalStatus,
    Header,
    MapMsg,
    PathMsg,
    PlanResult,
    Pose2D,
    PoseStamped,
    ReplanRequest,
)
from common.node import NodeContext
from common.topics import Topics
from services.global_planner.config import GlobalPlannerConfig
from services.global_planner.node import GlobalPlannerNode

T = Topics()

# The goal's corner (x >= 8, y >= 6, rows 0-2) is walled off; (7.5, 6.5) is in the wall.
GRID = """\
.......@..
.......@..
.......@..
.......@@@
..........
..........
..........
..........
"""


def grid() -> OccupancyGrid:
    return parse_ascii_grid(GRID).grid


class Rig:
    """A planner, a fake map server (serving ``self.map``), and the keypoint side's bus."""

    def __init__(
        self,
        serve_map: bool = True,
        goal: GoalStatus | None = None,
        robot: RobotParams | None = None,
    ) -> None:
        self.net = MemoryNetwork()
        self.clock = SimClock()
        self.map = MapMsg.from_grid(Header(0.0, 1), grid(), 3)
        self.server = MemoryBus(self.net)
        if serve_map:
            self.server.serve(T.map, lambda: self.map)
        self.other = MemoryBus(self.net)
        self.goal = goal
        self.other.serve(T.goal_status, lambda: self.goal)  # keypoint_manager holds the goal
        self.results: list[PlanResult] = []
        self.paths: list[PathMsg] = []
        self.other.subscribe(T.plan_result, PlanResult, self.results.append)
        self.other.subscribe(T.path, PathMsg, self.paths.append)
        cfg = GlobalPlannerConfig(map_timeout=0.01)
        ctx = NodeContext(
            "global_planner",
            MemoryBus(self.net),
            T,
            self.clock,
            cfg,
            robot or RobotParams(),
            "sim",
            Path.cwd(),
            logging.getLogger("test.global_planner"),
        )
        self.node = GlobalPlannerNode(ctx)
        self.node.start()
        self.seq = 0

    def pose(self, x: float, y: float) -> None:
        self.seq += 1
        t = self.clock.now()
        self.other.publish(T.pose, PoseStamped(Header(t, self.seq), Pose2D(x, y, 0.0)))

    def status(
        self, goal_id: int, x: float, y: float, state: GoalState = "accepted", reason: str = ""
    ) -> None:
        self.seq += 1
        self.goal = GoalStatus(Header(self.clock.now(), self.seq), goal_id, x, y, None, state, "")
        self.other.publish(T.goal_status, self.goal)


@pytest.fixture
def rig() -> Rig:
    r = Rig()
    r.pose(1.5, 1.5)
    return r


def test_a_late_joiner_picks_up_the_active_goal_and_plans_for_it() -> None:
    active = GoalStatus(Header(0.0, 4), 7, 4.5, 6.5, None, "active", "")
    rig = Rig(goal=active)  # the status is served before the planner starts
    rig.pose(1.5, 1.5)
    rig.node.tick()
    assert [r.status for r in rig.results] == ["ok"]
    (path,) = rig.paths
    assert path.goal_id == 7
    assert path.map_version == 3  # the map server's version it planned on
    assert rig.results[0].goal_id == 7
    assert tuple(path.key_points[0]) == (1.5, 1.5)  # from the robot
    assert tuple(path.key_points[-1]) == (4.5, 6.5)  # to the goal
    assert tuple(path.poses[0]) == (1.5, 1.5)
    assert tuple(path.poses[-1]) == (4.5, 6.5)
    np.testing.assert_array_equal(rig.results[0].key_points, path.key_points)
    assert rig.results[0].length > 0
    rig.node.tick()
    assert len(rig.paths) == 1  # one plan per goal, not per tick


def test_a_closed_goal_served_at_start_is_not_planned() -> None:
    done = GoalStatus(Header(0.0, 4), 7, 4.5, 6.5, None, "succeeded", "")
    rig = Rig(goal=done)
    rig.pose(1.5, 1.5)
    rig.node.tick()
    assert rig.results == []


def test_a_new_goal_status_gives_a_path_carrying_its_id_and_map_version(rig: Rig) -> None:
    rig.status(11, 4.5, 6.5)
    rig.node.tick()
    assert [(r.status, r.goal_id) for r in rig.results] == [("ok", 11)]
    assert [(p.goal_id, p.map_version) for p in rig.paths] == [(11, 3)]
    assert rig.paths[0].header.seq == 1
    assert rig.results[0].header.seq == 1
    rig.status(11, 4.5, 6.5, "active")  # the same goal under way: no new plan
    rig.node.tick()
    assert len(rig.paths) == 1


def test_it_plans_on_the_newest_map(rig: Rig) -> None:
    rig.status(1, 4.5, 6.5)
    rig.node.tick()
    blocked = np.array(grid().blocked)
    blocked[5, 2:5] = True  # a new wall the map server marked
    rig.map = MapMsg.from_grid(Header(1.0, 2), grid().with_blocked(blocked), 4)
    rig.clock.advance(1.0)
    rig.pose(1.5, 1.5)
    rig.other.publish(T.replan, ReplanRequest(Header(1.0, 1), "blocked"))
    rig.node.tick()
    assert [p.map_version for p in rig.paths] == [3, 4]
    assert not np.array_equal(rig.paths[0].poses, rig.paths[1].poses)


def test_a_walled_off_goal_is_a_no_path_result_with_the_goal_id(rig: Rig) -> None:
    rig.status(5, 8.5, 6.5)  # row 1, column 8: walled off
    rig.node.tick()
    assert [(r.status, r.goal_id) for r in rig.results] == [("no_path", 5)]
    assert rig.results[0].message
    assert rig.results[0].key_points.shape == (0, 2)
    assert rig.results[0].length == 0.0
    assert rig.paths == []


def test_a_blocked_goal_is_a_goal_blocked_result(rig: Rig) -> None:
    rig.status(6, 7.5, 6.5)
    rig.node.tick()
    assert [(r.status, r.goal_id) for r in rig.results] == [("goal_blocked", 6)]
    assert rig.paths == []


def test_no_plan_without_a_fresh_pose_and_the_detail_says_why() -> None:
    rig = Rig()
    rig.status(2, 4.5, 6.5)
    rig.node.tick()
    assert rig.results == []
    assert rig.node.detail == "cannot plan: no pose yet"
    rig.pose(1.5, 1.5)
    rig.clock.advance(0.75)  # pose_max_age is 0.5 s
    rig.node.tick()
    assert rig.results == []
    assert rig.node.detail == "cannot plan: pose stale (0.75 s)"
    rig.pose(1.5, 1.5)  # the plan is still due: it goes out with the first fresh pose
    rig.node.tick()
    assert [(r.status, r.goal_id) for r in rig.results] == [("ok", 2)]
    assert rig.node.detail == ""


def test_it_waits_for_the_map() -> None:
    rig = Rig(serve_map=False)
    assert rig.node.waiting_for() == ["map"]
    rig.pose(1.5, 1.5)
    rig.status(3, 4.5, 6.5)
    rig.node.tick()
    assert rig.results == []  # no map: nothing to plan on (the goal stays due)
    rig.server.publish(T.map, rig.map)  # the map server's first publication
    assert rig.node.waiting_for() == []
    rig.node.tick()
    assert [(r.status, r.goal_id) for r in rig.results] == [("ok", 3)]
    assert rig.paths[0].map_version == 3


def test_replans_are_rate_limited_in_sim_time(rig: Rig) -> None:
    rig.status(1, 4.5, 6.5)
    rig.node.tick()
    rig.clock.advance(0.5)
    rig.pose(1.5, 1.5)
    rig.other.publish(T.replan, ReplanRequest(Header(0.5, 1), "too soon"))
    rig.node.tick()
    assert len(rig.results) == 1  # replan_interval is 1 s
    rig.clock.advance(1.0)
    rig.pose(2.5, 1.5)
    rig.other.publish(T.replan, ReplanRequest(Header(1.0, 2), "blocked"))
    rig.node.tick()
    assert len(rig.results) == 2
    assert tuple(rig.paths[-1].key_points[0]) == (2.5, 1.5)  # from where the robot is now
    assert rig.paths[-1].goal_id == 1


def test_replan_requests_without_an_open_goal_are_ignored(rig: Rig) -> None:
    rig.other.publish(T.replan, ReplanRequest(Header(0.0, 1), "nothing to do"))
    rig.node.tick()
    assert rig.results == []
    rig.status(1, 4.5, 6.5)
    rig.node.tick()
    rig.status(1, 4.5, 6.5, "succeeded")
    rig.clock.advance(2.0)
    rig.pose(4.5, 6.5)
    rig.other.publish(T.replan, ReplanRequest(Header(2.0, 2), "late"))
    rig.node.tick()
    assert len(rig.results) == 1


def test_a_new_goal_replaces_the_old_one(rig: Rig) -> None:
    rig.status(1, 4.5, 6.5)
    rig.node.tick()
    rig.status(2, 1.5, 6.5)
    rig.node.tick()
    assert [(p.goal_id, tuple(p.key_points[-1])) for p in rig.paths] == [
        (1, (4.5, 6.5)),
        (2, (1.5, 6.5)),
    ]


def test_a_transport_hiccup_plans_on_the_last_map_it_heard(
    rig: Rig, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from common.bus import BusError

    def fail(*_args: object, **_kw: object) -> None:
        raise BusError("get on map failed: timeout")

    monkeypatch.setattr(rig.node.bus, "get", fail)
    rig.status(8, 4.5, 6.5)
    with caplog.at_level(logging.WARNING, logger="test.global_planner"):
        rig.node.tick()
    assert [(r.status, r.goal_id) for r in rig.results] == [("ok", 8)]
    assert rig.paths[0].map_version == 3  # the one it got at start
    (record,) = [r for r in caplog.records if "did not answer" in r.getMessage()]
    assert len(record.getMessage()) < 200  # a line, not the map's bytes


def wall_map(
    version: int, north_open: bool, south_open: bool, wall: bool = True, north_gap: int = 2
) -> MapMsg:
    """20 m x 15 m, a wall down column 10 (rows 2-11) with a gap above (rows 0-1, or only
    row 1 with ``north_gap`` 1) and a wider one below (rows 12-14), either of which may be
    closed. From the start (row 7) the south gap is a little nearer."""
    b = np.zeros((15, 20), dtype=np.bool_)
    if wall:
        b[0:12, 10] = True
        b[2 - north_gap : 2, 10] = not north_open
        b[12:15, 10] = not south_open
    return MapMsg.from_grid(Header(float(version), version), OccupancyGrid(b, 1.0), version)


def ahead(path: PathMsg, d: float) -> tuple[float, float]:
    """The point ``d`` [m] along a path's first segment: where the robot got to since."""
    a, b = path.key_points[0], path.key_points[1]
    p = a + (b - a) * (d / float(np.hypot(*(b - a))))
    return float(p[0]), float(p[1])


def replan(rig: Rig, version: int, **kw: Any) -> PathMsg:
    """The robot a metre along the newest path asks for a replan on map ``version``
    (``wall_map`` of ``kw``)."""
    where = ahead(rig.paths[-1], 1.0)
    rig.map = wall_map(version, **kw)
    rig.clock.advance(float(version))  # [s] sim time: one replan a second
    rig.pose(*where)
    rig.other.publish(T.replan, ReplanRequest(Header(rig.clock.now(), version), "blocked"))
    rig.node.tick()
    return rig.paths[-1]


def north(path: PathMsg) -> bool:
    return bool(path.key_points[:, 1].max() > 11.0)


def south(path: PathMsg) -> bool:
    return bool(path.key_points[:, 1].min() < 4.0)


def test_commitment_keeps_a_clear_route_and_leaves_a_blocked_one() -> None:
    rig = Rig()
    rig.map = wall_map(1, north_open=True, south_open=False)
    rig.pose(1.5, 7.5)
    rig.status(1, 18.5, 7.5)
    rig.node.tick()
    assert north(rig.paths[-1])
    # The south gap opens: a little shorter than the north one, so no flip to it.
    kept = replan(rig, 2, north_open=True, south_open=True)
    assert north(kept)
    assert rig.results[-1].message.startswith("kept the current route")
    # The north gap closes: the route is blocked, and the south one replaces it.
    moved = replan(rig, 3, north_open=False, south_open=True)
    assert south(moved)
    assert "blocked" in rig.results[-1].message
    # The north gap opens again: the blocked north is remembered and the robot stays south.
    again = replan(rig, 4, north_open=True, south_open=True)
    assert south(again)
    # The wall goes: the straight route is clearly shorter and replaces the south one.
    straight = replan(rig, 5, north_open=True, south_open=True, wall=False)
    assert not north(straight)
    assert not south(straight)
    assert rig.node.commitment.flips == 0


def test_a_route_the_robot_makes_no_headway_on_is_given_up() -> None:
    rig = Rig()
    rig.map = wall_map(1, north_open=True, south_open=False)
    rig.pose(1.5, 7.5)
    rig.status(1, 18.5, 7.5)
    rig.node.tick()
    assert north(replan(rig, 2, north_open=True, south_open=True))  # headway: kept
    # Asked again from the same place: north counts as not working, south is taken.
    rig.map = wall_map(3, north_open=True, south_open=True)
    rig.clock.advance(3.0)
    rig.pose(*[float(c) for c in rig.paths[-1].key_points[0]])
    rig.other.publish(T.replan, ReplanRequest(Header(3.0, 3), "no progress for 10.0 s"))
    rig.node.tick()
    assert south(rig.paths[-1])
    assert rig.results[-1].message.startswith("no progress along the current route")


def test_without_commitment_every_replan_takes_the_new_route() -> None:
    rig = Rig()
    rig.node.cfg = GlobalPlannerConfig(map_timeout=0.01, commit=False)
    rig.map = wall_map(1, north_open=False, south_open=True)
    rig.pose(1.5, 7.5)
    rig.status(1, 18.5, 7.5)
    rig.node.tick()
    assert south(rig.paths[-1])
    assert north(replan(rig, 2, north_open=True, south_open=False))
    assert south(replan(rig, 3, north_open=False, south_open=True))


def test_remembered_blocks_that_close_every_way_are_set_aside() -> None:
    rig = Rig()
    # a north gap of one cell, which a remembered disc closes
    rig.map = wall_map(1, north_open=True, south_open=False, north_gap=1)
    rig.pose(1.5, 7.5)
    rig.status(1, 18.5, 7.5)
    rig.node.tick()
    assert north(rig.paths[-1])
    assert south(replan(rig, 2, north_open=False, south_open=True, north_gap=1))
    assert rig.node.commitment.remembered(rig.clock.now())  # the north gap, remembered
    # Now the south closes and the north opens again, well within the memory: the remembered
    # north place would leave no way at all, so the plan is made on the map alone.
    back = replan(rig, 3, north_open=True, south_open=False, north_gap=1)
    assert north(back)
    assert rig.results[-1].status == "ok"


# A wall across the south half with a gap in the east: from the south-west to the north-west
# the route turns twice, round the wall's end.
U_TURN = """\
............
............
............
............
@@@@@@@@....
@@@@@@@@....
............
............
............
............
"""


def test_a_car_gets_its_key_points_joined_by_arcs_it_can_turn() -> None:
    car = RobotParams(kinematics="car", min_turn_radius=1.0)
    plans = {}
    for name, robot in (("unicycle", RobotParams()), ("car", car)):
        rig = Rig(robot=robot)
        rig.map = MapMsg.from_grid(Header(0.0, 1), parse_ascii_grid(U_TURN).grid, 3)
        rig.pose(1.5, 1.5)
        rig.status(5, 1.5, 8.5)
        rig.node.tick()
        assert [r.status for r in rig.results] == ["ok"]
        plans[name] = rig.paths[0]
    uni, path = plans["unicycle"], plans["car"]
    assert len(uni.key_points) == 6  # start, four corners round the wall's end, goal
    # the corners are rounded: tangent points and points along each arc instead of them
    assert len(path.key_points) > len(uni.key_points)
    assert tuple(path.key_points[0]) == (1.5, 1.5)
    assert tuple(path.key_points[-1]) == (1.5, 8.5)
    assert tuple(path.poses[0]) == (1.5, 1.5)
    assert tuple(path.poses[-1]) == pytest.approx((1.5, 8.5))
    d = np.diff(path.poses, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    turn = np.abs(np.diff(heading)) / np.hypot(*d.T)[1:]
    assert turn.max() <= 1.001  # [1/m] never tighter than its 1 m turning radius
    assert np.hypot(*d.T).max() <= 0.1 + 1e-9  # poses every 0.1 m, for drawing and tracking
    # the route keeps the robot's disc off the wall
    blocked = parse_ascii_grid(U_TURN).grid
    fld = known_map_field(blocked, 0.05)
    assert fld.at_points(path.poses).min() >= car.radius
