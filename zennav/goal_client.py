"""A client of a running stack: what it hears on the bus (:class:`Heard`) and the goal it
sends to the service that holds goals (:class:`GoalClient`).

`zennav status`, `zennav goal` and `zennav up` all listen with :func:`listen`; `goal` and `up`
send their goal through a :class:`GoalClient`, which sends it again when the holder does not
have it.
"""

from __future__ import annotations

import contextlib
import math
import random
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from common.bus import Bus
from common.messages import (
    Goal,
    GoalStatus,
    Header,
    KeyPoint,
    PlanResult,
    PoseStamped,
    ServiceStatus,
    SimOutcome,
)
from common.topics import Topics

GOAL_HOLDER = "keypoint_manager"  # takes Goal requests, publishes and serves goal_status
SERVED_TIMEOUT = 0.5  # [s] wall, for the holder's served goal status
STALE_POSE = 1.0  # [s] wall: no pose this long and the speed is not known
SPEED_WINDOW = 1.0  # [s] of pose stamps the speed is taken over


def new_goal_id() -> int:
    """A fresh goal id: random, 31 bits, never 0."""
    return random.SystemRandom().randrange(1, 2**31)


@dataclass(frozen=True)
class Deadline:
    """How late a service's heartbeat may be before the service counts as hung."""

    silent: float  # [s] no heartbeat this long: stopped or frozen
    stuck: float  # [s] its loop in one piece of work this long (once it has been ready)


@dataclass
class Heard:
    """What a client hears of a stack (callbacks on zenoh threads; guarded by lock)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    alive: set[str] = field(default_factory=set)  # the services whose token is present
    last_change: float = field(default_factory=time.monotonic)  # [s] the newest token change
    status: dict[str, ServiceStatus] = field(default_factory=dict)  # each service's newest
    status_at: dict[str, float] = field(default_factory=dict)  # [s] monotonic, its arrival
    ready_pid: dict[str, int] = field(default_factory=dict)  # the last pid heard ready
    goals: dict[int, GoalStatus] = field(default_factory=dict)  # newest status of each goal id
    newest_goal: GoalStatus | None = None  # the newest status heard, of any goal
    plans: dict[int, PlanResult] = field(default_factory=dict)  # newest of each goal id
    keypoint: KeyPoint | None = None
    outcome: SimOutcome | None = None
    poses: list[tuple[float, float, float]] = field(default_factory=list)  # (stamp, x, y)
    pose_at: float = -math.inf  # [s] monotonic, when the newest pose arrived

    def ready(
        self,
        services: tuple[str, ...],
        pids: Mapping[str, int | None],
        deadlines: Mapping[str, Deadline] | None = None,
    ) -> set[str]:
        """The services alive, ready and not hung by their ``deadlines`` (one named in
        ``pids``: that process's heartbeat: a restarted service is back when it says so, not
        when it was started)."""
        now = time.monotonic()
        with self.lock:
            out = set()
            for name in services:
                st = self.status.get(name)
                if name not in self.alive or st is None or st.state != "ready":
                    continue
                if name in pids and st.pid != pids[name]:
                    continue
                if deadlines is not None:
                    silent = now - self.status_at[name]
                    d = deadlines[name]
                    if silent > d.silent or silent + st.busy > d.stuck:
                        continue
                out.add(name)
            return out

    def hung(self, name: str, pid: int | None, deadline: Deadline) -> str | None:
        """Why ``name`` (process ``pid``, if given) is hung, or None: its heartbeat is over
        ``deadline.silent`` late (stopped or frozen), or, once it has been ready, its loop has
        been in one piece of work over ``deadline.stuck``. A service not heard yet is
        starting, not hung."""
        with self.lock:
            st = self.status.get(name)
            if st is None or (pid is not None and st.pid != pid):
                return None
            silent = time.monotonic() - self.status_at[name]
            was_ready = self.ready_pid.get(name) == st.pid
        if silent > deadline.silent:
            return f"no heartbeat for {silent:.1f} s"
        if was_ready and st.busy + silent > deadline.stuck:
            return f"stuck in its work for {st.busy + silent:.1f} s"
        return None

    def all_silent(self, longer_than: float) -> float | None:
        """[s] since the newest heartbeat of any service, when that is over ``longer_than``
        (every one silent at once: the listener is cut off from the bus, or they all are from
        it, and no single service can be judged hung); else None."""
        with self.lock:
            newest = max(self.status_at.values(), default=None)
        if newest is None:
            return None
        silent = time.monotonic() - newest
        return silent if silent > longer_than else None

    def speed(self) -> float | None:
        """[m/s] over the poses of the last ~second of their own stamps; None when no pose
        came for a second (a sim that stopped after the goal, a vehicle gone): not known."""
        with self.lock:
            poses = list(self.poses)
            fresh = time.monotonic() - self.pose_at <= STALE_POSE
        if not fresh:
            return None
        if len(poses) < 2 or poses[-1][0] - poses[0][0] <= 0:
            return 0.0
        (t0, x0, y0), (t1, x1, y1) = poses[0], poses[-1]
        return math.dist((x0, y0), (x1, y1)) / (t1 - t0)


def listen(bus: Bus, topics: Topics, heard: Heard) -> None:
    """Keep ``heard`` up to date from the stack's bus."""

    def on_alive(key: str, alive: bool) -> None:
        with contextlib.suppress(ValueError):
            name = topics.service_of(key)
            with heard.lock:
                (heard.alive.add if alive else heard.alive.discard)(name)
                heard.last_change = time.monotonic()

    def on_status(msg: ServiceStatus) -> None:
        with heard.lock:
            heard.status[msg.name] = msg
            heard.status_at[msg.name] = time.monotonic()
            if msg.state == "ready":
                heard.ready_pid[msg.name] = msg.pid

    def on_goal_status(msg: GoalStatus) -> None:
        with heard.lock:
            heard.goals[msg.id] = msg
            heard.newest_goal = msg

    def on_plan(msg: PlanResult) -> None:
        with heard.lock:
            heard.plans[msg.goal_id] = msg

    def on_keypoint(msg: KeyPoint) -> None:
        with heard.lock:
            heard.keypoint = msg

    def on_outcome(msg: SimOutcome) -> None:
        with heard.lock:
            heard.outcome = msg

    def on_pose(msg: PoseStamped) -> None:
        with heard.lock:
            ps = heard.poses
            if ps and msg.header.stamp < ps[-1][0]:
                ps.clear()  # the sender restarted
            ps.append((msg.header.stamp, msg.pose.x, msg.pose.y))
            heard.pose_at = time.monotonic()
            while len(ps) > 2 and ps[-1][0] - ps[0][0] > SPEED_WINDOW:
                ps.pop(0)

    bus.watch_alive(topics.alive_prefix, on_alive)
    bus.subscribe(topics.status_all, ServiceStatus, on_status)
    bus.subscribe(topics.goal_status, GoalStatus, on_goal_status)
    bus.subscribe(topics.plan_result, PlanResult, on_plan)
    bus.subscribe(topics.keypoint, KeyPoint, on_keypoint)
    bus.subscribe(topics.sim_outcome, SimOutcome, on_outcome)
    bus.subscribe(topics.pose, PoseStamped, on_pose)


@dataclass(frozen=True)
class Resent:
    """The goal went out again: why, and the id it had."""

    why: str  # what the holder did: "restarted" or "has not confirmed it"
    old_id: int


class GoalClient:
    """One goal at a time, sent to the goal holder and followed in ``heard``.

    The id rule: a goal keeps its id while the holder process it was sent to runs, and gets a
    new one when that process restarted. Sending the same id again is harmless to a holder
    that already has the goal (it ignores an open goal it holds, so a status lost on the way
    never starts the goal over). A holder that restarted has lost the goal, but the global
    planner still holds that id as the goal it planned for and would not plan it again: a new
    id makes it plan.
    """

    def __init__(
        self,
        bus: Bus,
        topics: Topics,
        heard: Heard,
        resend_after: float,  # [s] wall, no status of the goal this long: ask the holder
        stamp: Callable[[], float],  # [s] the Goal's header stamp, in the stack's time base
    ) -> None:
        self.bus = bus
        self.topics = topics
        self.heard = heard
        self.resend_after = resend_after
        self.stamp = stamp
        self.goal_id: int | None = None
        self.target: tuple[float, float, float | None] = (0.0, 0.0, None)  # [m, m, rad]
        self.sent_at = -math.inf  # [s] wall
        self.sent_stamp = 0.0  # [s] the newest Goal's stamp
        self.seq = 0
        self.holder: tuple[str, int] | None = None  # (host, pid) of the holder at the sending

    def send(self, x: float, y: float, yaw: float | None = None) -> int:
        """A new goal (world ENU [m], yaw [rad] or None: free), under a fresh id."""
        self.target = (x, y, yaw)
        self.goal_id = new_goal_id()
        self._publish()
        return self.goal_id

    def _publish(self) -> None:
        assert self.goal_id is not None
        x, y, yaw = self.target
        self.seq += 1
        self.sent_stamp = self.stamp()
        self.bus.publish(
            self.topics.goal, Goal(Header(self.sent_stamp, self.seq), x, y, yaw, self.goal_id)
        )
        self.sent_at = time.monotonic()
        self.holder = self._holder()

    def _holder(self) -> tuple[str, int] | None:
        with self.heard.lock:
            st = self.heard.status.get(GOAL_HOLDER)
        return (st.host, st.pid) if st is not None else None

    def status(self) -> GoalStatus | None:
        """The newest status of the goal (None: the holder has not confirmed it)."""
        if self.goal_id is None:
            return None
        with self.heard.lock:
            return self.heard.goals.get(self.goal_id)

    def replaced_by(self) -> GoalStatus | None:
        """Another goal the holder took after it confirmed ours, else None."""
        with self.heard.lock:
            newest = self.heard.newest_goal
        if self.status() is not None and newest is not None and newest.id != self.goal_id:
            return newest
        return None

    def adopt(self, other: GoalStatus) -> None:
        """Follow another client's goal from now on (it is the holder's). What this client
        sends a holder that restarted stays its own target."""
        self.goal_id = other.id

    def confirm(self) -> Resent | GoalStatus | None:
        """When the holder restarted since the sending, or has not confirmed the goal within
        ``resend_after``, ask it for the goal it holds: ours, nothing to do (None); another
        one that is open while ours was confirmed before, that one (ours was replaced);
        otherwise the goal is sent again, under the id rule (:class:`Resent`)."""
        if self.goal_id is None:
            return None
        instance = self._holder()
        restarted = self.holder is not None and instance != self.holder
        unheard = self.status() is None and time.monotonic() - self.sent_at >= self.resend_after
        if not (restarted or unheard):
            return None
        self.holder = instance
        served = self.bus.get(self.topics.goal_status, GoalStatus, timeout=SERVED_TIMEOUT)
        if served is not None:
            with self.heard.lock:
                self.heard.goals.setdefault(served.id, served)
                if served.id == self.goal_id:  # what was heard before it is older
                    self.heard.newest_goal = served
            if served.id == self.goal_id:
                return None
            if served.open and self.status() is not None:
                return served
        old = self.goal_id
        if restarted:
            self.goal_id = new_goal_id()
        self._publish()
        return Resent("restarted" if restarted else "has not confirmed it", old)
