"""map_server: the known map plus an obstacle layer marked from the scans.

It loads its map file (a simulation's is the scenario's known map, written as a map file by
sim.scenario.save_known_map), publishes it on ``map`` and serves it to late joiners (``get``).
For every new scan, paired with the pose nearest its stamp, it first clears the sensed cells
each beam passed through (never the known map), then marks the cells of the static hit points
(not on a tracked mover, when a tracker runs) that no blocked cell explains yet, within
``mark_range`` of the robot. Each change bumps the map's version; the updated grid goes out at
most every ``publish_period`` s of the node's clock, and the last published grid goes out
again every ``republish_period`` s of wall time, even while a change waits for that clock (a
paused sim's is still: a late joiner must not wait for it). ``get`` always answers with the
newest layer.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from common.config import ConfigError
from common.grid import OccupancyGrid
from common.maps import load_map
from common.maps.errors import MapFormatError
from common.messages import Header, MapMsg
from common.node import (
    Node,
    NodeContext,
)
from common.obstacle_layer import clear_along_beams, unexplained_hits
from services.map_server.config import MapServerConfig


def load_known_map(ctx: NodeContext[MapServerConfig]) -> OccupancyGrid:
    """The map the section names; a bad file is a one-line ConfigError naming it."""
    cfg: MapServerConfig = ctx.config
    try:
        return load_map(ctx.resolve(cfg.map))
    except MapFormatError as exc:
        raise ConfigError(f"map_server: {exc}") from None


class MapServerNode(Node):
    tick_period = 0.02

    def __init__(
        self, ctx: NodeContext[MapServerConfig], grid: OccupancyGrid | None = None
    ) -> None:
        """``grid``: a map already in memory (the lockstep runner's), instead of the file."""
        super().__init__(ctx)
        self.cfg: MapServerConfig = ctx.config
        self.known = grid if grid is not None else load_known_map(ctx)
        self.sensed = np.array(self.known.blocked, copy=True)
        self.version = 0
        self.published_version = -1
        self.last_pub = -math.inf  # [s] node clock
        self.last_pub_wall = -math.inf  # [s] wall
        self.last_msg: MapMsg | None = None  # the grid last published, for the repeats
        self.marked = 0

    def grid(self) -> OccupancyGrid:
        with self.lock:
            return self.known.with_blocked(self.sensed.copy())

    def map_msg(self) -> MapMsg:
        with self.lock:
            version = self.version
        return MapMsg.from_grid(self.header(self.topics.map), self.grid(), version)

    def served_map(self) -> MapMsg:
        """The newest layer for a late joiner's get(), under the seq of the last publication:
        seq counts what went out on the key (a recorder finds gaps by it), a reply is not."""
        with self.lock:
            version = self.version
        header = Header(max(0.0, self.clock.now()), self._seq.get(self.topics.map, 0))
        return MapMsg.from_grid(header, self.grid(), version)

    def start(self) -> None:
        c = self.cfg
        self.sensors = self.sensor_inputs(
            c.pose_max_age, math.inf, c.obstacles_max_age, c.scan_pose_gap
        )
        self._subs.append(self.bus.serve(self.topics.map, self.served_map))
        self.publish()

    def publish(self, change: bool = True) -> None:
        """The newest grid on ``map``, which starts the node-clock wait for the next; without
        ``change``, the last published grid again, which restarts only the wall-time wait."""
        if change or self.last_msg is None:
            msg = self.map_msg()
            self.last_pub = self.clock.now()
        else:
            msg = dataclasses.replace(self.last_msg, header=self.header(self.topics.map))
        self.bus.publish(self.topics.map, msg)
        self.last_msg = msg
        self.published_version = msg.version
        self.last_pub_wall = time.monotonic()

    def update_layer(self) -> None:
        """Clear and mark from the newest scan placed at the pose of its stamp, once."""
        scans = self.sensors.scans
        dropped = scans.unplaced
        placed = scans.take_new()
        if placed is None:
            if scans.unplaced > dropped:
                self.detail = "not marking: a scan no pose places (dropped)"
            elif scans.waiting:
                self.detail = "not marking: waiting for a pose at the scan's stamp"
            return
        scan, pose = placed
        if self.sensors.pose.fresh() is None:
            self.detail = f"not marking: {self.sensors.pose.why_not()}"
            return
        self.detail = ""
        ends, hit, static = self.sensors.static_hits(pose, scan)
        xy = (pose.pose.x, pose.pose.y)
        near = np.hypot(static[:, 0] - xy[0], static[:, 1] - xy[1]) <= self.cfg.mark_range
        static = static[near]
        with self.lock:
            # Clearing first: what the beams passed through is free now (a mover has gone).
            freed = clear_along_beams(self.sensed, self.known.blocked, xy, ends, hit, self.known)
            new, cells = unexplained_hits(static, xy, self.sensed, self.known)
            c = cells[new]
            if len(c):
                self.sensed[c[:, 1], c[:, 0]] = True
            if len(c) or freed:
                self.version += 1
                self.marked = int((self.sensed & ~self.known.blocked).sum())

    def tick(self) -> None:
        self.update_layer()
        now = self.clock.now()
        if now < self.last_pub:  # the sim restarted
            self.last_pub = -math.inf
        changed = self.version != self.published_version
        due = changed and now - self.last_pub >= self.cfg.publish_period
        # The wall-time republish repeats the published grid for whoever missed it; a change
        # waits for its time on the node's clock, so what is published when depends on the
        # node's clock alone (a lockstep run is the same on a loaded machine as on an idle one).
        again = time.monotonic() - self.last_pub_wall >= self.cfg.republish_period
        if due:
            self.log.info("obstacle layer v%d: %d sensed cells", self.version, self.marked)
        if due or again:
            self.publish(change=due)
