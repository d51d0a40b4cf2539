"""global_planner: plans on a goal or a replan request, on the newest grid.

On a Goal (or a ReplanRequest while a goal is set, at most every ``replan_interval`` sim
seconds) it fetches the map server's newest grid (``get``; the last published one if that
fails), plans from the robot's cell (the nearest free one when the robot's own cell has been
marked) to the goal, and publishes the grid it used (``plan_map``), the Path (key points in
world metres from GridPlanner.plan_from_pose: the robot's position first, the goal last) and
a PlanResult. A failure is a PlanResult with the error's status code, never silence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from common.grid import OccupancyGrid
from common.messages import Goal, MapMsg, Path, PlanResult, PoseStamped, ReplanRequest
from services.common_node import Node, NodeContext, run_service
from services.global_planner.errors import PlanningError
from services.global_planner.planner import IMPROVED, TRADITIONAL, GridPlanner


@dataclass(frozen=True)
class GlobalPlannerConfig:
    """These defaults are the only defaults."""

    algorithm: Literal["improved", "astar"] = "improved"  # the paper's improved or plain A*
    replan_interval: float = 1.0  # [s] sim, between replans at most
    map_timeout: float = 0.5  # [s] wall, for the newest grid from the map server

    def __post_init__(self) -> None:
        if not (self.replan_interval >= 0 and self.map_timeout > 0):
            raise ValueError("replan_interval must be >= 0 and map_timeout > 0")


class GlobalPlannerNode(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.cfg = ctx.config.global_planner
        self.options = IMPROVED if self.cfg.algorithm == "improved" else TRADITIONAL
        self.grid: OccupancyGrid = ctx.scenario.grid  # until the map server says otherwise
        self.radius = ctx.scenario.spec.robot.radius  # [m]
        self.goal: Goal | None = None
        self.pose: PoseStamped | None = None
        self.pending = ""  # why a plan is due ("" = none)
        self.last_plan = -math.inf  # [s] sim
        self.plans = 0
        self.tick_period = 0.02
        GridPlanner(self.grid)  # compiles (or loads) the search kernels before we are ready

    def start(self) -> None:
        t = self.topics
        self.subscribe(t.goal, Goal, self._on_goal)
        self.subscribe(t.replan, ReplanRequest, self._on_replan)
        self.subscribe(t.pose, PoseStamped, self._on_pose)
        self.subscribe(t.map, MapMsg, self._on_map)

    def _on_goal(self, msg: Goal) -> None:
        with self.lock:
            self.goal = msg
            self.pending = "goal"
        self.wake.set()

    def _on_replan(self, msg: ReplanRequest) -> None:
        with self.lock:
            if self.goal is None:
                return
            if msg.header.stamp < self.last_plan:  # the sim restarted
                self.last_plan = -math.inf
            if msg.header.stamp - self.last_plan >= self.cfg.replan_interval and not self.pending:
                self.pending = f"replan: {msg.reason}"
        self.wake.set()

    def _on_pose(self, msg: PoseStamped) -> None:
        with self.lock:
            self.pose = msg

    def _on_map(self, msg: MapMsg) -> None:
        grid = msg.to_grid("map_server")
        with self.lock:
            self.grid = grid

    def newest_grid(self) -> OccupancyGrid:
        try:
            msg = self.bus.get(self.topics.map, MapMsg, timeout=self.cfg.map_timeout)
        except Exception:  # a transport hiccup: plan on what we have
            msg = None
        if msg is not None:
            grid = msg.to_grid("map_server")
            with self.lock:
                self.grid = grid
            return grid
        with self.lock:
            return self.grid

    def tick(self) -> None:
        with self.lock:
            if not self.pending or self.goal is None or self.pose is None:
                return
            why, self.pending = self.pending, ""
            goal, pose = self.goal, self.pose
        self.plan(goal, pose, why)

    def plan(self, goal: Goal, pose: PoseStamped, why: str) -> None:
        grid = self.newest_grid()
        t = pose.header.stamp
        self.last_plan = t
        start_xy = (pose.pose.x, pose.pose.y)
        goal_xy = (goal.x, goal.y)
        h = self.header(t)
        planner = GridPlanner(grid)
        try:
            res, kps = planner.plan_from_pose(start_xy, goal_xy, self.options, self.radius)
        except PlanningError as exc:
            self.log.warning("%s: %s (%s)", why, exc.code, exc)
            empty = np.zeros((0, 2))
            self.bus.publish(
                self.topics.plan_result,
                PlanResult(h, exc.code, str(exc), 0.0, 0, 0.0, empty),  # type: ignore[arg-type]
            )
            return
        poses = [grid.cell_to_world(float(x), float(y)) for x, y in res.path]
        poses[0], poses[-1] = start_xy, goal_xy
        key_points = np.array(kps, dtype=np.float64).reshape(-1, 2)
        length = float(np.hypot(*np.diff(key_points, axis=0).T).sum()) if len(kps) > 1 else 0.0
        self.plans += 1
        self.log.info("%s: ok, %d key points, %.2f m, %.1f ms", why, len(kps), length, res.plan_ms)
        self.bus.publish(self.topics.plan_map, MapMsg.from_grid(h, grid))
        self.bus.publish(self.topics.path, Path(h, np.array(poses), key_points))
        self.bus.publish(
            self.topics.plan_result,
            PlanResult(h, "ok", "", length, res.expanded, res.plan_ms, key_points),
        )


def main() -> int:
    return run_service("global_planner", GlobalPlannerNode)
