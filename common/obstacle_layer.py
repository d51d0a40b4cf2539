"""The map server's obstacle layer, pure: which scan hits the grid does not explain yet.

A hit lands on an obstacle's boundary, so the cell it belongs to is one of the (up to four)
cells touching it. If any of those is already blocked (or off the map), the hit is explained;
a beam that grazes a known corner must not mark the free cell beside it. Otherwise the hit's
cell is judged a hair beyond it along its beam, and that is the cell a new obstacle blocks.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from common.grid import OccupancyGrid


@numba.njit(cache=True, nogil=True)
def _kernel(
    points: npt.NDArray[np.float64],
    sx: float,
    sy: float,
    blocked: npt.NDArray[np.bool_],
    ox: float,
    oy: float,
    res: float,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    h, w = blocked.shape
    n = points.shape[0]
    new = np.zeros(n, dtype=np.bool_)
    cells = np.empty((n, 2), dtype=np.int64)
    eps = 1e-6 * res
    for i in range(n):
        px = points[i, 0]
        py = points[i, 1]
        explained = False
        for dx in (-eps, eps):
            for dy in (-eps, eps):
                cx = int(np.floor((px + dx - ox) / res))
                cy = h - 1 - int(np.floor((py + dy - oy) / res))
                if cx < 0 or cx >= w or cy < 0 or cy >= h or blocked[cy, cx]:
                    explained = True
        d = np.hypot(px - sx, py - sy)
        scale = 1e-3 * res / max(d, 1e-12)
        x = int(np.floor((px + (px - sx) * scale - ox) / res))
        y = h - 1 - int(np.floor((py + (py - sy) * scale - oy) / res))
        cells[i, 0] = x
        cells[i, 1] = y
        new[i] = not explained and 0 <= x < w and 0 <= y < h
    return new, cells


def unexplained_hits(
    points: npt.NDArray[np.float64],
    sensor_xy: tuple[float, float],
    blocked: npt.NDArray[np.bool_],
    grid: OccupancyGrid,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    """For (k, 2) world hit points [m] seen from ``sensor_xy`` [m]: which ones no blocked cell
    of ``blocked`` (shaped like ``grid``, placed by it) accounts for, and the (x, y) cell each
    lies in. Cells of new points are always on the map (a hit off it is explained)."""
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    ox, oy = grid.origin
    return _kernel(pts, float(sensor_xy[0]), float(sensor_xy[1]), blocked, ox, oy, grid.resolution)


@numba.njit(cache=True, nogil=True)
def _clear_kernel(
    sensed: npt.NDArray[np.bool_],
    known: npt.NDArray[np.bool_],
    sx: float,
    sy: float,
    ends: npt.NDArray[np.float64],
    hit: npt.NDArray[np.bool_],
    ox: float,
    oy: float,
    res: float,
) -> int:
    h, w = sensed.shape
    cleared = 0
    step = 0.25 * res
    for i in range(ends.shape[0]):
        dx = ends[i, 0] - sx
        dy = ends[i, 1] - sy
        length = np.hypot(dx, dy)
        # Stop short of a hit by a cell's half diagonal: the hit's own cell is never cleared.
        reach = length - 0.7072 * res if hit[i] else length
        if reach <= 0.0:
            continue
        ux = dx / length
        uy = dy / length
        s = 0.0
        while s <= reach:
            cx = int(np.floor((sx + ux * s - ox) / res))
            cy = h - 1 - int(np.floor((sy + uy * s - oy) / res))
            if 0 <= cx < w and 0 <= cy < h and sensed[cy, cx] and not known[cy, cx]:
                sensed[cy, cx] = False
                cleared += 1
            s += step
    return cleared


def clear_along_beams(
    sensed: npt.NDArray[np.bool_],
    known: npt.NDArray[np.bool_],
    sensor_xy: tuple[float, float],
    ends: npt.NDArray[np.float64],
    hit: npt.NDArray[np.bool_],
    grid: OccupancyGrid,
) -> int:
    """Clearing: free, in place, the sensed (not known) cells each beam passed through.

    ``ends`` are the (k, 2) world end points [m] of every beam, at its hit or at its range's
    end, ``hit`` says which ended on something. Cells of the known map are never cleared, and
    a beam clears nothing within half a cell diagonal of its hit, so a beam grazing an
    obstacle's corner cannot clear the obstacle. Returns how many cells were freed.
    """
    pts = np.ascontiguousarray(ends, dtype=np.float64).reshape(-1, 2)
    hits = np.ascontiguousarray(hit, dtype=np.bool_).reshape(-1)
    ox, oy = grid.origin
    return int(
        _clear_kernel(
            sensed,
            known,
            float(sensor_xy[0]),
            float(sensor_xy[1]),
            pts,
            hits,
            ox,
            oy,
            grid.resolution,
        )
    )
