"""Distances from points to segments and polylines in the plane (ENU metres)."""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]


def segment_distance(p: F64, a: tuple[float, float], b: tuple[float, float]) -> F64:
    """Distance [m] from each of the (k, 2) points ``p`` to segment a-b."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    ll = dx * dx + dy * dy
    px, py = p[:, 0] - ax, p[:, 1] - ay
    t = np.clip((px * dx + py * dy) / ll, 0.0, 1.0) if ll > 0 else np.zeros(p.shape[0])
    out: F64 = np.hypot(px - t * dx, py - t * dy)
    return out


def polyline_distance(p: F64, line: F64) -> F64:
    """Distance [m] from each of the (k, 2) points ``p`` to the (n, 2) polyline ``line``
    (to its one point when n == 1)."""
    if line.shape[0] == 0:
        raise ValueError("polyline_distance: the polyline has no point")
    if line.shape[0] == 1:
        out: F64 = np.hypot(p[:, 0] - line[0, 0], p[:, 1] - line[0, 1])
        return out
    d = np.full(p.shape[0], np.inf)
    for a, b in itertools.pairwise(line):
        d = np.minimum(
            d, segment_distance(p, (float(a[0]), float(a[1])), (float(b[0]), float(b[1])))
        )
    return d
