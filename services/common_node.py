"""What every service process shares: the command line, logging, the bus session, the
liveliness token and ServiceStatus heartbeat, signal handling, and the sim-frame helpers.

A service is a thin :class:`Node` over its pure core. ``python -m services.<name>`` calls
:func:`run_service`, which opens the bus, builds the node, declares its subscriptions
(``start``), announces the token ``zennav/<robot>/alive/<name>``, and then calls ``tick`` from
the main thread until SIGINT/SIGTERM. Callbacks only store messages; the work happens in
``tick``, so callbacks never block and a node's state is touched by one thread at a time
(guarded by ``node.lock`` against the storing callbacks).

ServiceStatus (on ``status/<name>``, every ``STATUS_PERIOD`` s and on every change): state
``starting`` until the node sees every other configured service's token on its own session (so
the mesh is complete), then ``ready``; ``stopping`` on the way out.

Sim frames: the world_sim publishes obstacles, scan, odom and pose of one step with the same
header (stamp = sim time, seq = frame number). :class:`FrameSync` collects them per seq; a
node processes the newest complete frame.

Node-local keys (not in common.topics; carried in existing message types):
``odom`` (Twist, the robot's measured body velocity), ``sim/outcome`` (KeyPoint: x, y the
robot, remaining the straight distance to the goal, state paused|running|reached|timeout|
collision:<what>), ``plan_map`` (MapMsg: the grid the last plan used, same header as its Path).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import FrameType
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from common.bus import Bus, BusError, Subscription, Token, ZenohBus
from common.messages import (
    Header,
    PoseStamped,
    Scan,
    ServiceState,
    ServiceStatus,
    TrackedObstacles,
    Twist,
)
from common.topics import Topics
from services.local_planner.dwa import MovingObstacleEstimate

if TYPE_CHECKING:
    from zennav.scenario import Scenario
    from zennav.stack_config import StackConfig

STATUS_PERIOD = 1.0  # [s] wall, between heartbeats
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s[%(process)d]: %(message)s"

F64 = npt.NDArray[np.float64]


def setup_logging(name: str) -> logging.Logger:
    """One format for every service, on stderr."""
    logging.basicConfig(level=logging.INFO, format=LOG_FORMAT, stream=sys.stderr, force=True)
    return logging.getLogger(f"zennav.{name}")


@dataclass
class NodeContext:
    """What a node is built from."""

    name: str
    bus: Bus
    config: StackConfig
    scenario: Scenario
    log: logging.Logger = field(default_factory=lambda: logging.getLogger("zennav.node"))

    @property
    def topics(self) -> Topics:
        return Topics(self.config.robot)


class Node:
    """Base of every service node: ``start`` declares, ``tick`` works, ``close`` releases."""

    tick_period = 0.01  # [s] wall, longest wait between ticks (``wake`` cuts it short)

    def __init__(self, ctx: NodeContext) -> None:
        self.ctx = ctx
        self.bus = ctx.bus
        self.topics = ctx.topics
        self.log = ctx.log
        self.lock = threading.Lock()
        self.wake = threading.Event()
        self._subs: list[Subscription] = []
        self._seq = 0

    def header(self, stamp: float) -> Header:
        self._seq += 1
        return Header(max(0.0, stamp), self._seq)

    def subscribe(self, key: str, cls: Any, callback: Callable[[Any], None]) -> None:
        self._subs.append(self.bus.subscribe(key, cls, callback))

    def start(self) -> None:
        """Declare subscriptions and servers (before the token is announced)."""

    def tick(self) -> None:
        """Do the pending work (main thread)."""

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._subs.clear()


@dataclass(frozen=True)
class Frame:
    """One sim step as the world_sim published it."""

    pose: PoseStamped
    scan: Scan | None
    obstacles: TrackedObstacles | None
    odom: Twist | None

    @property
    def t(self) -> float:
        return self.pose.header.stamp


class FrameSync:
    """Collects pose, scan, obstacles (and odom) of the same sim step (header.seq); keeps the
    newest complete frame for :meth:`take`."""

    KEEP = 32  # partial frames kept

    def __init__(self, node: Node, *, odom: bool = False, scan: bool = True) -> None:
        self._node = node
        self._lock = threading.Lock()
        self._parts: dict[int, dict[str, Any]] = {}
        self._need = {"pose", "obstacles"} | ({"scan"} if scan else set())
        self._need |= {"odom"} if odom else set()
        self._latest: Frame | None = None
        t = node.topics
        node.subscribe(t.pose, PoseStamped, lambda m: self._add("pose", m))
        node.subscribe(t.obstacles, TrackedObstacles, lambda m: self._add("obstacles", m))
        if scan:
            node.subscribe(t.scan, Scan, lambda m: self._add("scan", m))
        if odom:
            node.subscribe(t.odom, Twist, lambda m: self._add("odom", m))

    def _add(self, kind: str, msg: Any) -> None:
        seq = int(msg.header.seq)
        with self._lock:
            parts = self._parts.setdefault(seq, {})
            parts[kind] = msg
            if not self._need <= parts.keys():
                while len(self._parts) > self.KEEP:
                    del self._parts[min(self._parts)]
                return
            del self._parts[seq]
            frame = Frame(
                parts["pose"], parts.get("scan"), parts.get("obstacles"), parts.get("odom")
            )
            self._latest = frame
        self._node.wake.set()

    def take(self) -> Frame | None:
        """The newest complete frame not taken yet, or None."""
        with self._lock:
            frame, self._latest = self._latest, None
            return frame


def scan_ends(pose: PoseStamped, scan: Scan) -> tuple[F64, npt.NDArray[np.bool_]]:
    """Every beam's (n, 2) ENU end point [m] (its hit, or its range's end) of a scan taken at
    ``pose``, and which beams hit something."""
    ranges = scan.ranges.astype(np.float64)
    angles = pose.pose.yaw + scan.angle_min + scan.angle_increment * np.arange(ranges.shape[0])
    ends: F64 = np.column_stack(
        (pose.pose.x + ranges * np.cos(angles), pose.pose.y + ranges * np.sin(angles))
    ).reshape(-1, 2)
    return ends, scan.ranges < np.float32(scan.range_max)


def scan_points(pose: PoseStamped, scan: Scan) -> F64:
    """(k, 2) ENU hit points [m] of a scan taken at ``pose``."""
    ends, hit = scan_ends(pose, scan)
    return ends[hit]


def movers(msg: TrackedObstacles | None) -> list[MovingObstacleEstimate]:
    """The tracker's output as the local planner's moving-obstacle estimates."""
    obs = msg.obstacles if msg is not None else ()
    return [MovingObstacleEstimate(o.x, o.y, o.vx, o.vy, o.radius) for o in obs]


class _Status:
    """The heartbeat: ServiceStatus on status/<name>, ready once every peer's token is seen."""

    def __init__(self, ctx: NodeContext, node: Node) -> None:
        self.ctx = ctx
        self.node = node
        self.t0 = time.monotonic()
        self.seq = 0
        self.sim_time = 0.0
        self.peers = set(ctx.config.services) - {ctx.name}
        self.seen: set[str] = set()
        self.lock = threading.Lock()
        self.state: ServiceState = "starting"
        self.last = -math.inf
        t = ctx.topics
        self.subs = [
            ctx.bus.subscribe(t.clock, Header, self._clock),
            ctx.bus.watch_alive(t.alive_prefix, self._alive),
        ]

    def _clock(self, h: Header) -> None:
        self.sim_time = h.stamp

    def _alive(self, key: str, alive: bool) -> None:
        try:
            name = self.ctx.topics.service_of(key)
        except ValueError:
            return
        with self.lock:
            (self.seen.add if alive else self.seen.discard)(name)

    def poll(self, force: bool = False) -> None:
        with self.lock:
            state: ServiceState = "ready" if self.peers <= self.seen else "starting"
        now = time.monotonic()
        if state != self.state:
            self.ctx.log.info("%s (peers seen: %s)", state, ", ".join(sorted(self.seen)) or "-")
        if force or state != self.state or now - self.last >= STATUS_PERIOD:
            self.publish(state)

    def publish(self, state: ServiceState) -> None:
        self.state = state
        self.last = time.monotonic()
        self.seq += 1
        msg = ServiceStatus(
            Header(max(0.0, self.sim_time), self.seq),
            self.ctx.name,
            os.getpid(),
            socket.gethostname(),
            state,
            time.monotonic() - self.t0,
            self.ctx.bus.dropped_total,
        )
        with contextlib.suppress(BusError):
            self.ctx.bus.publish(self.ctx.topics.status(self.ctx.name), msg)

    def close(self) -> None:
        for s in self.subs:
            s.undeclare()


def run_service(
    name: str, make_node: Callable[[NodeContext], Node], argv: Sequence[str] | None = None
) -> int:
    """``python -m services.<name>``: run the node until SIGINT/SIGTERM; 0 on a clean stop,
    2 on a bad config, 1 on a failure."""
    from common.config import ConfigError
    from common.maps.errors import MapFormatError
    from zennav.scenario import load_scenario
    from zennav.stack_config import free_port_base, load_stack_config, mesh

    parser = argparse.ArgumentParser(prog=f"python -m services.{name}")
    parser.add_argument("--config", default=None, help="stack config YAML (default: built in)")
    parser.add_argument("--listen", action="append", default=None, metavar="ENDPOINT")
    parser.add_argument("--connect", action="append", default=None, metavar="ENDPOINT")
    args = parser.parse_args(argv)
    log = setup_logging(name)
    stop = threading.Event()
    node: Node | None = None

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        log.info("received %s, stopping", signal.Signals(signum).name)
        stop.set()
        if node is not None:
            node.wake.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        loaded = load_stack_config(args.config)
        scenario = load_scenario(loaded.scenario_path)
    except (ConfigError, MapFormatError, OSError) as exc:
        log.error("bad config: %s", exc)
        return 2
    cfg = loaded.config
    listen, connect = args.listen, args.connect
    if listen is None or connect is None:
        base = cfg.ports_base or free_port_base(len(cfg.services) + 1)
        if name in cfg.services:
            ml, mc = mesh(base, cfg.services)[name]
        else:
            ml, mc = mesh(base, (*cfg.services, name))[name]
        listen = ml if listen is None else listen
        connect = mc if connect is None else connect
    try:
        bus = ZenohBus.open(listen, connect, logger=logging.getLogger(f"zennav.{name}.bus"))
    except BusError as exc:
        log.error("%s", exc)
        return 1
    token: Token | None = None
    status: _Status | None = None
    code = 0
    try:
        ctx = NodeContext(name, bus, cfg, scenario, log)
        node = make_node(ctx)
        status = _Status(ctx, node)
        node.start()
        token = bus.announce(ctx.topics.alive(name))
        log.info("up: listen %s, connect %s", ",".join(listen), ",".join(connect))
        status.poll(force=True)
        while not stop.is_set():
            node.tick()
            status.poll()
            node.wake.wait(node.tick_period)
            node.wake.clear()
    except Exception:
        log.exception("failed")
        code = 1
    finally:
        if status is not None:
            status.publish("stopping" if code == 0 else "error")
            status.close()
        if token is not None:
            token.undeclare()
        if node is not None:
            node.close()
        bus.close()
        log.info("stopped")
    return code
