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
