"""keypoint_manager: walks the robot along the newest path's key points.

Every sim frame it updates the manager with the robot's position and the static hit points
that the grid of the current plan (``plan_map``, paired with its Path by header) does not
explain, publishes the current KeyPoint (state following|blocked|arrived) and, while BLOCKED,
a ReplanRequest at most every ``request_period`` sim seconds (the planner rate-limits too).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from common.messages import Header, KeyPoint, MapMsg, Path, ReplanRequest
from services.common_node import (
    FrameSync,
    Node,
    NodeContext,
    movers,
    run_service,
    scan_points,
)
from services.keypoint_manager.manager import KeypointManager, KeypointState
from services.local_planner.clearance import known_map_field, segment_clear
from services.local_planner.controller import static_points
from services.map_server.obstacle_layer import unexplained_hits


@dataclass(frozen=True)
class KeypointManagerConfig:
    """These defaults are the only defaults."""

    request_period: float = 0.2  # [s] sim, between replan requests while blocked
    pair_timeout: float = 1.0  # [s] wall, wait this long for a path's plan_map

    def __post_init__(self) -> None:
        if not (self.request_period >= 0 and self.pair_timeout > 0):
            raise ValueError("request_period must be >= 0 and pair_timeout > 0")


def _key(h: Header) -> tuple[float, int]:
    return (h.stamp, h.seq)


class KeypointManagerNode(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.cfg = ctx.config.keypoint_manager
        self.kp_cfg = ctx.scenario.spec.keypoints
        self.known = ctx.scenario.grid
        self.field = known_map_field(self.known)
        self.radius = ctx.scenario.spec.robot.radius  # [m]
        self.plan_blocked: npt.NDArray[np.bool_] = np.array(self.known.blocked, copy=True)
        self.manager: KeypointManager | None = None
        self.pending: tuple[Path, float] | None = None  # a path waiting for its plan_map
        self.plan_maps: dict[tuple[float, int], MapMsg] = {}
        self.latest_map: MapMsg | None = None
        self.last_t = 0.0
        self.last_request = -math.inf
        self.state = ""

    def start(self) -> None:
        self.frames = FrameSync(self)
        self.subscribe(self.topics.path, Path, self._on_path)
        self.subscribe(self.topics.plan_map, MapMsg, self._on_plan_map)

    def _on_path(self, msg: Path) -> None:
        with self.lock:
            self.pending = (msg, time.monotonic())
        self.wake.set()

    def _on_plan_map(self, msg: MapMsg) -> None:
        with self.lock:
            self.plan_maps[_key(msg.header)] = msg
            self.latest_map = msg
            while len(self.plan_maps) > 8:
                del self.plan_maps[min(self.plan_maps)]
        self.wake.set()

    def _adopt_path(self) -> None:
        with self.lock:
            if self.pending is None:
                return
            path, since = self.pending
            grid_msg = self.plan_maps.get(_key(path.header))
            if grid_msg is None and time.monotonic() - since < self.cfg.pair_timeout:
                return  # its grid is on the way
            if grid_msg is None:
                grid_msg = self.latest_map
            self.pending = None
        if grid_msg is not None:
            grid = grid_msg.to_grid()
            if grid.blocked.shape == self.known.blocked.shape:
                self.plan_blocked = np.array(grid.blocked, copy=True)
        kps = [(float(x), float(y)) for x, y in path.key_points]
        if not kps:
            return
        if self.manager is None:
            self.manager = KeypointManager(kps, self.kp_cfg, self._visible)
        else:
            self.manager.replace_path(kps, self.last_t)
        self.log.info("new path: %d key points", len(kps))

    def _visible(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        return segment_clear(self.field, a, b, self.radius)

    def tick(self) -> None:
        self._adopt_path()
        frame = self.frames.take()
        if frame is None or self.manager is None:
            return
        t = frame.t
        if t < self.last_t:  # the sim restarted
            self.last_request = -math.inf
        self.last_t = t
        xy = (frame.pose.pose.x, frame.pose.pose.y)
        new = None
        if frame.scan is not None:
            pts = scan_points(frame.pose, frame.scan)
            moving = movers(frame.obstacles)
            static = static_points(pts, moving)
            mask, _ = unexplained_hits(static, xy, self.plan_blocked, self.known)
            new = static[mask]
        status = self.manager.update(t, xy, new)
        h = self.header(t)
        tx, ty = status.target
        self.bus.publish(
            self.topics.keypoint,
            KeyPoint(h, status.index, tx, ty, status.progress, status.remaining, status.state),
        )
        if status.state != self.state:
            self.log.info("%s %s", status.state, status.reason)
            self.state = status.state
        if status.state is KeypointState.BLOCKED and (
            t - self.last_request >= self.cfg.request_period
        ):
            self.last_request = t
            self.bus.publish(self.topics.replan, ReplanRequest(h, status.reason))


def main() -> int:
    return run_service("keypoint_manager", KeypointManagerNode)
