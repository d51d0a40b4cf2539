"""`zennav replay FILE`: a recording back onto the bus, or through one planner again.

``zennav replay FILE [--rate R] [--loop] [--keys EXPR]`` republishes every message of the
recording (one file or a split set, zennav/recording.py) on its recorded key, in log_time
order, at its recorded time since the first message divided by ``--rate``, on an absolute
schedule (a late message does not delay the rest). Each payload is the codec's encoding of
the recorded message, the very bytes the publisher sent. ``--keys`` is a Zenoh key
expression (``zennav/robot0/*``, ``zennav/robot0/**``) or a comma list of topic
names (``pose,scan``); ``--robot`` moves the keys to another namespace. It joins the
running stack's mesh as `zennav status` does (or ``--connect``/``--listen``), and waits up
to ``--wait`` s for a subscriber before the first message, so nothing is sent into the void.

``zennav replay FILE --through local_planner`` (or ``global_planner``) runs that node again
on the recorded inputs, in memory as the lockstep runner runs nodes (zennav/lab/lockstep.py: the
real node, a MemoryBus, every message through the codec, a sim clock that follows the
recorded ``clock``), and compares what it publishes with what the recording says it
published. Inputs go in in log_time order; the node is ticked where the recording holds one
of its outputs (the times it ran). ``--config`` gives the node's section and the robot,
``--set section.key=value`` changes one value (``local_planner.dwa.heading_weight=0.3``).
It reports per output key: the counts (recorded, re-run), the largest difference over
paired messages (i-th with i-th, header and planning time aside: the largest absolute
difference of any number, inf where their shapes differ) and the first divergence (the
recorded stamp of the first pair that differs, or where one side runs out). Exit 0 either
way; 2 on a bad file or argument.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
import zenoh

from common.bus import MemoryBus, MemoryNetwork
from common.codec import encode
from common.config import ConfigError, build
from common.kinematics import RobotParams
from common.messages import Message, wire_fields
from common.node import Node, NodeContext, ServiceSpec, delivery, make_clock
from common.stack import load_stack
from common.topics import Key, Topics, topic
from zennav.errors import CliError
from zennav.recording import Keep, Recorded, RecordingError, read_recording
from zennav.registry import GLOBAL_PLANNER, LOCAL_PLANNER, SPECS
from zennav.status_cmd import add_common, stack_endpoints

WAIT = 5.0  # [s] wall, for a subscriber before the first message
SPIN = 0.002  # [s] the last of each wait is spent awake: a woken thread can start ms late
SAME = 1e-9  # largest difference that is no difference (float noise)
MEASURED = {"PlanResult": frozenset({"plan_ms"})}  # fields that time the run, not its result


@dataclass(frozen=True)
class Through:
    """A node --through can re-run: its spec, and the topics only it publishes (replan has
    other publishers), which are compared."""

    spec: ServiceSpec[Any]
    outputs: tuple[str, ...]

    @classmethod
    def of(cls, spec: ServiceSpec[Any]) -> Through:
        others = {t for s in SPECS if s is not spec for t in s.outputs}
        return cls(spec, tuple(t for t in spec.outputs if t not in others))


THROUGH: dict[str, Through] = {s.name: Through.of(s) for s in (LOCAL_PLANNER, GLOBAL_PLANNER)}


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="a recording back onto the bus, or through a planner again (--through)",
        description="Republish a recording with its timing, or re-run a node on its inputs.",
    )
    p.add_argument("file", type=Path, metavar="FILE.mcap", help="a recording, or a split set")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    p.add_argument("--loop", action="store_true", help="start over at the end, until Ctrl-C")
    p.add_argument("--keys", default=None, help="a Zenoh key expression or topic names a,b")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT")
    p.add_argument("--wait", type=float, default=WAIT, help="[s] for a subscriber at start")
    p.add_argument("--through", choices=sorted(THROUGH), default=None)
    p.add_argument("--config", type=Path, default=None, help="stack YAML for --through")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="change one config value for --through (YAML value)",
    )
    p.add_argument("--json", action="store_true", help="--through: one JSON object on stdout")
    add_common(p)
    p.set_defaults(func=run_cmd)


# --- what to replay --------------------------------------------------------------------------


def key_filter(expr: str | None) -> Keep | None:
    """``--keys``: a key expression (has a ``/``) or a comma list of topic names."""
    if expr is None:
        return None
    if "/" in expr:
        try:
            ke = zenoh.KeyExpr(expr)
        except zenoh.ZError as exc:
            raise CliError(f"--keys: {expr!r} is not a key expression ({exc})") from None
        return lambda _topic, key: bool(ke.intersects(zenoh.KeyExpr(key)))
    names = {n.strip() for n in expr.split(",") if n.strip()}
    return lambda topic, _key: topic in names or topic.split("/")[0] in names


def rekey(key: str, robot: str | None) -> str:
    """``zennav/<any>/rest`` as ``zennav/<robot>/rest`` (unchanged with robot None)."""
    if robot is None:
        return key
    parts = key.split("/", 2)
    return "/".join([parts[0], robot, parts[2]]) if len(parts) == 3 else key


def schedule(records: Iterable[Recorded], rate: float) -> Iterator[tuple[float, Recorded]]:
    """Each record with its due time [s] after the first one's, at ``rate``."""
    t0: int | None = None
    for r in records:
        if t0 is None:
            t0 = r.log_time
        yield (r.log_time - t0) / 1e9 / rate, r


@dataclass
class PlayStats:
    sent: int = 0
    late_max: float = 0.0  # [s] the latest a message went out after its due time


def play(
    records: Iterable[Recorded],
    publish: Callable[[str, bytes], None],
    rate: float,
    stop: threading.Event,
    clock: Callable[[], float] = time.monotonic,
    robot: str | None = None,
) -> PlayStats:
    """Publish ``records`` on schedule (see the module doc); returns what it did."""
    stats = PlayStats()
    start = clock()
    for due, r in schedule(records, rate):
        at = start + due
        wait = at - clock() - SPIN
        if wait > 0 and stop.wait(wait):
            break
        while clock() < at and not stop.is_set():
            time.sleep(0)  # yield, but stay runnable
        if stop.is_set():
            break
        publish(rekey(r.key, robot), encode(r.msg))
        stats.sent += 1
        stats.late_max = max(stats.late_max, clock() - (start + due))
    return stats


def _wait_for_subscribers(bus: Any, keys: list[str], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if any(bus.has_subscribers(k) for k in keys):
            return True
        time.sleep(0.02)
    return False


def replay_onto_bus(args: argparse.Namespace, keep: Keep | None) -> int:
    from common.bus import BusError, ZenohBus

    rate = float(args.rate)
    if not (math.isfinite(rate) and rate > 0):
        raise CliError(f"--rate must be > 0, got {args.rate}")
    try:
        first = list(_take(read_recording(args.file, keep), 200))
    except RecordingError as exc:
        raise CliError(str(exc)) from None
    if not first:
        raise CliError(f"{args.file}: nothing to replay (no message matches)")
    endpoints = stack_endpoints(args.robot, args.connect)
    listen = args.listen or []
    if not endpoints and not listen:
        raise CliError("no stack to replay into: start one (zennav up) or pass --connect/--listen")
    robot = args.robot if args.robot != "robot0" else None
    topics = Topics(args.robot)
    try:
        bus = ZenohBus.open(listen, endpoints, qos=delivery(topics))
    except (BusError, ValueError) as exc:
        raise CliError(f"cannot join the bus: {exc}") from None
    stop = threading.Event()
    total = PlayStats()
    try:
        keys = sorted({rekey(r.key, robot) for r in first})
        if not _wait_for_subscribers(bus, keys, args.wait):
            _say(f"no subscriber after {args.wait:g} s; replaying anyway")
        while True:
            try:
                s = play(read_recording(args.file, keep), bus.publish_raw, rate, stop, robot=robot)
            except RecordingError as exc:
                raise CliError(str(exc)) from None
            total.sent += s.sent
            total.late_max = max(total.late_max, s.late_max)
            if not args.loop or stop.is_set():
                break
    except KeyboardInterrupt:
        stop.set()
    finally:
        bus.close()
    _say(f"{total.sent} messages replayed (latest {total.late_max * 1e3:.1f} ms after its time)")
    return 0


def _take(it: Iterator[Recorded], n: int) -> Iterator[Recorded]:
    for i, r in enumerate(it):
        if i >= n:
            return
        yield r


# --- through a node --------------------------------------------------------------------------


def numbers(msg: Message) -> list[Any]:
    """The message's values, header and timings (:data:`MEASURED`) aside, for comparing two
    of a kind."""
    out: list[Any] = []
    skip = MEASURED.get(type(msg).__name__, frozenset()) | {"header"}
    for wf in wire_fields(type(msg)):
        if wf.name in skip:
            continue
        out.append(_flat(getattr(msg, wf.name)))
    return out


def _flat(v: Any) -> Any:
    if isinstance(v, Message):
        return [_flat(getattr(v, wf.name)) for wf in wire_fields(type(v))]
    if isinstance(v, tuple | list):
        return [_flat(x) for x in v]
    if isinstance(v, np.ndarray):
        return np.asarray(v, dtype=np.float64)
    return v


def difference(a: Message, b: Message) -> float:
    """The largest absolute difference of any number of ``a`` and ``b`` (header aside); inf
    where they differ in shape or in a non-number."""
    return _diff(numbers(a), numbers(b))


def _diff(a: Any, b: Any) -> float:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        if x.shape != y.shape:
            return math.inf
        return float(np.abs(x - y).max()) if x.size else 0.0
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return math.inf
        return max((_diff(x, y) for x, y in zip(a, b, strict=True)), default=0.0)
    if isinstance(a, bool | str | bytes | None) or isinstance(b, bool | str | bytes | None):
        return 0.0 if a == b else math.inf
    return abs(float(a) - float(b))


@dataclass
class KeyDiff:
    recorded: int = 0
    rerun: int = 0
    max_diff: float = 0.0
    first_divergence: float | None = None  # [s] recorded stamp

    def as_json(self) -> dict[str, Any]:
        return {
            "recorded": self.recorded,
            "rerun": self.rerun,
            "max_diff": self.max_diff if math.isfinite(self.max_diff) else "inf",
            "first_divergence_s": self.first_divergence,
        }


def compare(recorded: Sequence[Message], rerun: Sequence[Message]) -> KeyDiff:
    d = KeyDiff(len(recorded), len(rerun))
    for a, b in zip(recorded, rerun, strict=False):
        x = difference(a, b)
        d.max_diff = max(d.max_diff, x)
        if x > SAME and d.first_divergence is None:
            d.first_divergence = _stamp(a)
    if len(recorded) != len(rerun):
        d.max_diff = math.inf
        if d.first_divergence is None:
            n = min(len(recorded), len(rerun))
            longer = recorded if len(recorded) > n else rerun
            d.first_divergence = _stamp(longer[n])
    return d


def _stamp(msg: Message) -> float:
    header = getattr(msg, "header", None)
    return float(header.stamp) if header is not None else math.nan


def config_with(
    name: str, loaded_section: dict[str, Any], sets: Sequence[str], cls: type[Any]
) -> Any:
    """The node's section with ``--set name.a.b=value`` applied, built (ConfigError if bad)."""
    section = json.loads(json.dumps(loaded_section))  # a deep copy of plain YAML data
    for item in sets:
        path, eq, raw = item.partition("=")
        parts = path.split(".")
        if not eq or len(parts) < 2 or parts[0] != name:
            raise CliError(f"--set {item!r}: expected {name}.KEY=VALUE")
        node = section
        for p in parts[1:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise CliError(f"--set {item!r}: {p} is not a section")
        node[parts[-1]] = yaml.safe_load(raw)
    return build(cls, section, where=f"{name} (--config/--set)")


@dataclass
class ThroughResult:
    node: str
    keys: dict[str, KeyDiff] = field(default_factory=dict)

    @property
    def same(self) -> bool:
        return all(d.max_diff <= SAME for d in self.keys.values())


SERVED = ("map", "goal_status")  # what nodes get() at start and on demand


def _newest(served: dict[str, Message], name: str) -> Callable[[], Message | None]:
    return lambda: served.get(name)


def through(
    records: Iterable[Recorded], name: str, config: Any, robot: RobotParams
) -> ThroughResult:
    """Re-run node ``name`` on the recorded inputs (see the module doc)."""
    spec = THROUGH[name]
    recorded: dict[str, list[Message]] = {t: [] for t in spec.outputs}
    rerun: dict[str, list[Message]] = {t: [] for t in spec.outputs}
    network = MemoryNetwork()
    node: Node | None = None
    player: MemoryBus | None = None
    served: dict[str, Message] = {}
    for r in records:
        base = r.topic.split("/")[0]
        if node is None:
            topics = Topics(r.key.split("/")[1])
            player = MemoryBus(network)
            for t in SERVED:  # the newest recorded value stands in for its server
                player.serve(topics.key(t), _newest(served, t))
            bus = MemoryBus(network)
            clock, _ = make_clock("sim", bus, topics)
            ctx = NodeContext(name, bus, topics, clock, config, robot, "sim", Path.cwd())
            node = spec.spec.make_node(ctx)
            for t in spec.outputs:
                bus.subscribe(topics.key(t), topic(t).type, rerun[t].append)
            node.start()
        assert player is not None
        if base in spec.outputs:
            recorded[base].append(r.msg)
            node.tick()
        elif base != "status":
            if base in SERVED:
                served[base] = r.msg
            player.publish(Key(r.key, type(r.msg)), r.msg)  # as recorded
    if node is not None:
        node.close()
    return ThroughResult(name, {t: compare(recorded[t], rerun[t]) for t in spec.outputs})


def through_cmd(args: argparse.Namespace, keep: Keep | None) -> int:
    name = args.through
    spec = THROUGH[name]
    if args.config is not None:
        loaded = load_stack(args.config)
        section = dict(loaded.sections.get(name, {}))
        robot = loaded.config.robot
    else:
        section, robot = {}, RobotParams()
    try:
        config = config_with(name, section, args.set, spec.spec.config)
    except ConfigError as exc:
        raise CliError(str(exc)) from None
    try:
        result = through(read_recording(args.file, keep), name, config, robot)
    except RecordingError as exc:
        raise CliError(str(exc)) from None
    if args.json:
        doc = {"node": name, "same": result.same}
        doc["keys"] = {k: d.as_json() for k, d in result.keys.items()}
        sys.stdout.write(json.dumps(doc) + "\n")
        return 0
    print(f"{name} re-run on {args.file}: {'no difference' if result.same else 'different'}")
    for key, d in result.keys.items():
        first = "-" if d.first_divergence is None else f"{d.first_divergence:.3f} s"
        print(
            f"  {key:12s} recorded {d.recorded:6d}  re-run {d.rerun:6d}"
            f"  largest difference {d.max_diff:.6g}  first divergence {first}"
        )
    return 0


def run_cmd(args: argparse.Namespace) -> int:
    keep = key_filter(args.keys)
    if args.through is not None:
        return through_cmd(args, keep)
    return replay_onto_bus(args, keep)


def _say(text: str) -> None:
    sys.stderr.write(f"zennav replay: {text}\n")
    sys.stderr.flush()
