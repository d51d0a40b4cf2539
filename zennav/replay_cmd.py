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
published. Inputs go in by their stamps (:func:`by_stamps`), not in the recorder's receipt
order; the node is ticked where the recording holds one of its cycles' outputs (the times
it ran). ``--config`` gives the node's section and the robot, ``--set section.key=value``
changes one value (``local_planner.dwa.heading_weight=0.3``). It reports per output key:
the counts (recorded, re-run), how many messages have no equal partner, the largest
difference of any number over paired messages (paired by stamp, in order within a stamp;
header and planning time aside) and the first divergence (the stamp of the first message
that differs). A recording without the node's clock, inputs or outputs is refused in one
line that says what to record instead. A node that ran live races its own inputs, which no
recording resolves: where such a recording differs, a line says so (:meth:`ThroughResult.why`).
Exit codes: :data:`EXIT_CODES`.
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
from services.local_planner.config import LocalPlannerConfig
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
    """A node --through can re-run: its spec, the topics only it publishes (replan has other
    publishers), which are compared, the output that marks one of its cycles, the input a
    cycle answers, and the inputs it cannot run without (of its config)."""

    spec: ServiceSpec[Any]
    outputs: tuple[str, ...]
    cycle: str | None  # one of these per cycle (None: every output is a cycle)
    trigger: str | None  # the input a cycle answers (a cycle before it ran on the period)
    needs: Callable[[Any], tuple[str, ...]]

    @classmethod
    def of(
        cls,
        spec: ServiceSpec[Any],
        cycle: str | None,
        trigger: str | None,
        needs: Callable[[Any], tuple[str, ...]],
    ) -> Through:
        others = {t for s in SPECS if s is not spec for t in s.outputs}
        outputs = tuple(t for t in spec.outputs if t not in others)
        return cls(spec, outputs, cycle, trigger, needs)


def _local_needs(cfg: LocalPlannerConfig) -> tuple[str, ...]:
    return ("map", "pose", "keypoint", *(("scan",) if cfg.use_scan else ()))


THROUGH: dict[str, Through] = {
    "local_planner": Through.of(LOCAL_PLANNER, "cmd_vel", "pose", _local_needs),
    "global_planner": Through.of(
        GLOBAL_PLANNER, None, None, lambda _cfg: ("map", "pose", "goal_status")
    ),
}
STEP = ("obstacles", "scan", "odom", "pose", "sim_outcome")  # world_sim's step after its clock
SAME_EXIT, DIFFERENT, CANNOT = 0, 1, 3  # --through's exit codes (2: zennav/cli.py's)
EXIT_CODES = (
    "--through exits 0 when the re-run publishes what the recording holds, 1 when anything "
    "differs, 2 on a bad file or argument, 3 when the recording cannot run the node again (it "
    "says what it lacks and what to record instead)."
)


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="a recording back onto the bus, or through a planner again (--through)",
        description="Republish a recording with its timing, or re-run a node on its inputs.",
        epilog=EXIT_CODES,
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
    if not (math.isfinite(args.wait) and args.wait >= 0):
        raise CliError(f"--wait must be finite and >= 0 s, got {args.wait}")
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


class Incomparable(ValueError):
    """Two messages of a kind that differ in shape or in a value that is not a number."""


def difference(a: Message, b: Message) -> float:
    """The largest absolute difference of any number of ``a`` and ``b`` (header aside);
    :class:`Incomparable` where they differ in shape or in a non-number."""
    return _diff(numbers(a), numbers(b))


def _diff(a: Any, b: Any) -> float:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
        if x.shape != y.shape:
            raise Incomparable(f"shape {x.shape} against {y.shape}")
        return float(np.abs(x - y).max()) if x.size else 0.0
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            raise Incomparable(f"{len(a)} values against {len(b)}")
        return max((_diff(x, y) for x, y in zip(a, b, strict=True)), default=0.0)
    if isinstance(a, bool | str | bytes | None) or isinstance(b, bool | str | bytes | None):
        if a != b:
            raise Incomparable(f"{a!r} against {b!r}")
        return 0.0
    return abs(float(a) - float(b))


@dataclass
class KeyDiff:
    """One output key compared: its messages paired by stamp (see :func:`compare`)."""

    recorded: int = 0
    rerun: int = 0
    differing: int = 0  # messages without an equal partner (a pair that differs counts once)
    max_diff: float = 0.0  # the largest difference of any number over pairs of one shape
    first_divergence: float | None = None  # [s] the stamp of the first message that differs

    @property
    def same(self) -> bool:
        return self.differing == 0

    def as_json(self) -> dict[str, Any]:
        return {
            "recorded": self.recorded,
            "rerun": self.rerun,
            "differing": self.differing,
            "max_diff": self.max_diff,
            "first_divergence_s": self.first_divergence,
        }


def compare(recorded: Sequence[Message], rerun: Sequence[Message]) -> KeyDiff:
    """Pair the messages of one key by stamp, the i-th of a stamp with the i-th of it on the
    other side (so a cycle more or less shifts nothing after it), and count what differs."""
    d = KeyDiff(len(recorded), len(rerun))
    a, b = _by_stamp(recorded), _by_stamp(rerun)
    for stamp in sorted(a.keys() | b.keys()):
        xs, ys = a.get(stamp, []), b.get(stamp, [])
        differing = abs(len(xs) - len(ys))
        for x, y in zip(xs, ys, strict=False):
            try:
                diff = difference(x, y)
            except Incomparable:
                differing += 1
                continue
            d.max_diff = max(d.max_diff, diff)
            differing += diff > SAME
        if differing and d.first_divergence is None:
            d.first_divergence = stamp
        d.differing += differing
    return d


def _by_stamp(msgs: Sequence[Message]) -> dict[float, list[Message]]:
    out: dict[float, list[Message]] = {}
    for m in msgs:
        out.setdefault(_stamp(m), []).append(m)
    return out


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


class CannotReplay(Exception):
    """The recording cannot re-run the node: one line, what it lacks and what to record."""


@dataclass
class ThroughResult:
    node: str
    keys: dict[str, KeyDiff] = field(default_factory=dict)
    live: bool = False  # the node ran live when this was recorded (its heartbeats are in it)

    @property
    def same(self) -> bool:
        return all(d.same for d in self.keys.values())

    def why(self) -> str | None:
        """Why a live recording's differences may not be a change (None when same or not
        live)."""
        if self.same or not self.live:
            return None
        n = sum(d.differing for d in self.keys.values())
        return (
            f"{self.node} ran live when this was recorded: a live node's cycle races its "
            "inputs, and a recording holds when each message was stamped, not when the node "
            f"took it in, so these {n} differences may be such races rather than a change; "
            f"to gate a change, re-run a lockstep recording instead: {RECORD_LOCKSTEP}"
        )


SERVED = ("map", "goal_status")  # what nodes get() at start and on demand
RECORD_LOCKSTEP = "zennav simulate SCENARIO.yaml --record FILE.mcap"
RECORD_ALL = "record every key of the robot (zennav record without --keys)"


def _newest(served: dict[str, Message], name: str) -> Callable[[], Message | None]:
    return lambda: served.get(name)


def by_stamps(records: Iterable[Recorded], spec: Through) -> list[Recorded]:
    """The records in the order the node met them, by their stamps (the publishers' sim
    clock), not by when the recorder received them (its receipt order mixes publishers, and a
    recorder held off the CPU receives a second of them at once). At one stamp: the clock,
    then world_sim's step (:data:`STEP`, in its order), then the rest as received. A cycle
    of the node answers its trigger (a new pose): of n cycles at one stamp, the first n-1
    ran on the control period before the trigger arrived, woken by the step's first
    message, and the last after it."""
    recs = [r for r in records if _base(r) != "status"]
    cycles: dict[int, list[int]] = {}  # stamp -> the indices of its cycles
    for i, r in enumerate(recs):
        if _base(r) == spec.cycle:
            cycles.setdefault(r.publish_time, []).append(i)
    early: set[int] = set()  # the cycles that ran before their stamp's trigger
    if spec.trigger is not None:
        for idx in cycles.values():
            early.update(sorted(idx, key=lambda i: recs[i].sequence)[:-1])

    def key(item: tuple[int, Recorded]) -> tuple[int, int, int, int]:
        i, r = item
        base = _base(r)
        if base == "clock":
            return (r.publish_time, 0, 0, i)
        if base in STEP:
            return (r.publish_time, 1, 2 * STEP.index(base), i)
        if i in early:  # woken by the step's first message
            return (r.publish_time, 1, 1, r.sequence)
        return (r.publish_time, 3 if base in spec.outputs else 2, 0, i)

    return [r for _, r in sorted(enumerate(recs), key=key)]


def _base(r: Recorded) -> str:
    return r.topic.split("/")[0]


def check_inputs(records: Sequence[Recorded], name: str, spec: Through, config: Any) -> None:
    """CannotReplay unless the recording holds the node's clock, inputs and outputs."""
    held = {_base(r) for r in records}
    if "clock" not in held:
        raise CannotReplay(
            f"it holds no clock: its stack ran on time_base: wall, where {name} judged its "
            "inputs' ages by its own clock, which no recording holds; replay --through needs "
            f"a sim-time recording ({RECORD_LOCKSTEP}, or a time_base: sim stack)"
        )
    missing = [k for k in spec.needs(config) if k not in held]
    if missing:
        raise CannotReplay(
            f"it holds no {', '.join(missing)} ({name}'s inputs), so {name} cannot re-run "
            f"on it; {RECORD_ALL}"
        )
    if not held & set(spec.outputs):
        raise CannotReplay(
            f"it holds none of {name}'s outputs ({', '.join(spec.outputs)}): nothing to "
            f"compare with; {RECORD_ALL}"
        )


def through(
    records: Iterable[Recorded], name: str, config: Any, robot: RobotParams
) -> ThroughResult:
    """Re-run node ``name`` on the recorded inputs (see the module doc)."""
    spec = THROUGH[name]
    records = list(records)
    check_inputs(records, name, spec, config)
    live = any(r.topic == f"status/{name}" for r in records)
    recorded: dict[str, list[Message]] = {t: [] for t in spec.outputs}
    rerun: dict[str, list[Message]] = {t: [] for t in spec.outputs}
    network = MemoryNetwork()
    node: Node | None = None
    player: MemoryBus | None = None
    served: dict[str, Message] = {}
    for r in by_stamps(records, spec):
        base = _base(r)
        if node is None:
            topics = Topics(r.key.split("/")[1])
            player = MemoryBus(network)
            for t in SERVED:  # the newest value fed stands in for its server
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
            if base == spec.cycle or spec.cycle is None:
                node.tick()
        else:
            if base in SERVED:
                served[base] = r.msg
            player.publish(Key(r.key, type(r.msg)), r.msg)  # as recorded
    if node is not None:
        node.close()
    keys = {t: compare(recorded[t], rerun[t]) for t in spec.outputs}
    return ThroughResult(name, keys, live)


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
    except CannotReplay as exc:
        _say(f"{args.file}: cannot replay through {name}: {exc}")
        return CANNOT
    code = SAME_EXIT if result.same else DIFFERENT
    why = result.why()
    if args.json:
        doc: dict[str, Any] = {"node": name, "same": result.same, "live": result.live}
        doc["why"] = why
        doc["keys"] = {k: d.as_json() for k, d in result.keys.items()}
        sys.stdout.write(json.dumps(doc) + "\n")
    else:
        print(f"{name} re-run on {args.file}: {'no difference' if result.same else 'different'}")
        for key, d in result.keys.items():
            first = "-" if d.first_divergence is None else f"{d.first_divergence:.3f} s"
            print(
                f"  {key:12s} recorded {d.recorded:6d}  re-run {d.rerun:6d}"
                f"  differing {d.differing:6d}  largest difference {d.max_diff:.6g}"
                f"  first divergence {first}"
            )
    if why is not None:
        _say(why)
    return code


def run_cmd(args: argparse.Namespace) -> int:
    keep = key_filter(args.keys)
    if args.through is not None:
        return through_cmd(args, keep)
    return replay_onto_bus(args, keep)


def _say(text: str) -> None:
    sys.stderr.write(f"zennav replay: {text}\n")
    sys.stderr.flush()
