"""The point a car steers for: a carrot a fixed distance along its planned route.

The paper's DWA heads for the current key point. A car cannot turn onto a point inside its
turning circles, so a key point it comes at too tightly (after a late turn, a lagging
vehicle) it circles instead of reaching. A point at least two turning radii ahead is never
inside them, and on the global planner's car route (arcs it can turn) the carrot runs round
each bend ahead of the car, as pure pursuit's does.

The robot's place on the route is searched from where it was last (never more than
``search`` metres on, and never back), so a route that passes near itself is not skipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Aim:
    """Where to steer, and how much of the route is left from the robot's place on it."""

    x: float  # [m]
    y: float  # [m]
    remaining: float  # [m] along the route from the robot's place to its end


@dataclass
class Carrot:
    """Follows one route; :meth:`reset` with each new one."""

    route: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))  # (n, 2) [m]
    search: float = 3.0  # [m] how far on the robot's place may have moved between calls
    _index: int = field(default=0, init=False)
    _along: FloatArray = field(default_factory=lambda: np.zeros(0), init=False)  # [m] arc length

    def __post_init__(self) -> None:
        self.reset(self.route)

    def reset(self, route: FloatArray) -> None:
        self.route = np.asarray(route, dtype=np.float64).reshape(-1, 2)
        steps = np.hypot(*np.diff(self.route, axis=0).T) if len(self.route) > 1 else np.zeros(0)
        self._along = np.concatenate(([0.0], np.cumsum(steps)))
        self._index = 0

    def target(self, x: float, y: float, lookahead: float) -> Aim | None:
        """The route's point ``lookahead`` [m] on from the robot's place at (x, y) [m], the
        route's end when that is nearer, or None without a route."""
        n = len(self.route)
        if n == 0:
            return None
        reach = self._along[self._index] + self.search
        hi = int(np.searchsorted(self._along, reach, side="right"))
        window = self.route[self._index : max(hi, self._index + 1)]
        d = np.hypot(window[:, 0] - x, window[:, 1] - y)
        self._index += int(np.argmin(d))
        here = self._along[self._index]
        remaining = float(self._along[-1] - here)
        goal = here + lookahead
        j = int(np.searchsorted(self._along, goal))
        if j >= n:
            return Aim(float(self.route[-1, 0]), float(self.route[-1, 1]), remaining)
        # Between poses j-1 and j, at the exact distance.
        a, b = self.route[j - 1], self.route[j]
        span = self._along[j] - self._along[j - 1]
        f = (goal - self._along[j - 1]) / span if span > 0 else 1.0
        return Aim(float(a[0] + f * (b[0] - a[0])), float(a[1] + f * (b[1] - a[1])), remaining)

    @property
    def index(self) -> int:
        """The route pose the robot was last placed at."""
        return self._index
