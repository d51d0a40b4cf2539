"""local_planner: the DWA command toward the current key point, on every new pose.

Inputs are the newest value of each key with a maximum age on the node's clock: the pose and
the scan (paired with the pose nearest its stamp) and the key point are required, and while
the robot is under way a missing or stale one commands a stop and the status says which;
tracked movers are optional (a real lidar has no tracker), and so is odometry (the last
command stands in for the measured velocity). The known map is the map server's, its
distance field rebuilt when the map's version changes. With no goal under way it publishes
nothing; once the key point says ``arrived``, or the goal is over, it commands a stop. A new
Path resets the planner; STUCK asks for a replan (at most every ``request_period`` s).
"""

from __future__ import annotations

import math

import numpy as np

from common.clearance import known_map_field, update_field
from common.grid import OccupancyGrid
from common.kinematics import RobotState, arc_pose, wrap_angle
from common.messages import (
    Candidates,
    FollowState,
    GoalStatus,
    KeyPoint,
    LocalPlannerStatus,
    LocalState,
    MapMsg,
    PathMsg,
    PoseStamped,
    ReplanRequest,
    Twist,
)
from common.movers import static_points
from common.node import (
    Node,
    NodeContext,
    movers_of,
    scan_ends_at,
)
from services.local_planner.carrot import Carrot
from services.local_planner.config import Evaluation, LocalPlannerConfig
from services.local_planner.controller import LocalCommand, LocalPlanner


class LocalPlannerNode(Node):
    tick_period = 0.005

    def __init__(self, ctx: NodeContext[LocalPlannerConfig]) -> None:
        super().__init__(ctx)
        self.cfg: LocalPlannerConfig = ctx.config
        self.robot = ctx.robot
        self.local: LocalPlanner | None = None
        self.map_used: MapMsg | None = None
        self.map_grid: OccupancyGrid | None = None  # the grid of map_used
        self.map: MapMsg | None = None
        self.poses_used = 0
        self.path_seen = 0
        self.path_used = 0
        self.route = np.zeros((0, 2))  # [m] the newest path's poses
        self.carrot = Carrot()
        self.goal_open = True  # until a goal status says otherwise
        self.driving = False  # a key point has been received for the current goal
        self.last_cycle = -math.inf
        self.last_request = -math.inf
        self.last_candidates = -math.inf
        self.last_cmd = (0.0, 0.0)
        self.last_status: LocalPlannerStatus | None = None  # what is served to late joiners

    def start(self) -> None:
        t = self.topics
        c = self.cfg
        self.sensors = self.sensor_inputs(
            c.pose_max_age, c.scan_max_age, c.obstacles_max_age, c.scan_pose_gap
        )
        self.odom = self.latest("odom", t.odom, Twist, c.odom_max_age)
        self.keypoint = self.latest("keypoint", t.keypoint, KeyPoint, c.keypoint_max_age)
        self.subscribe(t.path, PathMsg, self._on_path)
        self.subscribe(t.goal_status, GoalStatus, self._on_goal_status)
        self.follow(t.map, MapMsg, self._on_map, timeout=0.5)
        self._subs.append(self.bus.serve(t.local_status, lambda: self.last_status))

    def waiting_for(self) -> list[str]:
        with self.lock:
            return ["map"] if self.map is None else []

    def _on_map(self, msg: MapMsg) -> None:
        with self.lock:
            self.map = msg
        self.wake.set()

    def _on_path(self, msg: PathMsg) -> None:
        with self.lock:
            self.path_seen += 1
            self.route = msg.poses

    def _on_goal_status(self, msg: GoalStatus) -> None:
        with self.lock:
            self.goal_open = msg.open
            if msg.state == "accepted":
                self.driving = False

    def _update_map(self) -> None:
        """The planner over the newest map. The first map's distance field is computed whole
        (a few control cycles); an update only around the cells that changed, exact up to the
        DWA's reach, beyond which the planner reads every clearance as the same."""
        with self.lock:
            msg = self.map
        if msg is None or msg is self.map_used:
            return
        grid = msg.to_grid("map_server")
        if self.local is None or self.map_grid is None:
            field = known_map_field(grid)
        else:
            field = update_field(self.local.known, self.map_grid.blocked, grid, self.cfg.dwa.reach)
        if self.local is None:
            c = self.cfg
            self.local = LocalPlanner(self.robot, field, c.mode, c.dwa, c.controller)
            # one evaluation, so the compiled kernels are loaded before the first real cycle
            x, y = field.origin
            LocalPlanner(self.robot, field, c.mode, c.dwa).step(
                0.0, RobotState(x, y), (x + 1.0, y), np.zeros((0, 2)), []
            )
        else:
            self.local.known = field
        self.map_used, self.map_grid = msg, grid

    def stop(self, why: str) -> None:
        self.detail = why
        self.last_cmd = (0.0, 0.0)
        self.bus.publish(self.topics.cmd_vel, Twist(self.header(self.topics.cmd_vel), 0.0, 0.0))

    def tick(self) -> None:
        now = self.clock.now()
        new_pose = self.sensors.pose.count != self.poses_used
        if now < self.last_cycle:  # the sim restarted
            self.last_cycle = self.last_request = -math.inf
        # A cycle per new pose; without one, a cycle per control period to stop on stale input.
        if not new_pose and now - self.last_cycle < self.cfg.dwa.control_period:
            return
        self.poses_used = self.sensors.pose.count
        self.last_cycle = now
        self._update_map()
        kp = self.keypoint.fresh()
        with self.lock:
            goal_open = self.goal_open
            if kp is not None:
                self.driving = True
            driving = self.driving
            new_path = self.path_seen != self.path_used
            self.path_used = self.path_seen
            route = self.route
        if new_path:  # before any early return: a path heard before the first key point counts
            self.carrot.reset(route)
        if not driving:
            self.detail = "idle: no goal under way"
            return
        if not goal_open:
            self.stop("holding: the goal is over")
            return
        if self.local is None:
            self.stop("stopped: no map yet")
            return
        if new_path:
            self.local.reset()
        pose, scan = self.sensors.pose.fresh(), self.sensors.scan.fresh()
        use_scan = self.cfg.use_scan
        why = (
            self.sensors.pose.why_not()
            or (self.sensors.scan.why_not() if use_scan else "")
            or self.keypoint.why_not()
        )
        if pose is None or (use_scan and scan is None) or kp is None:
            self.local.hold(now)
            self.stop(f"stopped: {why}")
            return
        if kp.state is FollowState.ARRIVED:
            self.stop("holding: arrived")
            return
        pts = np.zeros((0, 2))
        if use_scan:
            # The newest scan that could be placed at the pose of its stamp (a scan newer than
            # every pose waits for the next pose: placed by an older one, a turning robot's
            # scan would put the walls where they are not).
            placed = self.sensors.scans.newest(self.cfg.scan_max_age)
            if placed is None:
                self.stop("stopped: no pose at the scan's stamp")
                return
            ends, hit = scan_ends_at(placed[1], placed[0])
            pts = ends[hit]
        self.detail = ""
        self.drive(now, pose, pts, kp)

    def drive(self, t: float, pose: PoseStamped, pts: np.ndarray, kp: KeyPoint) -> None:
        """One DWA cycle from ``pose`` toward ``kp``, ``pts`` the scan's world hits [m]."""
        assert self.local is not None
        p = pose.pose
        odom = self.odom.fresh()
        v, w = (odom.v, odom.w) if odom is not None else self.last_cmd
        x, y, yaw = p.x, p.y, p.yaw
        if self.cfg.latency > 0.0:  # what it sends now acts only then: plan from there
            x, y, yaw = arc_pose(x, y, yaw, v, w, self.cfg.latency)
        state = RobotState(x, y, wrap_angle(yaw), v, w)
        moving = movers_of(self.sensors.obstacles.fresh())
        if self.cfg.mode is Evaluation.IMPROVED:
            pts = static_points(pts, moving)
        else:
            moving = []
        steer = self.carrot.target(x, y, self.cfg.lookahead) if self.cfg.lookahead > 0 else None
        refused = self.local.refused
        cmd = self.local.step(t, state, (kp.x, kp.y), pts, moving, steer)
        if self.local.refused != refused:
            self.log.warning(
                "a command that would touch an obstacle was refused (%d so far)",
                self.local.refused,
            )
        if not (math.isfinite(cmd.v) and math.isfinite(cmd.w)):
            # A Twist cannot even hold it; braking is the one safe command left.
            self.log.error("the planner's command is not finite (%s, %s): braking", cmd.v, cmd.w)
            self.stop(f"stopped: the planner's command was not finite ({cmd.v}, {cmd.w})")
            return
        self.last_cmd = (cmd.v, cmd.w)
        self.bus.publish(self.topics.cmd_vel, Twist(self.header(self.topics.cmd_vel), cmd.v, cmd.w))
        self.publish_candidates(t, cmd)
        self.publish_status(t, cmd)
        if cmd.state is LocalState.STUCK:
            self.detail = "stuck"
            if t - self.last_request >= self.cfg.request_period:
                self.last_request = t
                self.bus.publish(
                    self.topics.replan,
                    ReplanRequest(self.header(self.topics.replan), "local planner stuck"),
                )

    def publish_status(self, t: float, cmd: LocalCommand) -> None:
        """The state machine on ``local_status`` when the cycle changed it: the state of the
        command sent, the row taken, the recoveries in a row or the refused count."""
        assert self.local is not None
        lp, was = self.local, self.last_status
        now = (cmd.state, lp.transition, lp.recoveries, lp.refused)
        if was is not None and (was.state, was.transition, was.recoveries, was.refused) == now:
            return
        if (was is None or was.state != cmd.state) and cmd.state in (
            LocalState.STUCK,
            LocalState.RECOVERING,
        ):
            self.log.info("%s at t=%.1f s", cmd.state, t)
        key = self.topics.local_status
        self.last_status = LocalPlannerStatus(self.header(key), *now)
        self.bus.publish(key, self.last_status)

    def publish_candidates(self, t: float, cmd: LocalCommand) -> None:
        if cmd.dwa is None or t - self.last_candidates < self.cfg.candidates_period:
            return
        self.last_candidates = t
        r = cmd.dwa
        scores = np.where(r.admissible, r.scores, 0.0).astype(np.float32)
        self.bus.publish(
            self.topics.candidates,
            Candidates(
                self.header(self.topics.candidates),
                r.trajectories.astype(np.float32),
                scores,
                r.admissible.astype(np.uint8),
                r.best,
            ),
        )
