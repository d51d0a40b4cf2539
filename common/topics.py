"""Every key expression on the bus, in one place, under the robot's namespace ``zennav/<robot>``.

:data:`REGISTRY` is the topic registry as data: for each topic its name, the key below the
namespace, the message type and how it is delivered. The bus takes each key's delivery from
it, and ``zennav topics`` (and the recorder and viewers) list it. Liveliness tokens live at
``alive/<service>``; ``status/<service>`` carries each service's ServiceStatus.

Delivery: ``reliable`` (never dropped: the publisher waits under congestion) for what must
arrive once (map, goal, path, plan results); ``droppable`` (express, dropped under congestion)
for state that the next message replaces (pose, scan, commands), where a late sample is worse
than a lost one.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeAlias, TypeVar

from common import messages as m

Delivery: TypeAlias = Literal["reliable", "droppable"]
M = TypeVar("M", bound=m.Message)

NAMESPACE = "zennav"
NAME_PATTERN = r"[A-Za-z0-9_-]+"  # one key-expression chunk with no wildcard or special character


class TopicError(ValueError):
    """A robot or service name cannot be part of a key expression."""


class TopicTypeError(TypeError):
    """A message type that is not the one its topic carries."""


class Key(str, Generic[M]):
    """A topic's key expression that carries the topic's message type: the bus refuses to
    subscribe, get or publish another type on it (and mypy sees the type: ``Key[Scan]``)."""

    msg_type: type[M]

    def __new__(cls, key: str, msg_type: type[M]) -> Key[M]:
        return super().__new__(cls, key)

    def __init__(self, key: str, msg_type: type[M]) -> None:
        self.msg_type = msg_type

    def check(self, cls: type[Any]) -> None:
        """TopicTypeError unless ``cls`` is this topic's message type."""
        if cls is not self.msg_type:
            raise TopicTypeError(
                f"{self} carries {self.msg_type.__name__}, not {getattr(cls, '__name__', cls)}"
            )


def check_name(kind: str, name: str) -> str:
    """``name`` if it is a safe key-expression chunk ([A-Za-z0-9_-]+), else a TopicError."""
    if not isinstance(name, str) or re.fullmatch(NAME_PATTERN, name) is None:
        raise TopicError(f"{kind} name must match {NAME_PATTERN}, got {name!r}")
    return name


@dataclass(frozen=True)
class TopicSpec:
    """One topic: its name, its key below ``zennav/<robot>/``, its type and its delivery."""

    name: str  # also the attribute of Topics and the recorder's channel name
    suffix: str  # key below the namespace; "*" stands for a service name
    type: type[m.Message]
    delivery: Delivery
    served: bool  # also answered to get() (late joiners ask for the newest value)
    doc: str


REGISTRY: tuple[TopicSpec, ...] = (
    TopicSpec("map", "map", m.MapMsg, "reliable", True, "known map plus sensed obstacles"),
    TopicSpec("pose", "pose", m.PoseStamped, "droppable", False, "the robot's pose, map frame"),
    TopicSpec("odom", "odom", m.Twist, "droppable", False, "measured body velocity (FLU)"),
    TopicSpec("cmd_vel", "cmd_vel", m.Twist, "droppable", False, "velocity command (FLU)"),
    TopicSpec("scan", "scan", m.Scan, "droppable", False, "planar range scan (FLU)"),
    TopicSpec("obstacles", "obstacles", m.TrackedObstacles, "droppable", False, "tracked movers"),
    TopicSpec("goal", "goal", m.Goal, "reliable", False, "goal requests"),
    TopicSpec(
        "goal_status", "goal_status", m.GoalStatus, "reliable", True, "the active goal's state"
    ),
    TopicSpec("replan", "replan", m.ReplanRequest, "reliable", False, "asks for a new path"),
    TopicSpec("path", "path", m.PathMsg, "reliable", False, "global path and key points"),
    TopicSpec("keypoint", "keypoint", m.KeyPoint, "droppable", False, "the key point ahead"),
    TopicSpec("plan_result", "plan_result", m.PlanResult, "reliable", False, "planning outcome"),
    TopicSpec(
        "candidates", "candidates", m.Candidates, "droppable", False, "DWA rollouts, for viewers"
    ),
    TopicSpec("clock", "clock", m.Header, "droppable", False, "sim time (time_base: sim)"),
    TopicSpec(
        "sim_outcome", "sim_outcome", m.SimOutcome, "reliable", False, "the world sim's verdict"
    ),
    TopicSpec(
        "local_status",
        "local_status",
        m.LocalPlannerStatus,
        "reliable",
        True,
        "the local planner's state machine",
    ),
    TopicSpec("status", "status/*", m.ServiceStatus, "reliable", False, "service heartbeats"),
    TopicSpec("vehicle", "vehicle", m.VehicleStatus, "reliable", True, "the bridge's vehicle"),
)
"""Every topic of a robot."""

_BY_NAME = {t.name: t for t in REGISTRY}


def topic(name: str) -> TopicSpec:
    """The registry entry called ``name``; KeyError for an unknown one."""
    return _BY_NAME[name]


class _Key(Generic[M]):
    """``Topics.<name>``: the key of the registry's topic ``name`` (the attribute's name), with
    its message type (stated here too, for mypy; it must be the registry's)."""

    def __init__(self, msg_type: type[M]) -> None:
        self.msg_type = msg_type

    def __set_name__(self, owner: type, name: str) -> None:
        spec = topic(name)  # a name the registry lacks fails at import, not at first use
        if spec.type is not self.msg_type:
            raise TopicTypeError(f"Topics.{name}: the registry says {spec.type.__name__}")
        self.name = name

    def __get__(self, obj: Topics | None, owner: type | None = None) -> Key[M]:
        if obj is None:
            raise AttributeError(f"Topics.{self.name} is a key of a Topics instance")
        return Key(f"{obj.root}/{topic(self.name).suffix}", self.msg_type)


@dataclass(frozen=True)
class Topics:
    """The key expressions of one robot."""

    robot: str = "robot0"

    def __post_init__(self) -> None:
        check_name("robot", self.robot)

    @property
    def root(self) -> str:
        """``zennav/<robot>``: every key of this robot is below it."""
        return f"{NAMESPACE}/{self.robot}"

    @property
    def everything(self) -> str:
        """A key expression matching every key of this robot (for recorders and debugging)."""
        return f"{self.root}/**"

    # Each topic's key, from the registry (one place for the suffixes).
    map = _Key(m.MapMsg)
    pose = _Key(m.PoseStamped)
    cmd_vel = _Key(m.Twist)
    scan = _Key(m.Scan)
    obstacles = _Key(m.TrackedObstacles)
    goal = _Key(m.Goal)
    replan = _Key(m.ReplanRequest)
    path = _Key(m.PathMsg)
    keypoint = _Key(m.KeyPoint)
    plan_result = _Key(m.PlanResult)
    candidates = _Key(m.Candidates)
    odom = _Key(m.Twist)
    sim_outcome = _Key(m.SimOutcome)
    goal_status = _Key(m.GoalStatus)
    clock = _Key(m.Header)
    vehicle = _Key(m.VehicleStatus)
    local_status = _Key(m.LocalPlannerStatus)

    def status(self, service: str) -> Key[m.ServiceStatus]:
        """``zennav/<robot>/status/<service>``: that service's ServiceStatus."""
        return Key(f"{self.root}/status/{check_name('service', service)}", m.ServiceStatus)

    @property
    def status_all(self) -> Key[m.ServiceStatus]:
        """A key expression matching every service's status."""
        return Key(f"{self.root}/status/*", m.ServiceStatus)

    def alive(self, service: str) -> str:
        """``zennav/<robot>/alive/<service>``: that service's liveliness token."""
        return f"{self.alive_prefix}/{check_name('service', service)}"

    @property
    def alive_prefix(self) -> str:
        """The prefix of every liveliness token (``Bus.alive(prefix)`` lists them)."""
        return f"{self.root}/alive"

    def key(self, name: str) -> Key[m.Message]:
        """The key of the registry's topic ``name`` (``status`` gives the wildcard key)."""
        spec = topic(name)
        return Key(f"{self.root}/{spec.suffix}", spec.type)

    def spec_of(self, key: str) -> TopicSpec | None:
        """The registry entry whose key is ``key`` (a status key matches ``status``)."""
        head = f"{self.root}/"
        if not key.startswith(head):
            return None
        rest = key[len(head) :]
        for t in REGISTRY:
            if t.suffix == rest or (
                t.suffix.endswith("/*")
                and rest.startswith(t.suffix[:-1])
                and "/" not in rest[len(t.suffix) - 1 :]
            ):
                return t
        return None

    def service_of(self, alive_key: str) -> str:
        """The service name in a liveliness key of this robot; TopicError for another key."""
        head = f"{self.alive_prefix}/"
        if not alive_key.startswith(head):
            raise TopicError(f"{alive_key!r} is not a liveliness key under {self.alive_prefix}")
        return check_name("service", alive_key[len(head) :])
