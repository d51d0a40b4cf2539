"""keypoint_manager: holds the goal and walks the robot along the newest path's key points.

The goal: a Goal on ``goal`` becomes the active goal (GoalStatus ``accepted``, with the
sender's id), ``active`` once a path for it arrives, ``succeeded`` when the robot is within
the goal tolerance, ``aborted`` with the planner's reason when planning for it fails. The
status goes out on every change and every ``status_period`` s, and is served to late joiners
(a restarted planner asks for it).

The path: for every new scan, paired with the pose nearest its stamp, it updates the manager
with the robot's position and the static hit points that the map the path was planned on
(``Path.map_version``, from the map server's updates) does not explain; it publishes the
current KeyPoint and, while BLOCKED, a ReplanRequest at most every ``request_period`` s.
"""

from __future__ import annotations

import math

import numpy as np

from common.clearance import DistanceField, known_map_field, segment_clear, update_field
from common.grid import OccupancyGrid
from common.messages import (
    FollowState,
    Goal,
    GoalState,
    GoalStatus,
    KeyPoint,
    MapMsg,
    PathMsg,
    PlanResult,
    PlanStatus,
    ReplanRequest,
    VehicleStatus,
)
from common.node import (
    Node,
    NodeContext,
)
from common.obstacle_layer import unexplained_hits
from services.keypoint_manager.config import KeypointManagerConfig
from services.keypoint_manager.manager import KeypointManager

MAPS_KEPT = 16  # map versions kept to pair a path with the map it was planned on


class KeypointManagerNode(Node):
    def __init__(self, ctx: NodeContext[KeypointManagerConfig]) -> None:
        super().__init__(ctx)
        self.cfg: KeypointManagerConfig = ctx.config
        self.radius = ctx.robot.radius  # [m]
        self.maps: dict[int, MapMsg] = {}
        self.latest_map: MapMsg | None = None
        self.goal: GoalStatus | None = None
        self.outbox: list[GoalStatus] = []  # transitions not yet published
        self.new_goal = False
        self.last_status = -math.inf
        self.manager: KeypointManager | None = None
        self.plan_grid: OccupancyGrid | None = None
        self.field: DistanceField | None = None
        self.pending: PathMsg | None = None
        self.failed: PlanResult | None = None
        self.poses_used = 0
        self.last_request = -math.inf
        self.no_path_since: float | None = None  # [s] node clock: the open goal has no path
        self.state: FollowState | None = None  # the last one logged
        self.held_since: float | None = None  # [s] since when the vehicle cannot drive

    def start(self) -> None:
        t = self.topics
        c = self.cfg
        self.sensors = self.sensor_inputs(
            c.pose_max_age, math.inf, c.obstacles_max_age, c.scan_pose_gap
        )
        self.subscribe(t.goal, Goal, self._on_goal)
        self.subscribe(t.path, PathMsg, self._on_path)
        self.subscribe(t.plan_result, PlanResult, self._on_plan_result)
        self._subs.append(self.bus.serve(t.goal_status, self._served_status))
        self.vehicle = self.latest("vehicle", t.vehicle, VehicleStatus, math.inf)
        self.follow(t.map, MapMsg, self._on_map, timeout=0.5)

    def waiting_for(self) -> list[str]:
        return ["map"] if self.latest_map is None else []

    def _served_status(self) -> GoalStatus | None:
        with self.lock:
            return self.goal

    def _on_map(self, msg: MapMsg) -> None:
        with self.lock:
            self.maps[msg.version] = msg
            self.latest_map = msg
            while len(self.maps) > MAPS_KEPT:
                del self.maps[min(self.maps)]

    def _on_goal(self, msg: Goal) -> None:
        with self.lock:
            if self.goal is not None and self.goal.open and msg.id == self.goal.id:
                return  # the same goal sent again (a sender that missed our status)
            self.new_goal = True  # the follower of the previous goal goes, on the tick thread
            self.goal = GoalStatus(
                self.header(self.topics.goal_status), msg.id, msg.x, msg.y, msg.yaw, "accepted", ""
            )
            self.outbox.append(self.goal)
            self.pending, self.failed = None, None
        self.wake.set()

    def _on_path(self, msg: PathMsg) -> None:
        with self.lock:
            if self.goal is not None and msg.goal_id == self.goal.id:
                self.pending = msg
        self.wake.set()

    def _on_plan_result(self, msg: PlanResult) -> None:
        with self.lock:
            if (
                msg.status is not PlanStatus.OK
                and self.goal is not None
                and msg.goal_id == self.goal.id
            ):
                self.failed = msg
        self.wake.set()

    def set_goal_state(self, state: GoalState, reason: str = "") -> None:
        with self.lock:
            g = self.goal
            if g is None or g.state == state:
                return
            self.goal = GoalStatus(
                self.header(self.topics.goal_status), g.id, g.x, g.y, g.yaw, state, reason
            )
            self.outbox.append(self.goal)
        self.log.info("goal %d %s%s", g.id, state, f": {reason}" if reason else "")
        if state in ("succeeded", "aborted"):
            self.manager = None

    def publish_status(self) -> None:
        """Every transition since the last call, in order, or the status again when due."""
        now = self.clock.now()
        if now < self.last_status:
            self.last_status = -math.inf
        with self.lock:
            out, self.outbox = self.outbox, []
            g = self.goal
            if not out and g is not None and now - self.last_status >= self.cfg.status_period:
                out = [
                    GoalStatus(
                        self.header(self.topics.goal_status),
                        g.id,
                        g.x,
                        g.y,
                        g.yaw,
                        g.state,
                        g.reason,
                    )
                ]
        for msg in out:
            self.last_status = now
            self.bus.publish(self.topics.goal_status, msg)

    def _adopt_path(self) -> bool:
        with self.lock:
            path, self.pending = self.pending, None
            failed, self.failed = self.failed, None
            grid_msg = None
            if path is not None:
                grid_msg = self.maps.get(path.map_version, self.latest_map)
        if failed is not None:
            self.set_goal_state("aborted", f"{failed.status}: {failed.message}")
            return False
        if path is None or not len(path.key_points) or grid_msg is None:
            return False
        grid = grid_msg.to_grid()
        if self.field is None or self.plan_grid is None:
            self.field = known_map_field(grid)
        else:  # exact for the disc sweep's test "clearance >= radius"
            self.field = update_field(self.field, self.plan_grid.blocked, grid, self.radius)
        self.plan_grid = grid
        kps = [(float(x), float(y)) for x, y in path.key_points]
        if self.manager is None:
            self.manager = KeypointManager(kps, self.cfg, self._visible)
        else:
            self.manager.replace_path(kps, self.clock.now())
        self.set_goal_state("active")
        self.log.info("new path on map v%d: %d key points", path.map_version, len(kps))
        return True

    def _ask_for_a_path(self) -> None:
        """An accepted goal with no path for ``path_wait`` asks the planner again (a replan
        request), every ``path_wait``: its path can be lost on the way, as when the router it
        went through restarted just then, and a planner that sent it plans again only when
        asked."""
        with self.lock:
            g = self.goal
        t = self.clock.now()
        if g is None or g.state != "accepted":
            self.no_path_since = None
        elif self.no_path_since is None or t < self.no_path_since:  # or the sim restarted
            self.no_path_since = t
        elif t - self.no_path_since >= self.cfg.path_wait:
            self.no_path_since = t
            self.log.info("goal %d: no path after %.1f s; asking again", g.id, self.cfg.path_wait)
            reason = f"no path for goal {g.id}"
            self.bus.publish(
                self.topics.replan, ReplanRequest(self.header(self.topics.replan), reason)
            )

    def _watch_vehicle(self) -> None:
        """Abort an open goal once its vehicle has not been able to drive for vehicle_wait."""
        st = self.vehicle.last()
        with self.lock:
            open_goal = self.goal is not None and self.goal.open
        if self.cfg.vehicle_wait <= 0.0 or st is None or not open_goal or st.stage == "driving":
            self.held_since = None
            return
        now = self.clock.now()
        if self.held_since is None:
            self.held_since = now
        elif now - self.held_since >= self.cfg.vehicle_wait:
            self.held_since = None
            why = st.preflight or st.stage
            self.set_goal_state(
                "aborted", f"the vehicle could not drive for {self.cfg.vehicle_wait:g} s: {why}"
            )

    def _visible(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        return self.field is None or segment_clear(self.field, a, b, self.radius)

    def _new_obstacles(self) -> tuple[tuple[float, float], np.ndarray] | None:
        """The robot's position and the unexplained static hits of a new scan, if any."""
        placed = self.sensors.scans.take_new()
        if placed is None or self.plan_grid is None:
            return None
        scan, pose = placed
        _, _, static = self.sensors.static_hits(pose, scan)
        xy = (pose.pose.x, pose.pose.y)
        mask, _ = unexplained_hits(static, xy, self.plan_grid.blocked, self.plan_grid)
        return xy, static[mask]

    def tick(self) -> None:
        with self.lock:
            new_goal, self.new_goal = self.new_goal, False
        if new_goal:  # no key point of the old path may count for the new goal
            self.manager, self.plan_grid, self.field = None, None, None
        adopted = self._adopt_path()
        self._watch_vehicle()
        seen = self._new_obstacles()
        self.publish_status()
        pose = self.sensors.pose.fresh()
        new_pose = self.sensors.pose.count != self.poses_used
        self.poses_used = self.sensors.pose.count
        if self.manager is None:
            self.detail = ""
            self._ask_for_a_path()
            return
        if pose is None:
            self.detail = f"not following: {self.sensors.pose.why_not()}"
        if seen is None and not adopted and not new_pose:
            return
        if pose is None:
            self.detail = f"not following: {self.sensors.pose.why_not()}"
            return
        self.detail = ""
        t = self.clock.now()
        if t < self.last_request:  # the sim restarted
            self.last_request = -math.inf
        xy = (pose.pose.x, pose.pose.y)
        status = self.manager.update(t, xy, seen[1] if seen is not None else None)
        tx, ty = status.target
        self.bus.publish(
            self.topics.keypoint,
            KeyPoint(
                self.header(self.topics.keypoint),
                status.index,
                tx,
                ty,
                status.progress,
                status.remaining,
                status.state,
            ),
        )
        if status.state != self.state:
            self.log.info("%s %s", status.state, status.reason)
            self.state = status.state
        if status.state is FollowState.ARRIVED:
            self.set_goal_state("succeeded")
            self.publish_status()
        elif status.state is FollowState.BLOCKED and (
            t - self.last_request >= self.cfg.request_period
        ):
            self.last_request = t
            self.bus.publish(
                self.topics.replan, ReplanRequest(self.header(self.topics.replan), status.reason)
            )
