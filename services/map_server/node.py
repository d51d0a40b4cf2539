"""map_server: the known map plus an obstacle layer marked from the scans.

It loads the scenario's map, publishes it on ``map`` and serves it to late joiners (``get``).
Every sim frame it first clears the sensed cells each beam passed through (never the known
map), then marks the cells of the static hit points (not on a tracked mover) that no
blocked cell explains yet, within ``mark_range`` of the robot (a mover just beyond the
tracker's range still returns hits), and publishes the updated grid at most every
``publish_period`` sim seconds. ``get`` always answers with the newest layer.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from common.grid import OccupancyGrid
from common.messages import MapMsg
from services.common_node import (
    FrameSync,
    Node,
    NodeContext,
    movers,
    run_service,
    scan_ends,
)
from services.local_planner.controller import static_points
from services.map_server.obstacle_layer import clear_along_beams, unexplained_hits


@dataclass(frozen=True)
class MapServerConfig:
    """These defaults are the only defaults."""

    publish_period: float = 1.0  # [s] sim, at most this often an updated grid
    mark_range: float = 5.0  # [m] only hits this near the robot mark cells
    republish_period: float = 5.0  # [s] wall, the grid again even when unchanged

    def __post_init__(self) -> None:
        if not (self.publish_period > 0 and self.mark_range > 0 and self.republish_period > 0):
            raise ValueError("publish_period, mark_range, republish_period must be > 0")


class MapServerNode(Node):
    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.cfg = ctx.config.map_server
        self.known: OccupancyGrid = ctx.scenario.grid
        self.sensed = np.array(self.known.blocked, copy=True)
        self.changed = False
        self.sim_t = 0.0
        self.last_pub_sim = -math.inf
        self.last_pub_wall = -math.inf
        self.marked = 0
        self.tick_period = 0.02

    def grid(self) -> OccupancyGrid:
        with self.lock:
            return self.known.with_blocked(self.sensed.copy())

    def map_msg(self) -> MapMsg:
        return MapMsg.from_grid(self.header(self.sim_t), self.grid())

    def start(self) -> None:
        self.frames = FrameSync(self)
        self._subs.append(self.bus.serve(self.topics.map, self.map_msg))
        self.publish()

    def publish(self) -> None:
        self.bus.publish(self.topics.map, self.map_msg())
        self.last_pub_sim, self.last_pub_wall = self.sim_t, time.monotonic()
        self.changed = False

    def tick(self) -> None:
        frame = self.frames.take()
        if frame is not None and frame.scan is not None:
            self.sim_t = frame.t
            ends, hit = scan_ends(frame.pose, frame.scan)
            pts = ends[hit]
            moving = movers(frame.obstacles)
            static = static_points(pts, moving)
            xy = (frame.pose.pose.x, frame.pose.pose.y)
            near = np.hypot(static[:, 0] - xy[0], static[:, 1] - xy[1]) <= self.cfg.mark_range
            static = static[near]
            with self.lock:
                # Clearing first: what the beams passed through is free now (a mover has gone).
                freed = clear_along_beams(
                    self.sensed, self.known.blocked, xy, ends, hit, self.known
                )
                new, cells = unexplained_hits(static, xy, self.sensed, self.known)
                c = cells[new]
                if len(c):
                    self.sensed[c[:, 1], c[:, 0]] = True
                if len(c) or freed:
                    self.changed = True
                    self.marked = int((self.sensed & ~self.known.blocked).sum())
            if self.sim_t < self.last_pub_sim:  # the sim restarted
                self.last_pub_sim = -math.inf
        due_sim = self.changed and self.sim_t - self.last_pub_sim >= self.cfg.publish_period
        due_wall = time.monotonic() - self.last_pub_wall >= self.cfg.republish_period
        if due_sim or due_wall:
            if self.changed:
                self.log.info("obstacle layer: %d sensed cells", self.marked)
            self.publish()


def main() -> int:
    return run_service("map_server", MapServerNode)
