"""Every message that travels on the bus, one frozen dataclass per wire type.

Frames follow REP-103/105: positions in the ENU world frame [m] (x east, y north), yaw
counter-clockwise from +x (east) [rad], body velocities in FLU (v forward [m/s], w
counter-clockwise [rad/s]).

Every top-level message starts with ``header: Header``: the sender's clock (``stamp`` [s], sim
time or wall time) and a per-publisher sequence number (``seq``). :class:`Pose2D` and
:class:`TrackedObstacle` are parts of other messages; they have no header of their own.

Construction validates and normalises every field (the same rules the codec applies to what
arrives from the wire): numbers must be finite, ints are ints, strings are bounded, enum-like
strings are in their set (an enum field holds the enum's member; its value is what travels),
arrays get their documented dtype and shape and are stored as private read-only copies. A bad
field is a :class:`MessageError` naming the type and the field.

Messages holding arrays compare with :func:`messages_equal` (``==`` calls it too); they are not
hashable.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Literal, NamedTuple, TypeAlias

import numpy as np
import numpy.typing as npt

from common.grid import OccupancyGrid

F64Array: TypeAlias = npt.NDArray[np.float64]
F32Array: TypeAlias = npt.NDArray[np.float32]
U8Array: TypeAlias = npt.NDArray[np.uint8]

MAX_STR = 4096  # [chars] longest string field
MAX_MAP_SIDE = 4096  # [cells] widest / tallest map
MAX_SCAN_BEAMS = 10_000  # beams in one scan
MAX_PATH_POINTS = 1_000_000  # poses in one path (and key points)
MAX_OBSTACLES = 10_000  # tracked obstacles in one message
MAX_CANDIDATES = 10_000  # local-planner rollouts in one message


class PlanStatus(StrEnum):
    """How a planning request ended; each failure is one PlanningError of the global planner."""

    OK = "ok"
    START_BLOCKED = "start_blocked"
    GOAL_BLOCKED = "goal_blocked"
    NO_PATH = "no_path"
    CANCELLED = "cancelled"
    ERROR = "error"


class FollowState(StrEnum):
    """Where the robot is along its path (the key-point manager's verdict)."""

    FOLLOWING = "following"
    BLOCKED = "blocked"  # a replan is asked for
    ARRIVED = "arrived"


class SimState(StrEnum):
    """The world sim's run: waiting for a goal, running, or how it ended."""

    PAUSED = "paused"
    RUNNING = "running"
    REACHED = "reached"
    TIMEOUT = "timeout"
    COLLISION = "collision"
    LOST = "lost"  # the world is gone (a sim restarted with no checkpoint during a goal)

    @property
    def ended(self) -> bool:
        """Whether this is a verdict on the run (the world stands still)."""
        return self not in (SimState.PAUSED, SimState.RUNNING)


class LocalState(StrEnum):
    """The local planner's state (LocalPlannerStatus): what the robot does with its command."""

    DRIVING = "driving"  # the DWA's command
    ROTATING = "rotating"  # turning on the spot toward a target behind the robot
    EVADING = "evading"  # getting out of a mover's way
    BRAKING = "braking"  # nothing admissible, or no progress while moving: stopping straight
    RECOVERING = "recovering"  # a recovery manoeuvre: a turn on the spot, backing off, an arc
    STUCK = "stuck"  # recoveries used up (or none possible): a replan is asked for


ServiceState: TypeAlias = Literal["starting", "ready", "stopping", "error"]
GoalState: TypeAlias = Literal["accepted", "active", "succeeded", "aborted"]


class MessageError(ValueError):
    """A message field has the wrong type or an out-of-range value."""

    def __init__(self, type_name: str, field_name: str, reason: str) -> None:
        self.type_name = type_name
        self.field_name = field_name
        self.reason = reason
        super().__init__(f"{type_name}.{field_name}: {reason}")


class ArraySpec(NamedTuple):
    """How an array field looks: its dtype, its shape (-1 = any length) and the length bound."""

    dtype: str  # numpy dtype name, e.g. "float64"; travels little-endian
    shape: tuple[int, ...]  # e.g. (-1, 2): any number of rows of two columns
    max_len: int  # bound on the free (first) dimension


class WireField(NamedTuple):
    """One field as the validator and the codec see it (derived from the type annotations)."""

    name: str
    kind: Literal["float", "int", "str", "choice", "bytes", "pair", "message", "messages", "array"]
    optional: bool  # None allowed
    choices: frozenset[str]  # kind "choice"
    message: type[Message] | None  # kind "message" / "messages"
    array: ArraySpec | None  # kind "array"
    max_len: int  # kind "bytes" / "messages"
    enum: type[StrEnum] | None = None  # kind "choice" of an enum: values become its members


def _array(dtype: str, shape: tuple[int, ...], max_len: int) -> dict[str, Any]:
    return {"array": ArraySpec(dtype, shape, max_len)}


def wire_fields(cls: type[Message]) -> tuple[WireField, ...]:
    """The fields of a message type, in declaration order, classified for validation and coding.

    Worked out from the annotations once per class, then kept on the class.
    """
    cached: tuple[WireField, ...] | None = cls.__dict__.get("_wire_fields")
    if cached is None:
        cached = _classify(cls)
        type.__setattr__(cls, "_wire_fields", cached)
    return cached


def _classify(cls: type[Message]) -> tuple[WireField, ...]:
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        tp = hints[f.name]
        optional = False
        if typing.get_origin(tp) in (typing.Union, types.UnionType):
            members = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(members) != 1:
                raise TypeError(f"{cls.__name__}.{f.name}: only `X | None` unions are supported")
            tp, optional = members[0], True
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        choices: frozenset[str] = frozenset()
        message: type[Message] | None = None
        spec: ArraySpec | None = f.metadata.get("array")
        max_len = int(f.metadata.get("max_len", 0))
        enum: type[StrEnum] | None = None
        kind: Any
        if spec is not None:
            kind = "array"
        elif tp is float:
            kind = "float"
        elif tp is int:
            kind = "int"
        elif tp is str:
            kind = "str"
        elif tp is bytes:
            kind = "bytes"
        elif origin is Literal:
            kind, choices = "choice", frozenset(str(a) for a in args)
        elif isinstance(tp, type) and issubclass(tp, StrEnum):
            kind, choices, enum = "choice", frozenset(m.value for m in tp), tp
        elif origin is tuple and args == (float, float):
            kind = "pair"
        elif origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            kind, message = "messages", args[0]
        elif isinstance(tp, type) and issubclass(tp, Message):
            kind, message = "message", tp
        else:
            raise TypeError(f"{cls.__name__}.{f.name}: unsupported field type {tp!r}")
        out.append(WireField(f.name, kind, optional, choices, message, spec, max_len, enum))
    return tuple(out)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _real(value: Any) -> float | None:
    """``value`` as a float if it is a real number (bools are not); None otherwise."""
    t = type(value)
    if t is float or t is int:  # the common case, without the slow ABC checks below
        return float(value)
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        return None
    return float(value)


def _normalise(type_name: str, wf: WireField, value: Any) -> Any:
    """The canonical value for one field, or a MessageError."""

    def fail(reason: str) -> MessageError:
        return MessageError(type_name, wf.name, reason)

    if value is None:
        if wf.optional:
            return None
        raise fail("must not be None")
    kind = wf.kind
    t = type(value)
    if kind == "float" and t is float and math.isfinite(value):  # fast paths, same results
        return value
    if kind == "int" and t is int:
        return value
    if kind == "str" and t is str and len(value) <= MAX_STR:
        return value
    if wf.kind == "float":
        number = _real(value)
        if number is None:
            raise fail(f"expected a number, got {type(value).__name__}")
        if not math.isfinite(number):
            raise fail(f"must be finite, got {number}")
        return number
    if wf.kind == "int":
        if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
            raise fail(f"expected an integer, got {type(value).__name__}")
        return int(value)
    if wf.kind in ("str", "choice"):
        if not isinstance(value, str):
            raise fail(f"expected a string, got {type(value).__name__}")
        if len(value) > MAX_STR:
            raise fail(f"longer than {MAX_STR} characters ({len(value)})")
        if wf.kind == "choice" and value not in wf.choices:
            raise fail(f"must be one of {'|'.join(sorted(wf.choices))}, got {_short(value)}")
        return value if wf.enum is None else wf.enum(value)
    if wf.kind == "bytes":
        if not isinstance(value, bytes | bytearray | memoryview):
            raise fail(f"expected bytes, got {type(value).__name__}")
        data = bytes(value)
        if wf.max_len and len(data) > wf.max_len:
            raise fail(f"longer than {wf.max_len} bytes ({len(data)})")
        return data
    if wf.kind == "pair":
        if not isinstance(value, tuple | list) or len(value) != 2:
            raise fail(f"expected a pair of numbers, got {_short(value)}")
        pair = (_real(value[0]), _real(value[1]))
        if pair[0] is None or pair[1] is None:
            raise fail(f"expected a pair of numbers, got {_short(value)}")
        if not (math.isfinite(pair[0]) and math.isfinite(pair[1])):
            raise fail(f"must be finite, got {pair}")
        return pair
    if wf.kind == "message":
        assert wf.message is not None
        if type(value) is not wf.message:
            raise fail(f"expected {wf.message.__name__}, got {type(value).__name__}")
        return value
    if wf.kind == "messages":
        assert wf.message is not None
        if not isinstance(value, tuple | list):
            raise fail(f"expected a sequence of {wf.message.__name__}, got {_short(value)}")
        if len(value) > wf.max_len:
            raise fail(f"more than {wf.max_len} items ({len(value)})")
        for i, item in enumerate(value):
            if type(item) is not wf.message:
                raise fail(f"item {i}: expected {wf.message.__name__}, got {type(item).__name__}")
        return tuple(value)
    assert wf.array is not None  # kind "array"
    return _normalise_array(wf.array, value, fail)


def _normalise_array(
    spec: ArraySpec, value: Any, fail: typing.Callable[[str], MessageError]
) -> npt.NDArray[Any]:
    dtype = np.dtype(spec.dtype)
    if isinstance(value, np.ndarray) and value.dtype.kind not in "biuf":
        raise fail(f"expected a numeric array, got dtype {value.dtype}")
    try:
        arr = np.array(value, dtype=dtype, copy=True, order="C")
    except Exception as exc:  # strings, ragged lists, complex numbers, ...
        raise fail(f"not an array of {spec.dtype} ({type(exc).__name__})") from None
    if arr.size == 0 and arr.ndim != len(spec.shape):  # [] for "no rows"
        arr = arr.reshape((0, *spec.shape[1:]))
    if arr.ndim != len(spec.shape) or any(
        want not in (-1, got) for want, got in zip(spec.shape, arr.shape, strict=True)
    ):
        want_text = "(" + ", ".join("n" if d == -1 else str(d) for d in spec.shape) + ")"
        raise fail(f"shape must be {want_text}, got {arr.shape}")
    if arr.shape[0] > spec.max_len:
        raise fail(f"more than {spec.max_len} rows ({arr.shape[0]})")
    if dtype.kind == "f" and not bool(np.isfinite(arr).all()):
        raise fail("must be finite (found NaN or inf)")
    arr.setflags(write=False)
    return arr


def _check(ok: bool, msg: Message, field_name: str, reason: str) -> None:
    if not ok:
        raise MessageError(type(msg).__name__, field_name, reason)


class Message:
    """Base of every wire type: validates and normalises the fields after construction."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        for wf in wire_fields(type(self)):
            object.__setattr__(self, wf.name, _normalise(name, wf, getattr(self, wf.name)))
        self._validate()

    def _validate(self) -> None:
        """Type-specific invariants, on already normalised fields."""

    def __eq__(self, other: object) -> bool:  # used by the eq=False (array-holding) types
        if type(other) is not type(self):
            return NotImplemented
        return messages_equal(self, other)  # (defining __eq__ makes Message unhashable)


def messages_equal(a: object, b: object) -> bool:
    """Field-by-field equality of two messages: arrays by dtype, shape and values."""
    if type(a) is not type(b):
        return False
    if isinstance(a, Message):
        return all(
            messages_equal(getattr(a, f.name), getattr(b, f.name))
            for f in dataclasses.fields(a)  # type: ignore[arg-type]
        )
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray)
        return a.dtype == b.dtype and a.shape == b.shape and bool(np.array_equal(a, b))
    if isinstance(a, tuple | list):
        assert isinstance(b, tuple | list)
        return len(a) == len(b) and all(messages_equal(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


# --- parts ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Header(Message):
    """Who-when of a message: the sender's clock and its sequence number on this key.

    ``seq`` counts per publisher and key (1, 2, 3, ... on each key it publishes), so a
    receiver or recorder can find gaps per key. ``stamp`` is on the stack's time base (sim
    time from world_sim's clock, or the sender's wall clock): compare stamps of one sender, or
    of senders on one clock, never a remote stamp with the local clock."""

    stamp: float  # [s] sender's clock (sim time or wall time), >= 0
    seq: int  # per-publisher, per-key sequence number, >= 0, +1 per message

    def _validate(self) -> None:
        _check(self.stamp >= 0.0, self, "stamp", f"must be >= 0, got {self.stamp}")
        _check(self.seq >= 0, self, "seq", f"must be >= 0, got {self.seq}")


@dataclass(frozen=True)
class Pose2D(Message):
    """A planar pose in the ENU world frame."""

    x: float  # [m] ENU east
    y: float  # [m] ENU north
    yaw: float  # [rad] CCW from east


@dataclass(frozen=True)
class TrackedObstacle(Message):
    """One moving obstacle as the tracker sees it: a disc with a velocity.

    The one type of a tracked mover: the sim's tracker makes them and the planners' cores take
    them as plain data (this module imports no bus, codec or zenoh)."""

    id: int  # tracker's id, stable while the obstacle is tracked, >= 0
    x: float  # [m] ENU centre
    y: float  # [m] ENU centre
    vx: float  # [m/s] ENU velocity
    vy: float  # [m/s] ENU velocity
    radius: float  # [m] >= 0

    def _validate(self) -> None:
        _check(self.id >= 0, self, "id", f"must be >= 0, got {self.id}")
        _check(self.radius >= 0.0, self, "radius", f"must be >= 0, got {self.radius}")


# --- messages --------------------------------------------------------------------------------


@dataclass(frozen=True)
class PoseStamped(Message):
    """The robot's pose at ``header.stamp``."""

    header: Header
    pose: Pose2D


@dataclass(frozen=True)
class Twist(Message):
    """A body-velocity command or measurement (FLU)."""

    header: Header
    v: float  # [m/s] forward
    w: float  # [rad/s] CCW yaw rate


@dataclass(frozen=True)
class MapMsg(Message):
    """An occupancy grid: ``data`` is height*width uint8 cells, row-major, row 0 at the top.

    0 = free, 1 = blocked. The bottom-left cell's corner sits at ``origin`` (ENU), as
    :class:`common.grid.OccupancyGrid` places it.
    """

    header: Header
    width: int  # [cells] columns, 1..MAX_MAP_SIDE
    height: int  # [cells] rows, 1..MAX_MAP_SIDE
    resolution: float  # [m/cell] > 0
    origin: tuple[float, float]  # [m] ENU (x, y) of the bottom-left cell's corner
    data: bytes = field(metadata={"max_len": MAX_MAP_SIDE * MAX_MAP_SIDE})  # height*width uint8
    version: int = 0  # the map server's count of changes, >= 0; a PathMsg names the one it used

    def _validate(self) -> None:
        _check(self.version >= 0, self, "version", f"must be >= 0, got {self.version}")
        for name in ("width", "height"):
            side = getattr(self, name)
            _check(1 <= side <= MAX_MAP_SIDE, self, name, f"must be 1..{MAX_MAP_SIDE}, got {side}")
        _check(self.resolution > 0.0, self, "resolution", f"must be > 0, got {self.resolution}")
        need = self.width * self.height
        _check(
            len(self.data) == need,
            self,
            "data",
            f"has {len(self.data)} bytes, width*height needs {need}",
        )
        cells = np.frombuffer(self.data, dtype=np.uint8)
        _check(bool((cells <= 1).all()), self, "data", "cells must be 0 (free) or 1 (blocked)")

    @classmethod
    def from_grid(cls, header: Header, grid: OccupancyGrid, version: int = 0) -> MapMsg:
        """The message for an occupancy grid."""
        data = grid.blocked.astype(np.uint8).tobytes(order="C")
        return cls(header, grid.width, grid.height, grid.resolution, grid.origin, data, version)

    def to_grid(self, source: str = "") -> OccupancyGrid:
        """The occupancy grid this message carries."""
        cells = np.frombuffer(self.data, dtype=np.uint8).reshape(self.height, self.width)
        return OccupancyGrid(cells != 0, self.resolution, self.origin, source)


@dataclass(frozen=True, eq=False)
class PathMsg(Message):
    """A planned path and its key points (the turning points the robot steers through)."""

    header: Header
    poses: F64Array = field(metadata=_array("float64", (-1, 2), MAX_PATH_POINTS))  # (n, 2) [m]
    key_points: F64Array = field(metadata=_array("float64", (-1, 2), MAX_PATH_POINTS))  # (k, 2) [m]
    map_version: int = 0  # MapMsg.version of the map this path was planned on, >= 0
    goal_id: int = 0  # Goal.id this path leads to, >= 0

    def _validate(self) -> None:
        _check(self.map_version >= 0, self, "map_version", f"must be >= 0, got {self.map_version}")
        _check(self.goal_id >= 0, self, "goal_id", f"must be >= 0, got {self.goal_id}")


@dataclass(frozen=True)
class KeyPoint(Message):
    """The key point the robot is heading to now, and how far along the path it is."""

    header: Header
    index: int  # row of this key point in PathMsg.key_points, >= 0
    x: float  # [m] ENU
    y: float  # [m] ENU
    progress: float  # share of the path done, 0..1
    remaining: float  # [m] path length left to the goal, >= 0
    state: FollowState  # following the path, blocked (a replan is asked for), or arrived

    def _validate(self) -> None:
        _check(self.index >= 0, self, "index", f"must be >= 0, got {self.index}")
        _check(0.0 <= self.progress <= 1.0, self, "progress", f"must be 0..1, got {self.progress}")
        _check(self.remaining >= 0.0, self, "remaining", f"must be >= 0, got {self.remaining}")


@dataclass(frozen=True, eq=False)
class Scan(Message):
    """A planar range scan; beam i points at angle_min + i*angle_increment (FLU body frame)."""

    header: Header
    angle_min: float  # [rad] first beam, CCW from forward
    angle_increment: float  # [rad] between beams
    range_max: float  # [m] > 0, within float32; a beam with no return reads range_max
    ranges: F32Array = field(metadata=_array("float32", (-1,), MAX_SCAN_BEAMS))  # (n,) [m]

    def _validate(self) -> None:
        top = float(np.finfo(np.float32).max)  # the ranges are float32: so is their bound
        _check(
            0.0 < self.range_max <= top,
            self,
            "range_max",
            f"must be > 0 and <= {top:.4g}, got {self.range_max}",
        )
        if self.ranges.size:
            lo, hi = float(self.ranges.min()), float(self.ranges.max())
            _check(lo >= 0.0, self, "ranges", f"must be >= 0, got {lo}")
            # float32 rounding of range_max itself is fine
            top = float(np.float32(self.range_max))
            _check(hi <= top, self, "ranges", f"must be <= range_max {self.range_max}, got {hi}")


@dataclass(frozen=True)
class TrackedObstacles(Message):
    """Every obstacle the tracker follows at ``header.stamp``."""

    header: Header
    obstacles: tuple[TrackedObstacle, ...] = field(metadata={"max_len": MAX_OBSTACLES})


@dataclass(frozen=True)
class Goal(Message):
    """A request to go somewhere; with yaw None the final heading is free. The sender picks
    ``id``; the goal's GoalStatus messages carry it back."""

    header: Header
    x: float  # [m] ENU
    y: float  # [m] ENU
    yaw: float | None = None  # [rad] CCW from east, or None = any heading
    id: int = 0  # sender-chosen, >= 0

    def _validate(self) -> None:
        _check(self.id >= 0, self, "id", f"must be >= 0, got {self.id}")


@dataclass(frozen=True)
class GoalStatus(Message):
    """The active goal and how it is going, from the service that holds it (keypoint_manager).

    accepted: received, no path yet; active: a path is being followed; succeeded: the robot is
    within the goal tolerance; aborted: given up, ``reason`` says why (no path, ...)."""

    header: Header
    id: int  # Goal.id, >= 0
    x: float  # [m] ENU
    y: float  # [m] ENU
    yaw: float | None  # [rad] CCW from east, or None = any heading
    state: GoalState
    reason: str  # why aborted ("" otherwise)

    def _validate(self) -> None:
        _check(self.id >= 0, self, "id", f"must be >= 0, got {self.id}")

    @property
    def open(self) -> bool:
        """Whether the goal is still being pursued."""
        return self.state in ("accepted", "active")


@dataclass(frozen=True)
class SimOutcome(Message):
    """The world sim's verdict on the run, every step: the sim's own truth, not the stack's."""

    header: Header
    state: SimState  # paused (waiting for a goal), running, or how the run ended
    hit: str  # what the robot hit ("" unless collision)
    x: float  # [m] ENU, the robot's true position
    y: float  # [m] ENU
    distance_to_goal: float  # [m] straight line, >= 0
    progress: float  # share of the start-goal distance covered, 0..1
    reason: str = ""  # why the run is lost ("" unless lost)

    def _validate(self) -> None:
        _check(self.distance_to_goal >= 0.0, self, "distance_to_goal", "must be >= 0")
        _check(0.0 <= self.progress <= 1.0, self, "progress", f"must be 0..1, got {self.progress}")


@dataclass(frozen=True)
class ReplanRequest(Message):
    """Ask the global planner to plan again."""

    header: Header
    reason: str  # free text, for logs


@dataclass(frozen=True, eq=False)
class PlanResult(Message):
    """The outcome of one global planning request."""

    header: Header
    status: PlanStatus
    message: str  # human-readable detail ("" when ok)
    length: float  # [m] path length, >= 0 (0 unless ok)
    expanded: int  # nodes the search expanded, >= 0
    plan_ms: float  # [ms] planning time, >= 0
    key_points: F64Array = field(metadata=_array("float64", (-1, 2), MAX_PATH_POINTS))  # (k, 2) [m]
    goal_id: int = 0  # Goal.id planned for, >= 0

    def _validate(self) -> None:
        _check(self.goal_id >= 0, self, "goal_id", f"must be >= 0, got {self.goal_id}")
        _check(self.length >= 0.0, self, "length", f"must be >= 0, got {self.length}")
        _check(self.expanded >= 0, self, "expanded", f"must be >= 0, got {self.expanded}")
        _check(self.plan_ms >= 0.0, self, "plan_ms", f"must be >= 0, got {self.plan_ms}")


@dataclass(frozen=True, eq=False)
class Candidates(Message):
    """One local-planner cycle's rollouts, for viewers: every sampled (v, w) as a trajectory."""

    header: Header
    trajectories: F32Array = field(
        metadata=_array("float32", (-1, -1, 2), MAX_CANDIDATES)
    )  # (n, steps, 2) [m] ENU positions along each rollout
    scores: F32Array = field(
        metadata=_array("float32", (-1,), MAX_CANDIDATES)
    )  # (n,) [-] G (eq. 9) or G_new (eq. 10); 0 where not admissible
    admissible: U8Array = field(
        metadata=_array("uint8", (-1,), MAX_CANDIDATES)
    )  # (n,) 1 where the rollout is in V_r and clear of predicted movers
    best: int  # index of the chosen rollout, -1 when none was admissible

    def _validate(self) -> None:
        n = self.trajectories.shape[0]
        _check(self.scores.shape[0] == n, self, "scores", f"must have {n} rows")
        _check(self.admissible.shape[0] == n, self, "admissible", f"must have {n} rows")
        _check(-1 <= self.best < n, self, "best", f"must be -1..{n - 1}, got {self.best}")


@dataclass(frozen=True)
class LocalPlannerStatus(Message):
    """The local planner's state machine after a cycle that changed it (the state, the row of
    its transition table that led there, or a count)."""

    header: Header
    state: LocalState  # what the robot does: driving (the DWA's command), rotating (to face
    # the key point), evading (a mover), braking, recovering, or stuck (a replan is asked for)
    transition: str  # the name of the row that led there (e.g. "starts_recovery")
    recoveries: int  # recoveries in a row without progress toward the key point, >= 0
    refused: int  # commands the final clearance check replaced by braking so far, >= 0

    def _validate(self) -> None:
        for name in ("recoveries", "refused"):
            value = getattr(self, name)
            _check(value >= 0, self, name, f"must be >= 0, got {value}")


@dataclass(frozen=True)
class ServiceStatus(Message):
    """A service's heartbeat: who it is, where it runs and how it is doing."""

    header: Header
    name: str  # service name, non-empty
    pid: int  # OS process id, >= 0
    host: str  # host name
    state: ServiceState
    uptime: float  # [s] since the service started, >= 0
    dropped: int  # bad messages dropped so far, >= 0
    detail: str = ""  # what it waits for, or why it holds the robot (e.g. "waiting for: map")
    busy: float = 0.0  # [s] how long its loop has been in the work it is doing (0: idle), >= 0

    def _validate(self) -> None:
        _check(bool(self.name), self, "name", "must not be empty")
        _check(self.busy >= 0.0, self, "busy", f"must be >= 0, got {self.busy}")
        _check(self.pid >= 0, self, "pid", f"must be >= 0, got {self.pid}")
        _check(self.uptime >= 0.0, self, "uptime", f"must be >= 0, got {self.uptime}")
        _check(self.dropped >= 0, self, "dropped", f"must be >= 0, got {self.dropped}")


LinkState: TypeAlias = Literal["down", "up"]


@dataclass(frozen=True)
class VehicleStatus(Message):
    """The MAVLink bridge's view of the vehicle, and why it will not move (``preflight``)."""

    header: Header
    link: LinkState  # up: the vehicle's heartbeat is fresh
    link_age: float | None  # [s] since the vehicle's last heartbeat; None: none on this link
    connection: str  # the bridge's connection string (tcp:HOST:PORT, ...)
    mode: str  # the vehicle's mode by name (GUIDED, HOLD, ...), "" unknown
    armed: int  # 1 armed, 0 not (or unknown)
    gps_fix: int  # GPS_RAW_INT fix type (0-1 none, 2 2D, 3 3D, ...), -1 unknown
    battery_voltage: float | None  # [V] None: not reported
    battery_remaining: float | None  # [%] None: not reported
    commands_sent: int  # velocity targets sent to the vehicle, >= 0
    commands_refused: int  # commands the bridge refused (not finite), >= 0
    commands_suppressed: int  # command periods withheld (link down, not GUIDED, not armed)
    reconnects: int  # link drops since start, >= 0
    v: float  # [m/s] forward speed of the last target sent
    w: float  # [rad/s] CCW yaw rate of the last target sent
    preflight: str  # why the vehicle will not move, "; "-separated ("" nothing in the way)
    note: str = ""  # the newest event (a mode change by the pilot, a refused arming, ...)
    stage: str = ""  # the bridge's start-up: no_link, booting, mode, arming, operator,
    # driving (it commands the vehicle) or pilot (the pilot took it: hands off)

    def _validate(self) -> None:
        _check(self.armed in (0, 1), self, "armed", f"must be 0 or 1, got {self.armed}")
        for name in ("commands_sent", "commands_refused", "commands_suppressed", "reconnects"):
            value = getattr(self, name)
            _check(value >= 0, self, name, f"must be >= 0, got {value}")


MESSAGE_TYPES: tuple[type[Message], ...] = (
    Header,
    Pose2D,
    TrackedObstacle,
    PoseStamped,
    Twist,
    MapMsg,
    PathMsg,
    KeyPoint,
    Scan,
    TrackedObstacles,
    Goal,
    GoalStatus,
    SimOutcome,
    ReplanRequest,
    PlanResult,
    Candidates,
    LocalPlannerStatus,
    ServiceStatus,
    VehicleStatus,
)
"""Every wire type (parts included: each is encodable on its own)."""
