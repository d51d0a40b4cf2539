"""Routes as polylines of key points [m]: what is left of one, when two are the same route,
and the global planner's commitment to the route it is on.

Replanning on every request lets the route flip: two routes of nearly equal cost swap as the
map changes by a cell, and the robot turns back and forth between them until time runs out.
The planner therefore commits (``Commitment``): a new route replaces the current one only
when the current one is blocked on the newest map, or the new one is shorter than what is
left of the current one by ``hysteresis`` (a share) and ``min_gain`` [m] both, or the robot
made less than ``min_progress`` [m] along the current one since the previous replan (a route
it cannot follow counts as blocked, map or no map). A route
abandoned because it was blocked is remembered for ``blocked_memory`` seconds: the point where
it was blocked stays an obstacle for the planner, so the route is not taken again as soon as
the obstacle leaves the scan (a mover that stopped and went, a door closed for a moment). A
route abandoned for want of progress has no such point, so the route itself is remembered for
``stall_memory`` seconds, and a later replan for want of progress does not return to it: with
two routes that both stall (a mover patrolling across each), a robot would try one, then the
other, then the first again, each time turning back, until the time runs out. It stays on the
route it is on instead; a route blocked on the map, or a clearly shorter one,
still replaces it.

"The same route": every point of one lies within ``same_route`` [m] of the other polyline
(checked both ways, on the part of the older route still ahead of the newer one's start).
A *route flip* is a replan that returns to a route abandoned earlier.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

Point = tuple[float, float]  # [m] ENU
Route = npt.NDArray[np.float64]  # (n, 2) key points [m], n >= 1


@dataclass(frozen=True)
class CommitmentConfig:
    """These defaults are the only defaults."""

    hysteresis: float = 0.15  # [-] a new route must be this share shorter than the current rest
    min_gain: float = 1.0  # [m] ... and at least this much shorter
    min_progress: float = 0.3  # [m] along the route between two replans, or it is not working
    same_route: float = 1.0  # [m] polylines this close everywhere are one route
    blocked_memory: float = 20.0  # [s] where a route was blocked stays an obstacle this long
    stall_memory: float = 60.0  # [s] a route left for want of progress is not taken again on it

    def __post_init__(self) -> None:
        for name in (
            "hysteresis",
            "min_gain",
            "min_progress",
            "same_route",
            "blocked_memory",
            "stall_memory",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"commitment.{name} must be a number >= 0, got {value!r}")
        if self.hysteresis >= 1.0:
            raise ValueError(f"commitment.hysteresis must be < 1, got {self.hysteresis!r}")


def length(route: Route) -> float:
    """[m] along the polyline."""
    if len(route) < 2:
        return 0.0
    return float(np.hypot(*np.diff(route, axis=0).T).sum())


def _project(route: Route, p: Point) -> tuple[int, Point, float]:
    """The segment index, the nearest point of the polyline to ``p`` and its distance [m]."""
    best = (0, (float(route[0, 0]), float(route[0, 1])), math.dist(p, route[0]))
    for i in range(len(route) - 1):
        ax, ay = route[i]
        dx, dy = route[i + 1, 0] - ax, route[i + 1, 1] - ay
        ll = dx * dx + dy * dy
        t = 0.0 if ll == 0.0 else min(1.0, max(0.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / ll))
        q = (float(ax + t * dx), float(ay + t * dy))
        d = math.dist(p, q)
        if d < best[2]:
            best = (i, q, d)
    return best


def rest_of(route: Route, pose: Point) -> Route:
    """What is left of ``route`` for a robot at ``pose``: from the robot, via its nearest point
    on the route, to the end."""
    if len(route) < 2:
        return np.array([pose, *route], dtype=np.float64)
    i, q, d = _project(route, pose)
    via = [q] if d > 1e-9 else []  # on the route: no zero-length first segment
    return np.array([pose, *via, *route[i + 1 :]], dtype=np.float64)


def samples(route: Route, step: float = 0.25) -> npt.NDArray[np.float64]:
    """Points along the polyline at most ``step`` [m] apart, its vertices included."""
    out = [route[:1]]
    for a, b in itertools.pairwise(route):
        n = max(1, math.ceil(math.dist(a, b) / step))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out)


def _distances(points: npt.NDArray[np.float64], route: Route) -> npt.NDArray[np.float64]:
    """[m] from each point to the polyline."""
    if len(route) == 1:
        out: npt.NDArray[np.float64] = np.hypot(*(points - route[0]).T)
        return out
    a, b = route[:-1], route[1:]
    d = b - a
    ll = (d * d).sum(axis=1)
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip((rel * d[None]).sum(axis=2) / np.where(ll > 0, ll, 1.0)[None], 0.0, 1.0)
    near = a[None] + t[..., None] * d[None]
    dist: npt.NDArray[np.float64] = np.hypot(*(points[:, None, :] - near).transpose(2, 0, 1))
    least: npt.NDArray[np.float64] = dist.min(axis=1)
    return least


def same_route(newer: Route, older: Route, tolerance: float) -> bool:
    """True when ``newer`` and what is left of ``older`` from ``newer``'s start keep within
    ``tolerance`` [m] of each other everywhere."""
    # From newer's start: both begin there, and what older left behind does not count.
    rest = rest_of(older, (float(newer[0, 0]), float(newer[0, 1])))
    return bool(
        _distances(samples(newer), rest).max() <= tolerance
        and _distances(samples(rest), newer).max() <= tolerance
    )


def count_flips(routes: Sequence[Route], tolerance: float) -> int:
    """Replans that returned to a route abandoned earlier: route i differs from route i-1 and
    is the same route as one that an earlier replan had left."""
    flips = 0
    abandoned: list[Route] = []
    for i in range(1, len(routes)):
        new, prev = routes[i], routes[i - 1]
        if same_route(new, prev, tolerance):
            continue
        if any(same_route(new, old, tolerance) for old in abandoned):
            flips += 1
        abandoned.append(prev)
    return flips


@dataclass(frozen=True)
class Decision:
    adopt: bool  # take the new route; False: keep the current one
    why: str  # for logs and the PlanResult message


@dataclass
class Commitment:
    """The route the robot is on, and where earlier routes were blocked (for one goal)."""

    config: CommitmentConfig = field(default_factory=CommitmentConfig)
    route: Route | None = None  # the route last given to the robot
    blocked: list[tuple[Point, float]] = field(default_factory=list)  # (where, until [s])
    flips: int = 0  # returns to an abandoned route (none should pass the hysteresis)
    _abandoned: list[Route] = field(default_factory=list)
    _stalled: list[tuple[Route, float]] = field(default_factory=list)  # (route, until [s])
    _last_rest: float = math.inf  # [m] left of the route at the previous decision

    def reset(self) -> None:
        """A new goal: nothing is committed or remembered."""
        self.route, self.blocked, self._abandoned, self._stalled = None, [], [], []
        self._last_rest = math.inf

    def remembered(self, now: float) -> list[Point]:
        """Where routes were blocked, still remembered at ``now`` [s]."""
        self.blocked = [(p, until) for p, until in self.blocked if until > now]
        return [p for p, _ in self.blocked]

    def decide(
        self, now: float, pose: Point, candidate: Route, blocked_at: Point | None
    ) -> Decision:
        """Whether ``candidate`` replaces the current route. ``blocked_at``: the first point
        where the current route's rest is blocked on the newest map (None: clear)."""
        if self.route is None:
            return Decision(True, "first route")
        rest = rest_of(self.route, pose)
        cur, new = length(rest), length(candidate)
        stalled = cur > self._last_rest - self.config.min_progress
        self._last_rest = cur
        if same_route(candidate, self.route, self.config.same_route):
            return Decision(True, "the same route")
        if blocked_at is not None:
            self.blocked.append((blocked_at, now + self.config.blocked_memory))
            x, y = blocked_at
            return Decision(True, f"current route blocked at {x:.1f},{y:.1f}")
        if stalled:
            # Asked again with no headway since the last replan: the route is not working
            # (a wedge the map does not show), whatever its length says; unless the new one
            # is a route that stalled too, not long ago.
            tol = self.config.same_route
            self._stalled = [(r, until) for r, until in self._stalled if until > now]
            if any(same_route(candidate, r, tol) for r, _ in self._stalled):
                return Decision(
                    False, f"kept the current route ({cur:.1f} m left): the new one stalled too"
                )
            self._stalled.append((self.route, now + self.config.stall_memory))
            return Decision(True, f"no progress along the current route ({cur:.1f} m left)")
        gain = cur - new
        if gain >= self.config.min_gain and new <= (1.0 - self.config.hysteresis) * cur:
            return Decision(True, f"new route {gain:.1f} m shorter than the rest ({cur:.1f} m)")
        return Decision(False, f"kept the current route ({cur:.1f} m left, new {new:.1f} m)")

    def commit(self, route: Route) -> None:
        """``route`` is now the robot's; count it as a flip if it returns to an abandoned one."""
        tol = self.config.same_route
        self._last_rest = length(route)
        if self.route is not None and not same_route(route, self.route, tol):
            if any(same_route(route, old, tol) for old in self._abandoned):
                self.flips += 1
            self._abandoned.append(self.route)
        self.route = route
