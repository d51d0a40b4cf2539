"""Redundant-node removal (the paper's section 3.4) and path measures, compiled like the search.

Points are cell centres in cell units: (x, y) = (column, row), so a blocked cell is the unit
square around its integer centre.

Where the paper is ambiguous we chose, once, here:

* "the distance L from the center to the obstacle": L is the distance from a blocked cell's
  *centre* to the candidate segment. A segment with L > D_st = sqrt(2)/2 cells (the cell's
  half-diagonal, the paper's R_grid * sqrt(2)/2) for every blocked cell cannot touch any
  blocked square, which is the point of the safety distance.
* "a binary search is performed from the starting point to the target point": we read it as
  the greedy line-of-sight pass its next sentences describe. From the last kept node, reach
  as far along the path as a safe straight segment allows; "when an obstacle is encountered,
  the last selected node is retained" and becomes the next anchor. This is linear in the
  number of turning points. On a no-corner-cutting cell path every kept segment is safe by
  construction; on a corner-cutting one (an option, not the improved A*) a raw step the
  pass cannot shortcut is kept as the search made it, and may graze a corner.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

# The safety distance D_st, squared, in cells^2 (R_grid = 1 cell). The epsilon makes a segment
# that exactly grazes a blocked corner (L == D_st in exact arithmetic) count as touching.
D_ST = float(np.sqrt(2.0) / 2.0)
_D_ST2 = D_ST * D_ST + 1e-9


@numba.njit(cache=True, nogil=True)
def turning_points(path: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Step 1: keep only the start, the goal and the cells where the step direction changes."""
    n = path.shape[0]
    if n <= 2:
        return path.copy()
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    for i in range(1, n - 1):
        dx0 = path[i, 0] - path[i - 1, 0]
        dy0 = path[i, 1] - path[i - 1, 1]
        dx1 = path[i + 1, 0] - path[i, 0]
        dy1 = path[i + 1, 1] - path[i, 1]
        if dx0 != dx1 or dy0 != dy1:
            keep[i] = True
    return path[keep]


@numba.njit(cache=True, nogil=True)
def segment_is_safe(
    padded: npt.NDArray[np.uint8],
    stride: int,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    clearance: float = D_ST,
) -> bool:
    """True when every blocked cell centre is farther than ``clearance`` [cells] (the paper's
    D_st unless a robot needs more) from segment (x0,y0)-(x1,y1).

    Only the cells within D_st of the segment can fail, so we walk the segment's major axis and
    look at a band of at most a few cells across it: cost linear in the segment's length.
    Off-map cells count as blocked (the padding ring).
    """
    limit2 = clearance * clearance + 1e-9
    dx = x1 - x0
    dy = y1 - y0
    ll = dx * dx + dy * dy
    swap = abs(dy) > abs(dx)
    # Walk along u (the major axis), the band spans v.
    u0, v0, u1, v1 = (y0, x0, y1, x1) if swap else (x0, y0, x1, y1)
    if u1 < u0:
        u0, v0, u1, v1 = u1, v1, u0, v0
    du = u1 - u0
    dv = v1 - v0
    slope = dv / du if du > 0.0 else 0.0
    ulo = int(np.floor(u0 - clearance))
    uhi = int(np.ceil(u1 + clearance))
    for u in range(ulo, uhi + 1):
        # The segment's v over [u - clearance, u + clearance], clamped to it, then widened.
        ua = max(u0, u - clearance)
        ub = min(u1, u + clearance)
        if ua > ub:
            ua = ub = u0 if u < u0 else u1
        va = v0 + slope * (ua - u0)
        vb = v0 + slope * (ub - u0)
        vlo = int(np.floor(min(va, vb) - clearance))
        vhi = int(np.ceil(max(va, vb) + clearance))
        for v in range(vlo, vhi + 1):
            cx = v if swap else u
            cy = u if swap else v
            if cx < -1 or cy < -1 or cx > stride - 2:
                continue  # beyond the padding ring: farther than D_st from any map point
            idx = (cy + 1) * stride + (cx + 1)
            if idx >= padded.shape[0] or padded[idx] == 0:
                continue
            # Exact squared distance from the blocked centre to the segment.
            px = cx - x0
            py = cy - y0
            t = (px * dx + py * dy) / ll if ll > 0.0 else 0.0
            t = min(1.0, max(0.0, t))
            ex = px - t * dx
            ey = py - t * dy
            if ex * ex + ey * ey <= limit2:
                return False
    return True


@numba.njit(cache=True, nogil=True)
def shortcut(
    padded: npt.NDArray[np.uint8],
    stride: int,
    points: npt.NDArray[np.int64],
    clearance: float = D_ST,
) -> npt.NDArray[np.int64]:
    """Step 2: greedy line-of-sight over the turning points, keeping D_st from every obstacle.

    A segment between consecutive turning points of a no-corner-cutting cell path is always
    safe (it runs through cell centres and never past a blocked corner), so the anchor always
    advances and the result keeps the start and the goal.
    """
    n = points.shape[0]
    if n <= 2:
        return points.copy()
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    anchor = 0
    while anchor < n - 1:
        j = anchor + 1
        ax = float(points[anchor, 0])
        ay = float(points[anchor, 1])
        while j + 1 < n and segment_is_safe(
            padded, stride, ax, ay, float(points[j + 1, 0]), float(points[j + 1, 1]), clearance
        ):
            j += 1
        keep[j] = True
        anchor = j
    return points[keep]


@numba.njit(cache=True, nogil=True)
def turning_indices(path: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """The indices into ``path`` of :func:`turning_points` (start and goal included)."""
    n = path.shape[0]
    if n <= 2:
        return np.arange(n).astype(np.int64)
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    for i in range(1, n - 1):
        if (
            path[i, 0] - path[i - 1, 0] != path[i + 1, 0] - path[i, 0]
            or path[i, 1] - path[i - 1, 1] != path[i + 1, 1] - path[i, 1]
        ):
            keep[i] = True
    return np.nonzero(keep)[0].astype(np.int64)


# Along a segment the cost is sampled this often [cells]: a cell the segment crosses for less
# than this (a corner clipped) may be missed, which moves the robot's centre by less than it.
_COST_STEP = 0.1


@numba.njit(cache=True, nogil=True)
def segment_max_cost(
    cost: npt.NDArray[np.float64],
    stride: int,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
) -> float:
    """The highest cell cost along segment (x0,y0)-(x1,y1), ``cost`` per padded node."""
    length = np.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
    n = int(np.ceil(length / _COST_STEP)) + 1
    worst = 0.0
    for i in range(n):
        t = i / (n - 1) if n > 1 else 0.0
        cx = int(np.floor(x0 + t * (x1 - x0) + 0.5))
        cy = int(np.floor(y0 + t * (y1 - y0) + 0.5))
        c = cost[(cy + 1) * stride + (cx + 1)]
        if c > worst:
            worst = c
    return worst


@numba.njit(cache=True, nogil=True)
def shortcut_costed(
    lethal: npt.NDArray[np.uint8],
    cost: npt.NDArray[np.float64],
    stride: int,
    path: npt.NDArray[np.int64],
    allowed: float,
) -> npt.NDArray[np.int64]:
    """Redundant-node removal for a robot of some size, on an inflated grid.

    The greedy line-of-sight pass of :func:`shortcut` over the path's turning points, with two
    conditions for a shortcut instead of one: it keeps D_st from every *lethal* cell (the
    robot's whole disc stays off obstacles), and it passes no cell costlier than both
    ``allowed`` (the cost at the radius plus a margin) and the costliest cell of the stretch of
    path it replaces. So a shortcut never brings the robot nearer an obstacle than the search
    did, except into ground the margin says is clear enough, and a door's middle stays the
    middle. ``lethal`` and ``cost`` are padded like the search's grid (off-map lethal, cost 1).
    """
    idx = turning_indices(path)
    n = idx.shape[0]
    if n <= 2:
        return path[idx]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    anchor = 0
    while anchor < n - 1:
        j = anchor + 1
        ax = float(path[idx[anchor], 0])
        ay = float(path[idx[anchor], 1])
        stretch = 0.0
        for p in range(idx[anchor], idx[j] + 1):
            c = cost[(path[p, 1] + 1) * stride + path[p, 0] + 1]
            if c > stretch:
                stretch = c
        while j + 1 < n:
            nxt = stretch
            for p in range(idx[j], idx[j + 1] + 1):
                c = cost[(path[p, 1] + 1) * stride + path[p, 0] + 1]
                if c > nxt:
                    nxt = c
            bx = float(path[idx[j + 1], 0])
            by = float(path[idx[j + 1], 1])
            if not segment_is_safe(lethal, stride, ax, ay, bx, by, D_ST):
                break
            if segment_max_cost(cost, stride, ax, ay, bx, by) > max(nxt, allowed) + 1e-12:
                break
            stretch = nxt
            j += 1
        keep[j] = True
        anchor = j
    return path[idx[keep]]


@numba.njit(cache=True, nogil=True)
def polyline_length(points: npt.NDArray[np.int64]) -> float:
    """Sum of the segment lengths [cells]."""
    total = 0.0
    for i in range(1, points.shape[0]):
        dx = float(points[i, 0] - points[i - 1, 0])
        dy = float(points[i, 1] - points[i - 1, 1])
        total += np.sqrt(dx * dx + dy * dy)
    return total


@numba.njit(cache=True, nogil=True)
def count_turns(points: npt.NDArray[np.int64]) -> int:
    """Changes of direction along a polyline (collinear vertices and repeats do not count)."""
    turns = 0
    px = 0
    py = 0
    have = False
    for i in range(1, points.shape[0]):
        dx = points[i, 0] - points[i - 1, 0]
        dy = points[i, 1] - points[i - 1, 1]
        if dx == 0 and dy == 0:
            continue
        # Integer cross and dot products: a turn is any change of direction, exactly.
        if have and (px * dy - py * dx != 0 or px * dx + py * dy < 0):
            turns += 1
        px = dx
        py = dy
        have = True
    return turns
