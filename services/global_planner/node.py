"""global_planner: plans for the active goal, and again on a replan request, on the newest map.

The goal comes from the service that holds it (``goal_status``, served to late joiners, so a
restarted planner picks up the active goal by itself). For a new open goal, or a
ReplanRequest while one is open (at most every ``replan_interval`` s), it fetches the map
server's newest grid (``get``; the last published one if that fails), plans from the robot's
fresh pose (the nearest free cell when the robot's own cell has been marked) and publishes
the Path (key points in world metres, the robot's position first, the goal last; the map
version and goal id it was planned for) and a PlanResult. A failure is a PlanResult with the
error's status code, never silence. For a car (robot.kinematics car) the key points are
joined by arcs it can turn (car_path.py) from its heading, and the Path is that route.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from common.clearance import DistanceField, known_map_field
from common.grid import OccupancyGrid
from common.messages import (
    GoalStatus,
    MapMsg,
    PathMsg,
    PlanResult,
    PlanStatus,
    PoseStamped,
    ReplanRequest,
)
from common.node import Node, NodeContext
from services.global_planner.car_path import car_path
from services.global_planner.config import GlobalPlannerConfig
from services.global_planner.errors import PlanningError
from services.global_planner.planner import IMPROVED, TRADITIONAL, GridPlanner, for_costmap
from services.global_planner.routes import Commitment, rest_of


class Due(Enum):
    """What a plan is due for."""

    GOAL = "goal"  # a new goal: a new route, the old one's commitment forgotten
    REPLAN = "replan"  # asked again for the same goal


@dataclass(frozen=True)
class Pending:
    """A plan that is due, and why (the logs say it)."""

    due: Due
    reason: str = ""  # the ReplanRequest's

    def __str__(self) -> str:
        return self.due.value if self.due is Due.GOAL else f"{self.due.value}: {self.reason}"


class GlobalPlannerNode(Node):
    tick_period = 0.02

    def __init__(self, ctx: NodeContext[GlobalPlannerConfig]) -> None:
        super().__init__(ctx)
        self.cfg: GlobalPlannerConfig = ctx.config
        self.radius = ctx.robot.radius  # [m]
        self.robot = ctx.robot
        self.fields: tuple[OccupancyGrid, DistanceField] | None = None  # a car's, last grid
        base = IMPROVED if self.cfg.algorithm == "improved" else TRADITIONAL
        self.options = for_costmap(base, self.cfg.costmap, self.radius, self.cfg.inflation)
        self.map: MapMsg | None = None
        self.goal: GoalStatus | None = None
        self.pending: Pending | None = None  # the plan that is due, if one is
        self.last_plan = -math.inf  # [s] node clock
        self.plans = 0
        self.commitment = Commitment(self.cfg.commitment)
        # Loads (or compiles) the search kernels before the node reports ready.
        GridPlanner(OccupancyGrid(np.zeros((2, 2), dtype=np.bool_), 1.0)).plan((0, 0), (1, 1))

    def start(self) -> None:
        t = self.topics
        self.pose = self.latest("pose", t.pose, PoseStamped, self.cfg.pose_max_age)
        self.subscribe(t.replan, ReplanRequest, self._on_replan)
        self.follow(t.goal_status, GoalStatus, self._on_goal_status, self.cfg.map_timeout)
        self.follow(t.map, MapMsg, self._on_map, self.cfg.map_timeout)

    def waiting_for(self) -> list[str]:
        return ["map"] if self.map is None else []

    def _on_goal_status(self, msg: GoalStatus) -> None:
        with self.lock:
            if msg.open and (self.goal is None or msg.id != self.goal.id):
                self.goal = msg
                self.pending = Pending(Due.GOAL)
            elif not msg.open and self.goal is not None and msg.id == self.goal.id:
                self.goal, self.pending = None, None
        self.wake.set()

    def _on_replan(self, msg: ReplanRequest) -> None:
        now = self.clock.now()
        with self.lock:
            if self.goal is None:
                return
            if now < self.last_plan:  # the sim restarted
                self.last_plan = -math.inf
            if now - self.last_plan >= self.cfg.replan_interval and self.pending is None:
                self.pending = Pending(Due.REPLAN, msg.reason)
        self.wake.set()

    def _on_map(self, msg: MapMsg) -> None:
        with self.lock:  # one reliable, ordered publisher: the newest arrival is the newest map
            self.map = msg

    def newest_map(self) -> MapMsg | None:
        try:
            msg = self.bus.get(self.topics.map, MapMsg, timeout=self.cfg.map_timeout)
        except Exception:  # a transport hiccup: plan on what we have
            self.log.warning("map server did not answer; planning on the last map it sent")
            msg = None
        if msg is not None:
            self._on_map(msg)
        with self.lock:
            return self.map

    def tick(self) -> None:
        with self.lock:
            if self.pending is None or self.goal is None:
                self.detail = "" if self.goal is not None else "idle: no goal"
                return
            goal = self.goal
        pose = self.pose.fresh()
        if pose is None:
            self.detail = f"cannot plan: {self.pose.why_not()}"
            return
        with self.lock:
            why, self.pending = self.pending, None
        self.detail = ""
        self.plan(goal, pose, why)

    def plan(self, goal: GoalStatus, pose: PoseStamped, why: Pending) -> None:
        msg = self.newest_map()
        if msg is None:
            if self.pending is None:  # no map yet: the plan stays due
                self.pending = why
            return
        now = self.clock.now()
        if why.due is Due.GOAL:
            self.commitment.reset()
        start_xy = (pose.pose.x, pose.pose.y)
        goal_xy = (goal.x, goal.y)
        plain = msg.to_grid("map_server")
        grid = plain
        if self.cfg.commit:
            grid = remembered_blocks(
                plain, self.commitment.remembered(now), self.radius, start_xy, goal_xy
            )
        self.last_plan = now
        planner = GridPlanner(grid)
        try:
            try:
                res, kps = planner.plan_from_pose(start_xy, goal_xy, self.options, self.radius)
            except PlanningError:
                if grid is plain:
                    raise
                # The remembered places close every way: they are a guess (a mover may have
                # left), the map is not, so plan on the map alone.
                self.log.info("%s: the remembered blocked places close every way; without", why)
                grid = plain
                planner = GridPlanner(grid)
                res, kps = planner.plan_from_pose(start_xy, goal_xy, self.options, self.radius)
        except PlanningError as exc:
            self.log.warning("%s: %s (%s)", why, exc.status, exc)
            self.bus.publish(
                self.topics.plan_result,
                PlanResult(
                    self.header(self.topics.plan_result),
                    exc.status,
                    str(exc),
                    0.0,
                    0,
                    0.0,
                    np.zeros((0, 2)),
                    goal.id,
                ),
            )
            return
        if self.robot.is_car:
            key_points, poses = self.car_route(grid, kps, pose.pose.yaw, why)
        else:
            poses = [grid.cell_to_world(float(x), float(y)) for x, y in res.path]
            poses[0], poses[-1] = start_xy, goal_xy
            key_points = np.array(kps, dtype=np.float64).reshape(-1, 2)
        verdict = ""
        if self.cfg.commit:
            current = self.commitment.route
            blocked_at = None
            if current is not None:
                rest = rest_of(current, start_xy)
                skip = self.radius + grid.resolution  # where the robot itself stands
                blocked_at = planner.first_blocked(rest, self.options, skip)
            decision = self.commitment.decide(now, start_xy, key_points, blocked_at)
            verdict = decision.why
            if decision.adopt:
                self.commitment.commit(key_points)
            elif current is not None:
                key_points = rest_of(current, start_xy)
                poses = [tuple(p) for p in key_points]
        length = (
            float(np.hypot(*np.diff(key_points, axis=0).T).sum()) if len(key_points) > 1 else 0.0
        )
        self.plans += 1
        self.log.info(
            "%s: ok on map v%d, %d key points, %.2f m, %.1f ms%s",
            why,
            msg.version,
            len(key_points),
            length,
            res.plan_ms,
            f" ({verdict})" if verdict else "",
        )
        self.bus.publish(
            self.topics.path,
            PathMsg(
                self.header(self.topics.path), np.array(poses), key_points, msg.version, goal.id
            ),
        )
        self.bus.publish(
            self.topics.plan_result,
            PlanResult(
                self.header(self.topics.plan_result),
                PlanStatus.OK,
                verdict,
                length,
                res.expanded,
                res.plan_ms,
                key_points,
                goal.id,
            ),
        )

    def car_route(
        self, grid: OccupancyGrid, kps: list[tuple[float, float]], yaw: float, why: Pending
    ) -> tuple[np.ndarray, list[tuple[float, float]]]:
        """The key points joined by arcs the car can turn, and that route's poses."""
        old = self.fields
        if old is None or not (
            old[0].resolution == grid.resolution
            and old[0].origin == grid.origin
            and np.array_equal(old[0].blocked, grid.blocked)
        ):  # one field per map, not per replan; finer than 0.1 m buys the arcs nothing
            self.fields = (grid, known_map_field(grid, min(0.1, grid.resolution)))
        assert self.fields is not None
        fld = self.fields[1]
        route = car_path(
            kps,
            yaw,
            self.robot.min_turn_radius,
            self.radius,
            fld.at_points,
            fld.resolution / 2.0,
            self.cfg.car,
        )
        if route.corners:
            where = ", ".join(f"({x:.1f}, {y:.1f})" for x, y in route.corners)
            self.log.warning("%s: no arc the car can turn fits at %s; kept as corners", why, where)
        return route.key_points, [(float(x), float(y)) for x, y in route.poses]


def remembered_blocks(
    grid: OccupancyGrid,
    points: list[tuple[float, float]],
    radius: float,
    start: tuple[float, float],
    goal: tuple[float, float],
) -> OccupancyGrid:
    """``grid`` with a disc of ``radius`` [m] blocked around each point where an earlier route
    was blocked; a disc that would cover the robot or the goal is left out."""
    if not points:
        return grid
    blocked = grid.blocked.copy()
    h, w = blocked.shape
    rows, cols = np.mgrid[0:h, 0:w]
    cx = grid.origin[0] + (cols + 0.5) * grid.resolution
    cy = grid.origin[1] + (h - 1 - rows + 0.5) * grid.resolution
    reach = radius + grid.resolution / 2.0
    for px, py in points:
        if min(math.dist((px, py), start), math.dist((px, py), goal)) <= reach + radius:
            continue
        blocked |= np.hypot(cx - px, cy - py) <= reach
    return grid.with_blocked(blocked)
