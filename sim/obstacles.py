"""What the world holds beyond the planners' map: unknown static blocks and moving discs.

The paper's section 5.2 runs the fusion planner on a map with "one dynamic obstacle and two
static unknown obstacles". Unknown obstacles are cell-aligned rectangles rasterized onto the
known map to form the world's true grid; moving obstacles are discs whose motion is a pure
function of time, so a run is deterministic and any obstacle can be predicted exactly.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from common.grid import BoolGrid, OccupancyGrid

Vec2 = tuple[float, float]
FloatArray = npt.NDArray[np.float64]

# Label codes of ``label_grid``: what blocks a cell of the true grid.
FREE = 0
KNOWN = 1  # blocked in the planners' map (reported as "static")
UNKNOWN = 2  # blocked only by an UnknownObstacle


@dataclass(frozen=True)
class UnknownObstacle:
    """A rectangle of blocked cells that is in the world but not in the planners' map."""

    x: int  # [cell] column of the top-left cell
    y: int  # [cell] row of the top-left cell (row 0 is the map's top row)
    width: int  # [cells] columns covered, >= 1
    height: int  # [cells] rows covered, >= 1

    def __post_init__(self) -> None:
        for name in ("x", "y", "width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise TypeError(f"UnknownObstacle.{name} must be an int, got {value!r}")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"UnknownObstacle must cover at least one cell, got {self}")


def rasterize_unknown(grid: OccupancyGrid, unknown: Sequence[UnknownObstacle]) -> BoolGrid:
    """The cells the unknown obstacles cover, as a mask shaped like ``grid``.

    A rectangle reaching off the map is a scenario error (off-map cells are blocked already),
    so it raises rather than being clipped silently.
    """
    mask = np.zeros(grid.blocked.shape, dtype=np.bool_)
    for ob in unknown:
        if ob.x < 0 or ob.y < 0 or ob.x + ob.width > grid.width or ob.y + ob.height > grid.height:
            raise ValueError(
                f"{ob} does not fit the {grid.width}x{grid.height} map {grid.source!r}"
            )
        mask[ob.y : ob.y + ob.height, ob.x : ob.x + ob.width] = True
    return mask


def true_grid(known: OccupancyGrid, unknown: Sequence[UnknownObstacle]) -> OccupancyGrid:
    """The world's real obstacles: the known map's cells or'ed with the unknown rectangles."""
    return known.with_blocked(known.blocked | rasterize_unknown(known, unknown))


def label_grid(known: OccupancyGrid, unknown: Sequence[UnknownObstacle]) -> npt.NDArray[np.int8]:
    """Per cell: FREE, KNOWN or UNKNOWN. A cell blocked in both counts as KNOWN."""
    labels = np.where(rasterize_unknown(known, unknown), UNKNOWN, FREE).astype(np.int8)
    labels[known.blocked] = KNOWN
    return labels


def map_bounds(grid: OccupancyGrid, margin: float = 0.0) -> tuple[float, float, float, float]:
    """The map's outer edge ``(xmin, ymin, xmax, ymax)`` [m] in ENU, shrunk by ``margin`` [m].

    Pass a disc's radius as the margin to make a ConstantVelocityMotion turn back when the
    disc's edge, not its centre, reaches the map's edge.
    """
    ox, oy = grid.origin
    return (
        ox + margin,
        oy + margin,
        ox + grid.width * grid.resolution - margin,
        oy + grid.height * grid.resolution - margin,
    )


class Motion(Protocol):
    """A trajectory as a pure function of time: same t, same answer, no hidden state."""

    def position_velocity(self, t: float) -> tuple[Vec2, Vec2]:
        """((x, y) [m], (vx, vy) [m/s]) in ENU at time t [s]."""
        ...


@dataclass(frozen=True)
class WaypointMotion:
    """Constant speed along a polyline, ping-pong (there and back) or as a closed loop.

    At the instant it passes a waypoint the velocity is the one of the segment it enters
    (right-continuous), so at a ping-pong end it already points back.
    """

    waypoints: Sequence[Vec2]  # [m] ENU, at least one; starts at the first at t = 0
    speed: float  # [m/s] >= 0 along the path
    loop: bool = False  # True: last waypoint -> first -> ...; False: ping-pong
    # The unrolled path of one period, without zero-length segments.
    _points: FloatArray = field(init=False, repr=False, compare=False)
    _cum: list[float] = field(init=False, repr=False, compare=False)  # [m] arc length at points

    def __post_init__(self) -> None:
        wps = [(float(x), float(y)) for x, y in self.waypoints]
        if not wps:
            raise ValueError("WaypointMotion needs at least one waypoint")
        if not all(math.isfinite(c) for p in wps for c in p):
            raise ValueError(f"waypoints must be finite, got {wps}")
        if not (math.isfinite(self.speed) and self.speed >= 0.0):
            raise ValueError(f"speed must be >= 0 m/s, got {self.speed!r}")
        object.__setattr__(self, "waypoints", tuple(wps))
        path = [*wps, wps[0]] if self.loop else wps + wps[-2::-1]
        points = [path[0]]
        for p in path[1:]:
            if p != points[-1]:  # a repeated waypoint would be a zero-length segment
                points.append(p)
        cum = [0.0]
        for a, b in itertools.pairwise(points):
            cum.append(cum[-1] + math.hypot(b[0] - a[0], b[1] - a[1]))
        object.__setattr__(self, "_points", np.array(points, dtype=np.float64))
        object.__setattr__(self, "_cum", cum)

    @property
    def period(self) -> float:
        """[s] time of one full cycle; inf when it never moves."""
        total = self._cum[-1]
        return total / self.speed if total > 0.0 and self.speed > 0.0 else math.inf

    def position_velocity(self, t: float) -> tuple[Vec2, Vec2]:
        total = self._cum[-1]
        first = (float(self._points[0, 0]), float(self._points[0, 1]))
        if total == 0.0 or self.speed == 0.0:
            return first, (0.0, 0.0)
        s = (self.speed * t) % total  # [m] arc length into the current period
        if s >= total:  # float % can round up to the divisor for tiny negative arguments
            s = 0.0
        i = bisect.bisect_right(self._cum, s) - 1
        ax, ay = self._points[i]
        bx, by = self._points[i + 1]
        length = self._cum[i + 1] - self._cum[i]
        f = (s - self._cum[i]) / length
        pos = (float(ax + f * (bx - ax)), float(ay + f * (by - ay)))
        vel = (float((bx - ax) / length * self.speed), float((by - ay) / length * self.speed))
        return pos, vel


def _triangle(p0: float, v: float, lo: float, hi: float, t: float) -> tuple[float, float]:
    """Position and velocity on one axis of a point bouncing between lo and hi.

    Unfold the bounces: the free coordinate u = p0 - lo + v t folds into [0, L] with period 2L.
    The velocity is right-continuous: at a wall it already points away from it.
    """
    span = hi - lo
    m = (p0 - lo + v * t) % (2.0 * span)
    if m >= 2.0 * span:  # float % can round up to the divisor
        m = 0.0
    pos = lo + (m if m <= span else 2.0 * span - m)
    # Which half of the fold the point is in just after t, going the way u moves.
    outbound = m < span if v >= 0.0 else 0.0 < m <= span
    return pos, v if outbound else -v


@dataclass(frozen=True)
class ConstantVelocityMotion:
    """Straight-line motion that turns back at the bounds, like a ball on a billiard table.

    Reflection is a closed-form triangle wave in x and in y, so this stays a pure function of
    t. It ignores interior walls: the scenario author places it in a free corridor. The bounds
    limit the disc's centre; use ``map_bounds(grid, radius)`` to bounce off the map's edge.
    """

    start: Vec2  # [m] ENU position at t = 0, within the bounds
    velocity: Vec2  # [m/s] ENU velocity at t = 0
    bounds: tuple[float, float, float, float]  # [m] (xmin, ymin, xmax, ymax) for the centre

    def __post_init__(self) -> None:
        xmin, ymin, xmax, ymax = (float(b) for b in self.bounds)
        sx, sy = (float(c) for c in self.start)
        vx, vy = (float(c) for c in self.velocity)
        if not all(math.isfinite(c) for c in (xmin, ymin, xmax, ymax, sx, sy, vx, vy)):
            raise ValueError(f"ConstantVelocityMotion needs finite numbers, got {self}")
        if not (xmin < xmax and ymin < ymax):
            raise ValueError(f"bounds must have xmin < xmax and ymin < ymax, got {self.bounds}")
        if not (xmin <= sx <= xmax and ymin <= sy <= ymax):
            raise ValueError(f"start {self.start} lies outside the bounds {self.bounds}")
        object.__setattr__(self, "bounds", (xmin, ymin, xmax, ymax))
        object.__setattr__(self, "start", (sx, sy))
        object.__setattr__(self, "velocity", (vx, vy))

    def position_velocity(self, t: float) -> tuple[Vec2, Vec2]:
        xmin, ymin, xmax, ymax = self.bounds
        x, vx = _triangle(self.start[0], self.velocity[0], xmin, xmax, t)
        y, vy = _triangle(self.start[1], self.velocity[1], ymin, ymax, t)
        return (x, y), (vx, vy)


@dataclass(frozen=True)
class MovingObstacle:
    """A disc that moves along its motion; ``id`` names it in collisions and tracks."""

    id: int
    radius: float  # [m] > 0
    motion: Motion

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius) and self.radius > 0.0):
            raise ValueError(f"MovingObstacle {self.id}: radius must be > 0 m, got {self.radius}")

    def position_velocity(self, t: float) -> tuple[Vec2, Vec2]:
        """((x, y) [m], (vx, vy) [m/s]) of the centre at time t [s]."""
        return self.motion.position_velocity(t)


def discs_at(
    moving: Sequence[MovingObstacle],
    t: float,
    states: Sequence[tuple[Vec2, Vec2]] | None = None,
) -> FloatArray:
    """(k, 3) rows of (x [m], y [m], radius [m]) at time t: what the scanner casts against.
    ``states``: their (position, velocity) at t, if the caller has them already."""
    if states is None:
        states = [ob.position_velocity(t) for ob in moving]
    out = np.empty((len(moving), 3), dtype=np.float64)
    for i, (ob, ((x, y), _)) in enumerate(zip(moving, states, strict=True)):
        out[i] = (x, y, ob.radius)
    return out
