"""What every service process shares: the node base, its inputs, the heartbeat, the service
as data (:class:`ServiceSpec`, one in each service package's ``spec.py``) and the
``python -m services.<name>`` entry point that runs a spec. Services import this; it imports
no service.

A service is a thin :class:`Node` over its pure core. Callbacks only store messages (as the
newest value of each input, stamped with the time it arrived on the node's clock); the work
happens in ``tick`` on one thread, so callbacks never block and a node's state is touched by
one thread at a time (``node.lock`` guards what callbacks store). The same node runs under
:func:`run_service` (real time, over Zenoh) and under the lockstep runner (in memory, stepped
sim time), which calls ``tick`` in a fixed order.

Inputs are the newest value of each key with a maximum age, judged on the node's clock
(:mod:`common.clock`): the time a message *arrived*, never another host's stamp against the
local clock. A scan is paired with the recorded pose nearest its own stamp (both from one
vehicle's clock), so a pose from the autopilot and a scan from a lidar pair by time, whatever
their sequence numbers.

ServiceStatus (``status/<name>``, every ``STATUS_PERIOD`` s and on every change, from the
node's own loop, so a hung loop stops it: the heartbeat's deadline is the stack's
``hang_after``): ``starting`` until the node has what it needs (``Node.waiting_for``) and sees
the services it consumes from (its ``--peer``s: `zennav up` passes the producers of its inputs)
on the bus, then ``ready``; ``detail`` says what it waits for or why it holds the robot.
Readiness is per dependency: a service that dies unreadies its consumers only.
"""

from __future__ import annotations

import argparse
import bisect
import contextlib
import dataclasses
import logging
import math
import os
import signal
import socket
import sys
import threading
import time
import typing
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any, Generic, Literal, TypeVar

import numpy as np
import numpy.typing as npt

from common.bus import DROPPABLE, RELIABLE, Bus, BusError, QoS, Subscription, Token, ZenohBus
from common.clock import Clock, SimClock, TimeBase, WallClock
from common.config import ConfigError, build, from_text
from common.cpu import CpuShare, apply_cpu_policy, finish_share
from common.kinematics import RobotParams, wrap_angle
from common.messages import (
    Header,
    Message,
    Pose2D,
    PoseStamped,
    Scan,
    ServiceState,
    ServiceStatus,
    TrackedObstacle,
    TrackedObstacles,
)
from common.movers import static_points
from common.scan import F64, beam_ends
from common.stack import LoadedStack, links, load_stack
from common.topics import Key, TopicError, Topics, check_name, topic

STATUS_PERIOD = 1.0  # [s] wall, between heartbeats
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s[%(process)d]: %(message)s"

M = TypeVar("M", bound=Message)
C = TypeVar("C")


def setup_logging(name: str) -> logging.Logger:
    """One format for every service, on stderr."""
    logging.basicConfig(level=logging.INFO, format=LOG_FORMAT, stream=sys.stderr, force=True)
    return logging.getLogger(f"zennav.{name}")


@dataclass
class NodeContext(Generic[C]):
    """What a node is built from: its own config section, the robot profile, and the bus."""

    name: str
    bus: Bus
    topics: Topics
    clock: Clock
    config: C  # the service's own config dataclass
    robot: RobotParams
    time_base: TimeBase = "sim"
    base_dir: Path = field(default_factory=Path.cwd)  # relative paths in the config
    log: logging.Logger = field(default_factory=lambda: logging.getLogger("zennav.node"))

    def resolve(self, relative: str) -> Path:
        p = Path(relative)
        return p if p.is_absolute() else self.base_dir / p


class Latest(Generic[M]):
    """The newest message of one key and when it arrived (on the node's clock)."""

    def __init__(self, name: str, max_age: float, clock: Clock) -> None:
        self.name = name
        self.max_age = max_age  # [s]
        self._clock = clock
        self._lock = threading.Lock()
        self._msg: M | None = None
        self._at = -math.inf
        self.count = 0  # messages received so far

    def put(self, msg: M) -> None:
        with self._lock:
            self._msg, self._at = msg, self._clock.now()
            self.count += 1

    def age(self) -> float:
        """[s] since the newest message arrived; inf before the first, and for one that
        arrived "in the future" (the sim clock went back: a restarted sim)."""
        with self._lock:
            age = self._clock.now() - self._at
        return age if age >= 0 else math.inf

    def fresh(self) -> M | None:
        """The newest message if it is at most ``max_age`` old, else None."""
        with self._lock:
            msg = self._msg
        return msg if msg is not None and self.age() <= self.max_age else None

    def last(self) -> M | None:
        """The newest message, however old."""
        with self._lock:
            return self._msg

    def why_not(self) -> str:
        """ "" if fresh, else what is wrong, for a status line."""
        age = self.age()
        if self.last() is None:
            return f"no {self.name} yet"
        return "" if age <= self.max_age else f"{self.name} stale ({age:.2f} s)"


class PoseHistory:
    """The recent poses by their own stamps, to place a scan where the robot was when it was
    taken (as tf2 looks a transform up at a message's stamp). Kept in stamp order: a pose
    that arrives late is put in its place, so the lookups never see the poses out of order."""

    def __init__(self, keep: int = 64) -> None:
        self._lock = threading.Lock()
        self._keep = keep
        self._poses: list[PoseStamped] = []  # by stamp, oldest first
        self._stamps: list[float] = []

    def put(self, msg: PoseStamped) -> None:
        t = msg.header.stamp
        with self._lock:
            if self._stamps and t < self._stamps[-1] - 1.0:
                self._poses.clear()  # the sender restarted
                self._stamps.clear()
            i = bisect.bisect_right(self._stamps, t)
            self._poses.insert(i, msg)
            self._stamps.insert(i, t)
            if len(self._poses) > self._keep:
                del self._poses[0], self._stamps[0]

    def newest_stamp(self) -> float | None:
        """[s] the newest pose's stamp, None before the first."""
        with self._lock:
            return self._stamps[-1] if self._stamps else None

    def at(self, stamp: float, max_span: float) -> PoseStamped | None:
        """The pose at ``stamp`` [s]: a recorded pose with that very stamp, or interpolated
        between the two that bracket it when they are at most ``max_span`` [s] apart. None
        when ``stamp`` is newer than the newest pose (wait for the next one: extrapolating
        would misplace a turning robot's scan by its turn), older than the oldest, or in a
        gap in the poses wider than ``max_span``."""
        with self._lock:
            i = bisect.bisect_left(self._stamps, stamp)
            if i < len(self._stamps) and self._stamps[i] == stamp:
                return self._poses[i]
            if i == 0 or i == len(self._stamps):
                return None  # older, or newer, than every pose
            before, after = self._poses[i - 1], self._poses[i]
        t0, t1 = before.header.stamp, after.header.stamp
        if t1 - t0 > max_span:
            return None
        f = (stamp - t0) / (t1 - t0)
        a, b = before.pose, after.pose
        yaw = wrap_angle(a.yaw + f * wrap_angle(b.yaw - a.yaw))
        pose = Pose2D(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), yaw)
        return PoseStamped(Header(stamp, after.header.seq), pose)


class ScanPairing:
    """Scans placed at the pose of their own stamp (:meth:`PoseHistory.at`). A scan newer
    than every pose waits for the next pose; one that can never be placed (in a gap of the
    poses, or older than all of them) is dropped, and ``unplaced`` counts it."""

    def __init__(self, poses: PoseHistory, max_span: float, clock: Clock, keep: int = 8) -> None:
        self._poses = poses
        self._span = max_span  # [s]
        self._clock = clock
        self._lock = threading.Lock()
        self._waiting: deque[tuple[Scan, float]] = deque(maxlen=keep)  # (scan, arrival)
        self._placed: tuple[Scan, PoseStamped, float] | None = None
        self._new = False
        self.unplaced = 0

    def put(self, scan: Scan) -> None:
        with self._lock:
            self._waiting.append((scan, self._clock.now()))

    def _place(self) -> None:
        with self._lock:
            waiting = list(self._waiting)
        newest = self._poses.newest_stamp()
        keep: list[tuple[Scan, float]] = []
        for scan, at in waiting:
            pose = self._poses.at(scan.header.stamp, self._span)
            if pose is not None:
                self._placed, self._new = (scan, pose, at), True
                keep.clear()  # older waiting scans are superseded
            elif newest is not None and scan.header.stamp < newest:
                self.unplaced += 1
            else:
                keep.append((scan, at))
        with self._lock:
            done = {id(s) for s, _ in waiting}
            self._waiting = deque(
                [*keep, *[(s, a) for s, a in self._waiting if id(s) not in done]],
                maxlen=self._waiting.maxlen,
            )

    @property
    def waiting(self) -> int:
        """Scans newer than every pose, waiting for the next one."""
        with self._lock:
            return len(self._waiting)

    def take_new(self) -> tuple[Scan, PoseStamped] | None:
        """The newest placed scan and its pose, once: None until another is placed."""
        self._place()
        if not self._new or self._placed is None:
            return None
        self._new = False
        return self._placed[0], self._placed[1]

    def newest(self, max_age: float) -> tuple[Scan, PoseStamped] | None:
        """The newest placed scan and its pose, if the scan arrived at most ``max_age`` ago."""
        self._place()
        if self._placed is None:
            return None
        scan, pose, at = self._placed
        age = self._clock.now() - at
        return (scan, pose) if 0 <= age <= max_age else None


@dataclass
class SensorInputs:
    """The robot's sensing as a node holds it: the newest pose and the recent ones, the scans
    placed at the pose of their stamp, and the tracker's movers (optional: none is fine)."""

    pose: Latest[PoseStamped]
    poses: PoseHistory
    scans: ScanPairing
    scan: Latest[Scan]
    obstacles: Latest[TrackedObstacles]

    def static_hits(self, pose: PoseStamped, scan: Scan) -> tuple[F64, npt.NDArray[np.bool_], F64]:
        """Every beam's world end point [m] of ``scan`` taken at ``pose``, which beams hit,
        and the (k, 2) hit points not on a fresh tracked mover's disc [m]."""
        ends, hit = scan_ends_at(pose, scan)
        return ends, hit, static_points(ends[hit], movers_of(self.obstacles.fresh()))


def movers_of(msg: TrackedObstacles | None) -> list[TrackedObstacle]:
    """The tracker's movers, as the planners take them (none without a message)."""
    return list(msg.obstacles) if msg is not None else []


def scan_ends_at(pose: PoseStamped, scan: Scan) -> tuple[F64, npt.NDArray[np.bool_]]:
    """Every beam's world end point [m] of ``scan`` taken at ``pose``, and which ones hit."""
    p = pose.pose
    return beam_ends(
        p.x, p.y, p.yaw, scan.angle_min, scan.angle_increment, scan.ranges, scan.range_max
    )


class Node:
    """Base of every service node: ``start`` declares, ``tick`` works, ``close`` releases."""

    tick_period = 0.01  # [s] wall, longest wait between ticks (``wake`` cuts it short)

    def __init__(self, ctx: NodeContext[Any]) -> None:
        self.ctx = ctx
        self.bus = ctx.bus
        self.topics = ctx.topics
        self.clock = ctx.clock
        self.log = ctx.log
        self.lock = threading.Lock()
        self.wake = threading.Event()
        self._subs: list[Subscription] = []
        self._seq: dict[str, int] = {}
        self.detail = ""  # why the node holds back, for its status ("" = all well)

    def header(self, key: str, stamp: float | None = None) -> Header:
        """The header of the next message on ``key``: now (or ``stamp``) and key's next seq."""
        seq = self._seq.get(key, 0) + 1
        self._seq[key] = seq
        t = self.clock.now() if stamp is None else stamp
        return Header(max(0.0, t), seq)

    def subscribe(self, key: Key[M], cls: type[M], callback: Callable[[M], None]) -> None:
        self._subs.append(self.bus.subscribe(key, cls, callback))

    def latest(
        self,
        name: str,
        key: Key[M],
        cls: type[M],
        max_age: float,
        also: Callable[[M], None] | None = None,
    ) -> Latest[M]:
        """Keep the newest ``cls`` message of ``key`` (and hand each to ``also``, e.g. a
        PoseHistory); every arrival wakes the node."""
        slot: Latest[M] = Latest(name, max_age, self.clock)

        def on_msg(msg: M) -> None:
            slot.put(msg)
            if also is not None:
                also(msg)
            self.wake.set()

        self.subscribe(key, cls, on_msg)
        return slot

    def sensor_inputs(
        self,
        pose_max_age: float,
        scan_max_age: float,
        obstacles_max_age: float,
        scan_pose_gap: float,
    ) -> SensorInputs:
        """Subscribe the pose, the scan and the tracked obstacles ([s] ages on the node's
        clock; ``scan_pose_gap`` [s] the widest gap between poses a scan is placed between)."""
        t = self.topics
        poses = PoseHistory()
        pose = self.latest("pose", t.pose, PoseStamped, pose_max_age, poses.put)
        scans = ScanPairing(poses, scan_pose_gap, self.clock)
        scan = self.latest("scan", t.scan, Scan, scan_max_age, scans.put)
        obstacles = self.latest("obstacles", t.obstacles, TrackedObstacles, obstacles_max_age)
        return SensorInputs(pose, poses, scans, scan, obstacles)

    def follow(
        self, key: Key[M], cls: type[M], callback: Callable[[M], None], timeout: float
    ) -> None:
        """Subscribe ``key``, and ask its server for the current value at once (a late joiner
        does not wait for the next update)."""
        self.subscribe(key, cls, callback)
        current = self.bus.get(key, cls, timeout=timeout)
        if current is not None:
            callback(current)

    def waiting_for(self) -> list[str]:
        """What the node still needs before it can do its job (empty: ready)."""
        return []

    def start(self) -> None:
        """Declare subscriptions and servers (before the token is announced)."""

    def tick(self) -> None:
        """Do the pending work (one thread)."""

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._subs.clear()


def delivery(topics: Topics) -> Callable[[str], QoS]:
    """Each key's QoS from the topic registry (reliable unless the registry says droppable)."""

    def qos(key: str) -> QoS:
        spec = topics.spec_of(key)
        return DROPPABLE if spec is not None and spec.delivery == "droppable" else RELIABLE

    return qos


def make_clock(time_base: TimeBase, bus: Bus, topics: Topics) -> tuple[Clock, Subscription | None]:
    """The node clock of the time base; a sim clock follows the ``clock`` key."""
    if time_base == "wall":
        return WallClock(), None
    clock = SimClock()
    return clock, bus.subscribe(topics.clock, Header, lambda h: clock.advance(h.stamp))


class Heartbeat:
    """ServiceStatus on status/<name>: ready once the node has what it needs and every peer
    (a service it consumes from) holds its liveliness token.

    The node's loop works out the state (:meth:`poll`, which publishes every change); a
    thread of its own repeats the newest every ``STATUS_PERIOD`` with ``busy``, how long the
    loop has been in its current tick. So a loop stuck in its work says so (``busy`` grows),
    and a process that is stopped or frozen goes silent: either way its heartbeat misses the
    stack's ``hang_after`` deadline."""

    def __init__(self, ctx: NodeContext[Any], node: Node, peers: Sequence[str]) -> None:
        self.ctx = ctx
        self.node = node
        self.t0 = time.monotonic()
        self.seq = 0
        self.peers = set(peers) - {ctx.name}
        self.seen: set[str] = set()
        self.lock = threading.Lock()  # seen, and what is published (state, detail, seq, last)
        # one status at a time, from the loop or the pulse: seq order is then wire order (a
        # receiver counts a seq that goes back as a restart, and the skipped one as missed)
        self.publishing = threading.Lock()
        self.state: ServiceState = "starting"
        self.detail = ""
        self.last = -math.inf
        self.tick_started: float | None = None  # [s] monotonic, while the loop is in a tick
        self.sub = ctx.bus.watch_alive(ctx.topics.alive_prefix, self._alive)
        self._stop = threading.Event()
        self._pulse: threading.Thread | None = None

    def _alive(self, key: str, alive: bool) -> None:
        try:
            name = self.ctx.topics.service_of(key)
        except ValueError:
            return
        with self.lock:
            (self.seen.add if alive else self.seen.discard)(name)

    def start_pulse(self) -> None:
        """Repeat the status every ``STATUS_PERIOD`` from a thread of its own."""
        self._pulse = threading.Thread(
            target=self._beat, name=f"{self.ctx.name}-heartbeat", daemon=True
        )
        self._pulse.start()

    def _beat(self) -> None:
        while not self._stop.wait(STATUS_PERIOD / 4):
            with self.lock:
                due = time.monotonic() - self.last >= STATUS_PERIOD
                state, detail = self.state, self.detail
            if due:
                self.publish(state, detail)

    def begin_tick(self) -> None:
        self.tick_started = time.monotonic()

    def end_tick(self) -> None:
        self.tick_started = None

    def busy(self) -> float:
        """[s] the loop has been in its current tick (0 between ticks)."""
        started = self.tick_started
        return max(0.0, time.monotonic() - started) if started is not None else 0.0

    def poll(self, force: bool = False) -> None:
        """Work out the state from the node and the peers; publish it when it changed."""
        with self.lock:
            missing_peers = sorted(self.peers - self.seen)
        needs = self.node.waiting_for()
        waiting = needs + [f"service {p}" for p in missing_peers]
        state: ServiceState = "starting" if waiting else "ready"
        detail = f"waiting for: {', '.join(waiting)}" if waiting else self.node.detail
        link = self.ctx.bus.health.trouble()  # cut off, or re-opened
        if link:
            detail = f"{detail}; link: {link}" if detail else f"link: {link}"
        with self.lock:
            changed = state != self.state or detail != self.detail
            if state != self.state:
                self.ctx.log.info("%s%s", state, f" ({detail})" if detail else "")
        if force or changed:
            self.publish(state, detail)

    def publish(self, state: ServiceState, detail: str = "") -> None:
        with self.publishing:
            with self.lock:
                self.state, self.detail = state, detail
                self.last = time.monotonic()
                self.seq += 1
                seq = self.seq
            msg = ServiceStatus(
                Header(max(0.0, self.ctx.clock.now()), seq),
                self.ctx.name,
                os.getpid(),
                socket.gethostname(),
                state,
                time.monotonic() - self.t0,
                # every payload refused, another release's too (the bus keeps those apart)
                self.ctx.bus.dropped_total + self.ctx.bus.other_release_total,
                detail[:200],
                self.busy(),
            )
            with contextlib.suppress(BusError):
                self.ctx.bus.publish(self.ctx.topics.status(self.ctx.name), msg)

    def close(self) -> None:
        self._stop.set()
        if self._pulse is not None:
            self._pulse.join(timeout=2 * STATUS_PERIOD)
        self.sub.undeclare()


def service_config(loaded: LoadedStack, name: str, cls: type[C]) -> C:
    """``name``'s section of the stack config as ``cls``; ConfigError naming file and key."""
    section: Mapping[str, Any] = loaded.sections.get(name, {})
    if name not in loaded.sections:
        raise ConfigError(f"{loaded.path}: this file does not run {name!r} (not in services)")
    return build(cls, section, where=loaded.where(name))


Role = Literal["robot", "observer"]
"""robot: part of the robot's loop (it publishes what others consume); observer: consumes
only (a recorder, a viewer), so the robot runs the same with or without it."""

FileKind = Literal["map", "scenario"]


class SpecError(ValueError):
    """A service spec that contradicts itself or the topic registry."""


@dataclass(frozen=True)
class FileKey:
    """A file a service's section names, loaded by `zennav up --check` before anything starts."""

    key: str  # [-] the section's field with the path (relative to the config); None: no file
    kind: FileKind  # [-] how it loads: a map file, or a scenario
    goal: bool = False  # [-] the stack's goal defaults to this scenario's


@dataclass(frozen=True)
class Override:
    """A flag of ``python -m services.<name>`` that replaces one key of its section."""

    flag: str  # [-] e.g. "--sink"
    key: str  # [-] the section's field it replaces (with the flag's text)


@dataclass(frozen=True)
class ServiceSpec(Generic[C]):
    """One service as data: what ``python -m services.<name>`` runs, what it reads and
    writes on the bus (topic names of common/topics.py), the files its section names and the
    flags that override its section. Each service package holds its own (``spec.py``)."""

    name: str  # [-] the package services.<name>, its section and its status/alive key
    config: type[C]  # [-] its section's frozen dataclass
    make_node: Callable[[NodeContext[C]], Node]  # [-] the node, from its context
    role: Role  # [-] robot | observer
    inputs: tuple[str, ...]  # [-] topics it subscribes (status and clock aside: every node's)
    outputs: tuple[str, ...]  # [-] topics it publishes or serves (status aside)
    files: tuple[FileKey, ...] = ()  # [-] the files its section names
    overrides: tuple[Override, ...] = ()  # [-] its command-line flags over the section
    cpu: Callable[[C], CpuShare] | None = None  # [-] its process's CPU share (common/cpu.py)
    check: Callable[[C, TimeBase, str], None] | None = None  # [-] the section against the
    # stack's time base; raises ConfigError (the str is where, for the message)

    def __post_init__(self) -> None:
        try:
            check_name("service", self.name)
        except TopicError as exc:
            raise SpecError(str(exc)) from None
        for t in (*self.inputs, *self.outputs):
            try:
                topic(t)
            except KeyError:
                raise SpecError(f"{self.name}: {t!r} is no topic of common/topics.py") from None
        if self.role == "observer" and self.outputs:
            raise SpecError(f"{self.name}: an observer publishes nothing, got {self.outputs}")
        fields = {f.name for f in dataclasses.fields(self.config)}  # type: ignore[arg-type]
        for k in (*(f.key for f in self.files), *(o.key for o in self.overrides)):
            if k not in fields:
                raise SpecError(f"{self.name}: {self.config.__name__} has no key {k!r}")

    def choices(self, key: str) -> tuple[str, ...] | None:
        """The values a key of the section takes, when its type is a Literal (else None)."""
        hint = typing.get_type_hints(self.config)[key]
        return typing.get_args(hint) if typing.get_origin(hint) is Literal else None

    def argv(self, values: Mapping[str, str]) -> list[str]:
        """The flags that set these section keys (``{key: text}``), for `zennav up`."""
        flags = {o.key: o.flag for o in self.overrides}
        unknown = sorted(set(values) - set(flags))
        if unknown:
            raise SpecError(f"{self.name}: no flag overrides {unknown[0]!r}")
        return [a for key, text in values.items() for a in (flags[key], text)]

    def overridden(self, config: C, args: argparse.Namespace) -> C:
        """``config`` with the keys its flags were given; ConfigError for a bad value."""
        texts = {o.key: getattr(args, o.key) for o in self.overrides}
        where = f"{self.name}: the command line"
        values = {
            k: from_text(self.config, k, v, f"{where}: {k}")
            for k, v in texts.items()
            if v is not None
        }
        if not values:
            return config
        try:
            return dataclasses.replace(config, **values)  # type: ignore[type-var]
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{self.name}: the command line: {exc}") from None


def run_service(spec: ServiceSpec[Any], argv: Sequence[str] | None = None) -> int:
    """``python -m services.<name> --config FILE``: run the node until SIGINT/SIGTERM; 0 on a
    clean stop, 2 on a bad config, 1 on a failure. The endpoints come from the config (or
    --listen/--connect, which `zennav up` passes when it picked the ports itself); the
    spec's overrides (``--sink``, ``--out``, ...) replace keys of the section.

    The spec's ``cpu(section)`` is the process's CPU share (:mod:`common.cpu`), applied before
    the Zenoh session opens so that every thread of its runtime inherits it."""
    name = spec.name
    parser = argparse.ArgumentParser(prog=f"python -m services.{name}")
    parser.add_argument("--config", required=True, help="stack config YAML")
    parser.add_argument("--listen", action="append", default=None, metavar="ENDPOINT")
    parser.add_argument("--connect", action="append", default=None, metavar="ENDPOINT")
    parser.add_argument(
        "--peer",
        action="append",
        default=[],
        metavar="SERVICE",
        help="a service whose outputs this one consumes: ready waits for it (zennav up passes "
        "them)",
    )
    parser.add_argument(
        "--namespace", default=None, help="the robot's namespace (default: the config's)"
    )
    parser.add_argument(
        "--router",
        default=None,
        metavar="ENDPOINT",
        help="join the bus as a client of this Zenoh router (default: the config's router, "
        "else the mesh)",
    )
    for o in spec.overrides:
        parser.add_argument(
            o.flag, dest=o.key, choices=spec.choices(o.key), default=None, help=f"{name}.{o.key}"
        )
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
        loaded = load_stack(args.config)
        config = spec.overridden(service_config(loaded, name, spec.config), args)
    except (ConfigError, OSError) as exc:
        log.error("bad config: %s", exc)
        return 2
    cpu = spec.cpu
    if cpu is not None:
        log.info("cpu: %s", apply_cpu_policy(cpu(config)))
    cfg = loaded.config
    try:
        if args.router is not None:
            cfg = dataclasses.replace(cfg, router=args.router, endpoints={})
        if args.namespace is not None:
            cfg = dataclasses.replace(cfg, namespace=args.namespace)
    except ValueError as exc:
        log.error("bad command line: %s", exc)
        return 2
    how = links(cfg.endpoints, cfg.router, name)
    listen = args.listen if args.listen is not None and how.mode == "peer" else how.listen
    connect = args.connect if args.connect is not None and how.mode == "peer" else how.connect
    if not listen and not connect:
        log.error(
            "bad config: %s: endpoints has no entry for %r (or pass --listen)", loaded.path, name
        )
        return 2
    topics = Topics(cfg.namespace)
    zenoh_file = loaded.zenoh_config_for(name)
    if cfg.security.enabled:
        from common.identity import check_identity  # cryptography: the secure profile's only

        try:
            check_identity(loaded.keys, name)
        except ConfigError as exc:
            log.error("bad config: %s", exc)
            return 2
        if zenoh_file is None or not zenoh_file.is_file():
            log.error(
                "bad config: %s: no %s (zennav security --config %s)",
                loaded.path, zenoh_file, loaded.path,
            )  # fmt: skip
            return 2
    try:
        bus = ZenohBus.open(
            listen,
            connect,
            how.mode,
            logger=logging.getLogger(f"zennav.{name}.bus"),
            config_file=zenoh_file,
            qos=delivery(topics),
        )
    except BusError as exc:
        log.error("%s", exc)
        return 1
    token: Token | None = None
    heartbeat: Heartbeat | None = None
    clock_sub: Subscription | None = None
    code, reason = 0, ""  # reason: why it failed, the last status's detail
    try:
        clock, clock_sub = make_clock(cfg.time_base, bus, topics)
        ctx = NodeContext(
            name, bus, topics, clock, config, cfg.robot, cfg.time_base, loaded.path.parent, log
        )
        node = spec.make_node(ctx)
        heartbeat = Heartbeat(ctx, node, args.peer)
        node.start()
        token = bus.announce(topics.alive(name))
        log.info("up: listen %s, connect %s (%s)", ",".join(listen), ",".join(connect), how.mode)
        heartbeat.poll(force=True)
        heartbeat.start_pulse()
        while not stop.is_set():
            heartbeat.begin_tick()
            node.tick()
            heartbeat.end_tick()
            heartbeat.poll()
            node.wake.wait(node.tick_period)
            node.wake.clear()
    except ConfigError as exc:  # a file the section names is bad (a map, a scenario)
        log.error("bad config: %s", exc)
        code, reason = 2, f"bad config: {exc}"
    except Exception as exc:
        log.exception("failed")
        code, reason = 1, f"{type(exc).__name__}: {exc}"
    finally:
        if cpu is not None:
            log.info("cpu while stopping: %s", finish_share())
        if heartbeat is not None:
            heartbeat.publish("stopping" if code == 0 else "error", reason)
        if token is not None:
            token.undeclare()
        if node is not None:
            node.close()
        if heartbeat is not None:  # once more: closing may have counted drops (a queue drained)
            heartbeat.publish(heartbeat.state, reason)
            heartbeat.close()
        if clock_sub is not None:
            clock_sub.undeclare()
        bus.close()
        log.info("stopped")
    return code
