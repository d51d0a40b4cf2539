"""The obstacle-distance rule, and cheap static clearance for the DWA: a distance field over
the known map, plus the scan.

The rule (:func:`obstacle_distance`): a cell's distance is its centre's distance to the nearest
blocked cell's centre less half a cell diagonal (the blocked cell's extent), never below 0:
a lower bound on the distance from the cell's centre to any blocked square. Off the map is
blocked. The inflation, the map generators and the field all measure with it; the field,
whose points lie anywhere in their cells, takes a further half diagonal off.

The known map's distance field is computed once (an exact Euclidean distance transform on a
fine raster). Each control cycle copies the window the rollouts can reach and stamps the
scan's points into it, so a rollout pose costs one array lookup however many obstacles there
are. Distances saturate at ``reach``: beyond it every pose counts as equally clear.

Field layout: ``values[row, col]`` with row growing with ENU y (north), unlike the map's
top-down rows, so lookups are ``row = (y - origin_y) / resolution``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt
from scipy import ndimage

from common.grid import BoolGrid, OccupancyGrid

FloatGrid = npt.NDArray[np.float32]
HALF_DIAGONAL = math.sqrt(2.0) / 2.0  # [cells] from a cell's centre to its corners


def _centre_distance(blocked: BoolGrid, ring: int) -> npt.NDArray[np.float64]:
    """[cells] Each cell centre's distance to the nearest blocked cell's centre, ``blocked``
    set in ``ring`` cells of blocked ground (the result covers the ring too)."""
    h, w = blocked.shape
    raster = np.ones((h + 2 * ring, w + 2 * ring), dtype=np.bool_)
    raster[ring : ring + h, ring : ring + w] = blocked
    return np.asarray(ndimage.distance_transform_edt(~raster), dtype=np.float64)


def obstacle_distance(blocked: BoolGrid, resolution: float) -> npt.NDArray[np.float64]:
    """[m] The rule for every cell of a grid of ``resolution`` [m/cell]: its centre's distance
    to the nearest blocked cell's centre less half a cell diagonal (>= 0; 0 on blocked
    cells). The map's edge counts as a ring of blocked cells."""
    centres = _centre_distance(blocked, 1)[1:-1, 1:-1]
    d: npt.NDArray[np.float64] = np.maximum((centres - HALF_DIAGONAL) * resolution, 0.0)
    d[blocked] = 0.0
    return d


def _point_distance(raster: BoolGrid, ring: int, fine: float) -> FloatGrid:
    """[m] The rule for any point of a cell, not only its centre: a further half diagonal less
    (the point's place in its cell). On ``raster``, cells ``fine`` [m] wide, set in ``ring``
    cells of blocked ground; in float32, as the field stores it."""
    dist = _centre_distance(raster, ring).astype(np.float32) * np.float32(fine)
    values = np.maximum(dist - np.float32(2.0 * HALF_DIAGONAL * fine), np.float32(0.0))
    return values.astype(np.float32, copy=False)


@dataclass(frozen=True)
class DistanceField:
    """Distance [m] from each fine cell to the nearest obstacle, never an overestimate."""

    values: FloatGrid  # (rows, cols), row 0 at the south edge
    origin: tuple[float, float]  # [m] ENU of the south-west corner of values[0, 0]
    resolution: float  # [m/cell]

    def at(self, x: float, y: float) -> float:
        """[m] the field at a world point (x, y) [m]; 0 (blocked) outside the window."""
        return lookup(self.values, self.origin[0], self.origin[1], self.resolution, x, y)

    def at_points(self, points: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """[m] the field at each of (n, 2) world points [m], as :meth:`at` gives it."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        return _lookup_points(self.values, self.origin[0], self.origin[1], self.resolution, pts)


def known_map_field(
    grid: OccupancyGrid, resolution: float = 0.05, margin: float = 2.0
) -> DistanceField:
    """The field of the known map on a raster ``resolution`` [m] fine, with ``margin`` [m] of
    blocked ground around it (off the map is blocked, as for the planners).

    The value at a fine cell is the rule for any point of it (:func:`_point_distance`: its
    centre's distance to the nearest blocked fine cell's centre less a fine cell's diagonal):
    a lower bound on the distance from any point of the cell to the nearest blocked square, so
    a rollout that looks clear is clear.
    """
    k = max(1, math.ceil(grid.resolution / resolution - 1e-9))
    fine = grid.resolution / k
    pad = math.ceil(margin / fine)
    blocked = np.repeat(np.repeat(grid.blocked[::-1], k, axis=0), k, axis=1)  # south row first
    values = _point_distance(blocked, pad, fine)
    origin = (grid.origin[0] - pad * fine, grid.origin[1] - pad * fine)
    return DistanceField(values, origin, fine)


def update_field(
    field: DistanceField,
    old: npt.NDArray[np.bool_],
    grid: OccupancyGrid,
    cap: float,
    margin: float = 2.0,
) -> DistanceField:
    """``field`` (``known_map_field`` of a grid whose cells were ``old``) for ``grid``, the
    same map with some cells changed, recomputed only around the changed cells.

    Exact up to ``cap`` [m]: wherever either field is at most ``cap`` it equals
    ``known_map_field(grid)``, and where it exceeds ``cap`` so does the full one. Near the
    changes values are capped at ``cap``. Every reader that only asks "is it at least r" for
    r <= cap (the local planner's window, capped at ``reach``; a disc sweep of ``radius``)
    sees no difference, and a map server's marks cost a small window instead of the map.
    ``margin`` must be known_map_field's.
    """
    fine = field.resolution
    k = max(1, math.ceil(grid.resolution / fine - 1e-9))
    pad = math.ceil(margin / fine)
    rows, cols = field.values.shape
    if old.shape != grid.blocked.shape or (rows, cols) != (
        grid.height * k + 2 * pad,
        grid.width * k + 2 * pad,
    ):
        return known_map_field(grid, fine, margin)
    ys, xs = np.nonzero(old != grid.blocked)
    if ys.size == 0:
        return field
    south = grid.height - 1 - ys  # field rows grow northward
    m = math.ceil((cap + 2.0 * fine) / fine) + 1  # fine cells: any obstacle that matters is in
    r0, r1 = pad + int(south.min()) * k - m, pad + (int(south.max()) + 1) * k + m
    c0, c1 = pad + int(xs.min()) * k - m, pad + (int(xs.max()) + 1) * k + m
    w0, w1 = max(0, r0 - m), min(rows, r1 + m)  # the window the distances are measured in
    v0, v1 = max(0, c0 - m), min(cols, c1 + m)
    if (w1 - w0) * (v1 - v0) > rows * cols // 2:
        return known_map_field(grid, fine, margin)
    raster = np.ones((w1 - w0, v1 - v0), dtype=np.bool_)  # off the map: blocked
    gr0, gr1 = max(w0, pad), min(w1, pad + grid.height * k)  # the map's part of the window
    gc0, gc1 = max(v0, pad), min(v1, pad + grid.width * k)
    if gr0 < gr1 and gc0 < gc1:
        fine_rows = (np.arange(gr0, gr1) - pad) // k  # south-first coarse rows
        fine_cols = (np.arange(gc0, gc1) - pad) // k
        south_first = grid.blocked[::-1]
        raster[gr0 - w0 : gr1 - w0, gc0 - v0 : gc1 - v0] = south_first[np.ix_(fine_rows, fine_cols)]
    values = _point_distance(raster, 0, fine)
    out = field.values.copy()
    i0, i1, j0, j1 = max(0, r0), min(rows, r1), max(0, c0), min(cols, c1)
    out[i0:i1, j0:j1] = np.minimum(
        values[i0 - w0 : i1 - w0, j0 - v0 : j1 - v0], np.float32(cap)
    ).astype(np.float32)
    return DistanceField(out, field.origin, fine)


@numba.njit(cache=True, nogil=True)
def _window_with_points(
    values: FloatGrid,
    r0: int,
    c0: int,
    rows: int,
    cols: int,
    res: float,
    ox: float,
    oy: float,
    points: npt.NDArray[np.float64],
    reach: float,
) -> tuple[FloatGrid, int]:
    out = np.zeros((rows, cols), dtype=np.float32)  # outside the known field: blocked
    vr, vc = values.shape
    for r in range(rows):
        sr = r0 + r
        if sr < 0 or sr >= vr:
            continue
        for c in range(cols):
            sc = c0 + c
            if 0 <= sc < vc:
                out[r, c] = min(values[sr, sc], reach)
            else:
                out[r, c] = 0.0
    stamped = 0
    n = math.ceil(reach / res) + 1
    for i in range(points.shape[0]):
        px = points[i, 0]
        py = points[i, 1]
        pr = math.floor((py - oy) / res)
        pc = math.floor((px - ox) / res)
        if pr < -n or pc < -n or pr >= rows + n or pc >= cols + n:
            continue
        if 0 <= pr < rows and 0 <= pc < cols and out[pr, pc] <= res:
            continue  # already an obstacle there (a known wall): nothing to add
        stamped += 1
        for r in range(max(0, pr - n), min(rows, pr + n + 1)):
            cy = oy + (r + 0.5) * res
            for c in range(max(0, pc - n), min(cols, pc + n + 1)):
                cx = ox + (c + 0.5) * res
                # Point obstacles: the cell centre's distance less half a cell diagonal.
                d = math.sqrt((cx - px) ** 2 + (cy - py) ** 2) - 0.7072 * res
                if d < out[r, c]:
                    out[r, c] = max(d, 0.0)
    return out, stamped


def local_field(
    known: DistanceField,
    center: tuple[float, float],
    half_size: float,
    points: npt.NDArray[np.float64],
    reach: float,
) -> tuple[DistanceField, int]:
    """The window of ``known`` within ``half_size`` [m] of ``center``, capped at ``reach`` [m],
    with the (k, 2) world ``points`` [m] stamped in. Returns the field and how many points were
    new obstacles (not on a known wall)."""
    res = known.resolution
    c0 = math.floor((center[0] - half_size - known.origin[0]) / res)
    r0 = math.floor((center[1] - half_size - known.origin[1]) / res)
    size = math.ceil(2 * half_size / res) + 1
    ox = known.origin[0] + c0 * res
    oy = known.origin[1] + r0 * res
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    values, stamped = _window_with_points(
        known.values, r0, c0, size, size, res, ox, oy, pts, float(reach)
    )
    return DistanceField(values, (ox, oy), res), int(stamped)


@numba.njit(cache=True, nogil=True, inline="always")
def lookup(values: FloatGrid, ox: float, oy: float, res: float, x: float, y: float) -> float:
    """The field at a world point [m]; 0 (blocked) outside the window."""
    r = math.floor((y - oy) / res)
    c = math.floor((x - ox) / res)
    if r < 0 or c < 0 or r >= values.shape[0] or c >= values.shape[1]:
        return 0.0
    return float(values[r, c])


@numba.njit(cache=True, nogil=True)
def _lookup_points(
    values: FloatGrid, ox: float, oy: float, res: float, points: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    out = np.empty(points.shape[0])
    for i in range(points.shape[0]):
        out[i] = lookup(values, ox, oy, res, points[i, 0], points[i, 1])
    return out


def segment_clear(
    field: DistanceField, a: tuple[float, float], b: tuple[float, float], radius: float
) -> bool:
    """True when a disc of ``radius`` [m] sweeping the segment a-b [m] stays clear of the
    field's obstacles (sampled every half fine cell; the field is a lower bound)."""
    return bool(
        _segment_clear(
            field.values, field.origin[0], field.origin[1], field.resolution, *a, *b, radius
        )
    )


@numba.njit(cache=True, nogil=True)
def _segment_clear(
    values: FloatGrid,
    ox: float,
    oy: float,
    res: float,
    ax: float,
    ay: float,
    bx: float,
    by: float,
    radius: float,
) -> bool:
    n = max(1, math.ceil(math.hypot(bx - ax, by - ay) / (0.5 * res)))
    for i in range(n + 1):
        f = i / n
        if lookup(values, ox, oy, res, ax + f * (bx - ax), ay + f * (by - ay)) < radius:
            return False
    return True
