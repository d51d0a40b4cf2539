"""The robot's senses: a planar range scanner and a ground-truth tracker of moving obstacles.

The scanner measures ranges; the scan as the stack sees it is :class:`common.messages.Scan`,
which world_sim builds from those ranges and the scanner's beam layout (``angle_min``,
``angle_increment``, ``max_range``). The tracker reports :class:`common.messages.TrackedObstacle`,
the one type of a tracked mover that the sim, the bus and the planners share.

The scanner sits at the robot's centre. Each beam is cast exactly: against the grid's squares
by a grid traversal (Amanatides & Woo, 1987) that visits every cell the ray crosses, and
analytically against each moving disc; the beam's range is the nearer of the two. Squares are
closed: a ray that touches a blocked square, even at a corner, hits it. Off-map is blocked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from common.grid import BoolGrid, OccupancyGrid
from common.messages import TrackedObstacle
from sim.obstacles import FloatArray, MovingObstacle

_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, nogil=True, inline="always")
def _is_blocked(blocked: BoolGrid, col: int, up: int) -> bool:
    """Cell at column ``col`` and row ``up`` counted from the *bottom*; off-map is blocked."""
    h, w = blocked.shape
    return not (0 <= col < w and 0 <= up < h) or blocked[h - 1 - up, col]


@numba.njit(cache=True, nogil=True)
def _cast_grid(
    blocked: BoolGrid,
    res: float,
    ox: float,
    oy: float,
    px: float,
    py: float,
    dx: float,
    dy: float,
    max_range: float,
) -> float:
    """Distance [m] along the unit ray (dx, dy) from (px, py) to the first blocked square.

    Rows are counted from the bottom here so that +y in the world is +1 in the row index.
    Each crossing time is computed from its boundary's index, not accumulated, so a wall at a
    round distance along an axis reads back exactly.
    """
    h, w = blocked.shape
    col = math.floor((px - ox) / res)
    up = math.floor((py - oy) / res)
    if _is_blocked(blocked, col, up):
        return 0.0
    sx = 1 if dx > 0.0 else (-1 if dx < 0.0 else 0)
    sy = 1 if dy > 0.0 else (-1 if dy < 0.0 else 0)
    # Multiplying by the inverse is 3x faster than dividing, and exact for axis-aligned beams.
    ix = 1.0 / dx if sx != 0 else 0.0
    iy = 1.0 / dy if sy != 0 else 0.0
    fx = 1 if sx > 0 else 0  # the next boundary is the cell's far side in the ray's direction
    fy = 1 if sy > 0 else 0
    tx = (ox + (col + fx) * res - px) * ix if sx != 0 else math.inf
    ty = (oy + (up + fy) * res - py) * iy if sy != 0 else math.inf
    while True:
        if tx < ty:
            if tx >= max_range:
                return max_range
            col += sx
            if not 0 <= col < w or blocked[h - 1 - up, col]:
                return tx
            tx = (ox + (col + fx) * res - px) * ix
        elif ty < tx:
            if ty >= max_range:
                return max_range
            up += sy
            if not 0 <= up < h or blocked[h - 1 - up, col]:
                return ty
            ty = (oy + (up + fy) * res - py) * iy
        else:
            # Through a corner exactly: the ray touches both side squares, so either blocks.
            if tx >= max_range:
                return max_range
            if (
                _is_blocked(blocked, col + sx, up)
                or _is_blocked(blocked, col, up + sy)
                or _is_blocked(blocked, col + sx, up + sy)
            ):
                return tx
            col += sx
            up += sy
            tx = (ox + (col + fx) * res - px) * ix
            ty = (oy + (up + fy) * res - py) * iy


@numba.njit(cache=True, nogil=True, inline="always")
def _cast_disc(px: float, py: float, dx: float, dy: float, cx: float, cy: float, r: float) -> float:
    """Distance [m] along the unit ray to the disc's edge; 0 from inside; inf when it misses."""
    fx = px - cx
    fy = py - cy
    c = fx * fx + fy * fy - r * r
    if c <= 0.0:
        return 0.0
    b = fx * dx + fy * dy
    if b >= 0.0:  # the centre is behind the ray's origin and the origin is outside
        return math.inf
    disc = b * b - c
    if disc < 0.0:
        return math.inf
    return -b - math.sqrt(disc)


@numba.njit(cache=True, nogil=True)
def _scan(
    blocked: BoolGrid,
    res: float,
    ox: float,
    oy: float,
    px: float,
    py: float,
    yaw: float,
    angles: FloatArray,
    max_range: float,
    discs: FloatArray,
    out: FloatArray,
) -> None:
    for i in range(angles.shape[0]):
        a = yaw + angles[i]
        dx = math.cos(a)
        dy = math.sin(a)
        r = _cast_grid(blocked, res, ox, oy, px, py, dx, dy, max_range)
        for j in range(discs.shape[0]):
            rd = _cast_disc(px, py, dx, dy, discs[j, 0], discs[j, 1], discs[j, 2])
            if rd < r:
                r = rd
        out[i] = r


def beam_angles(beams: int, fov: float) -> FloatArray:
    """Body-frame beam angles [rad], ascending.

    A full circle has ``beams`` equal gaps with no duplicate at +-pi: angles fov*k/beams for
    integer k in (-beams/2, beams/2], so forward (k = 0) and the quarter turns are exact. A
    narrower fov spans [-fov/2, fov/2] inclusive, with a single beam pointing forward.
    """
    if beams == 1:
        return np.zeros(1)
    if fov >= _TWO_PI - 1e-12:
        k = np.arange(beams) - (beams - 1) // 2
        return _TWO_PI * (k / beams)
    return -fov / 2.0 + fov * (np.arange(beams) / (beams - 1))


class RangeScanner:
    """A planar scanner at the robot's centre; exact ranges, optional seeded Gaussian noise."""

    def __init__(
        self,
        beams: int = 180,
        max_range: float = 6.0,  # [m]
        fov: float = _TWO_PI,  # [rad] total field of view, centred on forward
        noise_std: float = 0.0,  # [m] std-dev of Gaussian range noise on hits; 0 = exact
        seed: int = 0,  # seeds the noise so a run repeats
    ) -> None:
        if beams < 1:
            raise ValueError(f"beams must be >= 1, got {beams}")
        if not (math.isfinite(max_range) and max_range > 0.0):
            raise ValueError(f"max_range must be > 0 m, got {max_range}")
        if not (0.0 < fov <= _TWO_PI + 1e-12):
            raise ValueError(f"fov must be in (0, 2*pi] rad, got {fov}")
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f"noise_std must be >= 0 m, got {noise_std}")
        self.beams = int(beams)
        self.max_range = float(max_range)  # [m]
        self.fov = float(fov)  # [rad]
        self.noise_std = float(noise_std)  # [m]
        angles = beam_angles(self.beams, self.fov)
        angles.setflags(write=False)
        self.angles: FloatArray = angles  # [rad] body frame, ascending, evenly spaced
        self.angle_min = float(angles[0])  # [rad] first beam, CCW from forward
        # [rad] between beams (0 with one beam)
        self.angle_increment = float(angles[1] - angles[0]) if self.beams > 1 else 0.0
        self._rng = np.random.default_rng(seed)
        self._no_discs = np.empty((0, 3), dtype=np.float64)

    def scan(
        self,
        true_grid: OccupancyGrid,
        robot_xy: tuple[float, float],
        robot_yaw: float,
        moving_discs: FloatArray | Sequence[tuple[float, float, float]] = (),
    ) -> FloatArray:
        """The (beams,) ranges [m] of a sweep from ``robot_xy`` [m] heading ``robot_yaw`` [rad]
        against the grid's squares and the discs, given as rows of (x [m], y [m], radius [m]).
        Beam i points at ``angles[i]``; a beam with no hit reads ``max_range``."""
        discs = (
            np.ascontiguousarray(moving_discs, dtype=np.float64).reshape(-1, 3)
            if len(moving_discs)
            else self._no_discs
        )
        px, py = float(robot_xy[0]), float(robot_xy[1])
        yaw = float(robot_yaw)
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(yaw)):
            raise ValueError(f"scanner pose must be finite, got {robot_xy}, {robot_yaw}")
        ranges = np.empty(self.beams, dtype=np.float64)
        ox, oy = true_grid.origin
        _scan(
            true_grid.blocked,
            true_grid.resolution,
            ox,
            oy,
            px,
            py,
            yaw,
            self.angles,
            self.max_range,
            discs,
            ranges,
        )
        if self.noise_std > 0.0:
            hit = ranges < self.max_range
            noisy = ranges[hit] + self._rng.normal(0.0, self.noise_std, int(hit.sum()))
            # Keep a hit a hit: never at or past max_range, never negative.
            ranges[hit] = np.clip(noisy, 0.0, np.nextafter(self.max_range, 0.0))
        return ranges


class Tracker:
    """Reports the true position and velocity of every moving obstacle whose centre lies within
    ``max_range`` of the robot. There is no occlusion: an obstacle behind a wall is still
    tracked, as if a perfect external tracker (or a team of sensors) watched it."""

    def __init__(self, max_range: float = 6.0) -> None:  # [m]
        if not (math.isfinite(max_range) and max_range > 0.0):
            raise ValueError(f"max_range must be > 0 m, got {max_range}")
        self.max_range = float(max_range)  # [m]

    def track(
        self,
        robot_xy: tuple[float, float],
        moving: Sequence[MovingObstacle],
        t: float,
        states: Sequence[tuple[tuple[float, float], tuple[float, float]]] | None = None,
    ) -> list[TrackedObstacle]:
        """The obstacles in range at time t [s], in the order given; the range is inclusive.
        ``states``: their (position, velocity) at t, if the caller has them already."""
        out = []
        r2 = self.max_range * self.max_range
        if states is None:
            states = [ob.position_velocity(t) for ob in moving]
        for ob, ((x, y), (vx, vy)) in zip(moving, states, strict=True):
            ddx = x - robot_xy[0]
            ddy = y - robot_xy[1]
            if ddx * ddx + ddy * ddy <= r2:
                out.append(TrackedObstacle(ob.id, x, y, vx, vy, ob.radius))
        return out
