"""local_planner: on each sim frame, the DWA command toward the current key point.

It keeps the newest KeyPoint; for every frame (pose, scan, tracked obstacles, odom) it runs the
local planner core and publishes the command on ``cmd_vel`` stamped with the frame's sim time
(the sim stops the robot when commands go stale). A new Path resets the planner; STUCK asks the
global planner for a replan (at most every ``request_period`` sim seconds). With no key point
yet it publishes nothing; once the key point says ``arrived`` it commands a stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.kinematics import RobotState
from common.messages import Candidates, KeyPoint, Path, ReplanRequest, Twist
from services.common_node import FrameSync, Node, NodeContext, movers, run_service, scan_points
from services.local_planner.clearance import known_map_field
from services.local_planner.controller import LocalPlanner, LocalStatus, static_points
from services.local_planner.dwa import Evaluation


@dataclass(frozen=True)
class LocalPlannerConfig:
    """These defaults are the only defaults."""

    mode: Evaluation = Evaluation.IMPROVED  # improved (eq. 10) or traditional (eq. 9)
    request_period: float = 0.2  # [s] sim, between replan requests while stuck
    candidates_period: float = 0.5  # [s] sim, between rollout sets published for viewers

    def __post_init__(self) -> None:
        if not (self.request_period >= 0 and self.candidates_period > 0):
            raise ValueError("request_period must be >= 0 and candidates_period > 0")


class LocalPlannerNode(Node):
    tick_period = 0.005

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.cfg = ctx.config.local_planner
        spec = ctx.scenario.spec
        self.local = LocalPlanner(
            spec.robot, known_map_field(ctx.scenario.grid), self.cfg.mode, spec.dwa, spec.controller
        )
        self.keypoint: KeyPoint | None = None
        self.path_seen = 0
        self.path_used = 0
        self.last_request = -math.inf
        self.last_candidates = -math.inf
        self.last_t = 0.0
        self.status = ""
        self._warm_up(ctx)

    def _warm_up(self, ctx: NodeContext) -> None:
        """One evaluation, so the compiled kernels are loaded before we report ready."""
        sc = ctx.scenario
        LocalPlanner(sc.spec.robot, self.local.known, self.cfg.mode, sc.spec.dwa).step(
            0.0, RobotState(sc.start[0], sc.start[1], sc.start_yaw), sc.goal, np.zeros((0, 2)), []
        )

    def start(self) -> None:
        self.frames = FrameSync(self, odom=True)
        self.subscribe(self.topics.keypoint, KeyPoint, self._on_keypoint)
        self.subscribe(self.topics.path, Path, self._on_path)

    def _on_keypoint(self, msg: KeyPoint) -> None:
        with self.lock:
            if self.keypoint is None or _newer(msg, self.keypoint):
                self.keypoint = msg

    def _on_path(self, _msg: Path) -> None:
        with self.lock:
            self.path_seen += 1

    def tick(self) -> None:
        frame = self.frames.take()
        if frame is None:
            return
        with self.lock:
            kp = self.keypoint
            new_path = self.path_seen != self.path_used
            self.path_used = self.path_seen
        if new_path:
            self.local.reset()
        t = frame.t
        if t < self.last_t:
            self.last_request = -math.inf
        self.last_t = t
        h = self.header(t)
        if kp is None:
            return
        if kp.state == "arrived":
            self.bus.publish(self.topics.cmd_vel, Twist(h, 0.0, 0.0))
            return
        p = frame.pose.pose
        v, w = (frame.odom.v, frame.odom.w) if frame.odom is not None else (0.0, 0.0)
        state = RobotState(p.x, p.y, p.yaw, v, w)
        moving = movers(frame.obstacles)
        pts = scan_points(frame.pose, frame.scan) if frame.scan is not None else np.zeros((0, 2))
        if self.cfg.mode is Evaluation.IMPROVED:
            pts = static_points(pts, moving)
        else:
            moving = []
        cmd = self.local.step(t, state, (kp.x, kp.y), pts, moving)
        self.bus.publish(self.topics.cmd_vel, Twist(h, cmd.v, cmd.w))
        if cmd.dwa is not None and t - self.last_candidates >= self.cfg.candidates_period:
            self.last_candidates = t
            r = cmd.dwa
            scores = np.where(r.admissible, r.scores, 0.0).astype(np.float32)
            self.bus.publish(
                self.topics.candidates,
                Candidates(
                    h,
                    r.trajectories.astype(np.float32),
                    scores,
                    r.admissible.astype(np.uint8),
                    r.best,
                ),
            )
        if cmd.status != self.status:
            if cmd.status in (LocalStatus.STUCK, LocalStatus.RECOVERING):
                self.log.info("%s at t=%.1f s", cmd.status, t)
            self.status = cmd.status
        if cmd.status is LocalStatus.STUCK and t - self.last_request >= self.cfg.request_period:
            self.last_request = t
            self.bus.publish(self.topics.replan, ReplanRequest(h, "local planner stuck"))


def _newer(a: KeyPoint, b: KeyPoint) -> bool:
    return (
        a.header.stamp > b.header.stamp
        or (a.header.stamp == b.header.stamp and a.header.seq >= b.header.seq)
        or a.header.stamp < b.header.stamp - 1.0
    )  # a restarted sender


def main() -> int:
    return run_service("local_planner", LocalPlannerNode)
