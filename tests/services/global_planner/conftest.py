"""Independent geometry checks for the global planner's tests.

Nothing here calls the planner's own code: a path is checked against the blocked unit squares
([cx - 0.5, cx + 0.5] x [cy - 0.5, cy + 0.5], boundary included) in two independent ways.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import pytest

Blocked = npt.NDArray[np.bool_]
Contacts = Callable[[Blocked, npt.ArrayLike], set[tuple[int, int]]]
Oracle = Callable[[Blocked, tuple[int, int], tuple[int, int], bool], float]


def _is_blocked(blocked: Blocked, cx: int, cy: int) -> bool:
    h, w = blocked.shape
    return not (0 <= cx < w and 0 <= cy < h) or bool(blocked[cy, cx])


def _squares_at(nx: int, ny: int, d: int) -> list[tuple[int, int]]:
    """Every cell whose closed unit square contains the point (nx/d, ny/d), d > 0.

    A coordinate c lies in the closed square of cell k when k - 1/2 <= c <= k + 1/2, i.e. k is
    floor(c + 1/2) or ceil(c - 1/2) (both on a boundary). Integer arithmetic, so exact.
    """
    xs = {(2 * nx + d) // (2 * d), -((d - 2 * nx) // (2 * d))}
    ys = {(2 * ny + d) // (2 * d), -((d - 2 * ny) // (2 * d))}
    return [(cx, cy) for cx in xs for cy in ys]


def exact_contacts(blocked: Blocked, points: npt.ArrayLike) -> set[tuple[int, int]]:
    """Blocked (or off-map) cells whose closed square a polyline of cell centres meets, exactly.

    A segment between two cell centres can only enter a closed square through its boundary,
    i.e. where it crosses a grid line x = k + 1/2 or y = k + 1/2, or by starting inside it. So
    testing the endpoints and every such crossing, in exact rational arithmetic, is exact.
    """
    pts = np.asarray(points, dtype=np.int64).tolist()
    candidates: set[tuple[int, int]] = set()
    for x, y in pts:
        candidates.update(_squares_at(x, y, 1))
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        dx, dy = x1 - x0, y1 - y0
        if dx != 0:
            sign = 1 if dx > 0 else -1
            for k in range(min(x0, x1), max(x0, x1)):
                # crossing x = k + 1/2 at t = (2k + 1 - 2 x0) / (2 dx)
                num = 2 * k + 1 - 2 * x0
                d = 2 * dx
                candidates.update(
                    _squares_at(
                        sign * (2 * x0 * dx + num * dx), sign * (2 * y0 * dx + num * dy), sign * d
                    )
                )
        if dy != 0:
            sign = 1 if dy > 0 else -1
            for k in range(min(y0, y1), max(y0, y1)):
                num = 2 * k + 1 - 2 * y0
                d = 2 * dy
                candidates.update(
                    _squares_at(
                        sign * (2 * x0 * dy + num * dx), sign * (2 * y0 * dy + num * dy), sign * d
                    )
                )
    return {c for c in candidates if _is_blocked(blocked, *c)}


def sampled_contacts(blocked: Blocked, points: npt.ArrayLike) -> set[tuple[int, int]]:
    """The same question answered by brute force: dense samples (<= 1/64 cell apart)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 2:
        pts = np.concatenate([pts, pts])
    h, w = blocked.shape
    padded = np.ones((h + 2, w + 2), dtype=np.bool_)
    padded[1:-1, 1:-1] = blocked
    p, q = pts[:-1], pts[1:]
    n = np.ceil(np.hypot(*(q - p).T) * 64).astype(np.int64) + 2  # samples per segment
    seg = np.repeat(np.arange(len(p)), n)
    first = np.cumsum(n) - n
    t = ((np.arange(int(n.sum())) - first[seg]) / (n[seg] - 1))[:, None]
    s = p[seg] + t * (q[seg] - p[seg])
    hits: set[tuple[int, int]] = set()
    for cx in (np.floor(s[:, 0] + 0.5), np.ceil(s[:, 0] - 0.5)):
        for cy in (np.floor(s[:, 1] + 0.5), np.ceil(s[:, 1] - 0.5)):
            ix = np.clip(cx.astype(np.int64), -1, w) + 1
            iy = np.clip(cy.astype(np.int64), -1, h) + 1
            bad = padded[iy, ix]
            hits.update(zip((ix[bad] - 1).tolist(), (iy[bad] - 1).tolist(), strict=True))
    return hits


def both_contacts(blocked: Blocked, points: npt.ArrayLike) -> set[tuple[int, int]]:
    """Union of the exact and the sampled check (the sampled one is a subset when both work)."""
    exact = exact_contacts(blocked, points)
    sampled = sampled_contacts(blocked, points)
    assert sampled <= exact, f"sampler found contacts the exact check missed: {sampled - exact}"
    return exact | sampled


@pytest.fixture
def contacts() -> Contacts:
    """``contacts(blocked, points)``: blocked cells a polyline touches (empty set = safe)."""
    return both_contacts


def dijkstra_length(
    blocked: Blocked, start: tuple[int, int], goal: tuple[int, int], corner_cutting: bool
) -> float:
    """Shortest 8-connected path length [cells] by plain Dijkstra (inf when unreachable).

    Without corner cutting a diagonal step needs both orthogonal neighbours free; with it only
    the target cell. Lengths are exact sums a + b sqrt(2) evaluated once at the end.
    """
    h, w = blocked.shape

    def free(x: int, y: int) -> bool:
        return 0 <= x < w and 0 <= y < h and not blocked[y, x]

    if not (free(*start) and free(*goal)):
        return math.inf
    # (cost, straight, diagonal) with cost compared as a float; ties are harmless
    best: dict[tuple[int, int], float] = {start: 0.0}
    counts: dict[tuple[int, int], tuple[int, int]] = {start: (0, 0)}
    todo = [(0.0, start)]
    done: set[tuple[int, int]] = set()
    while todo:
        _d, (x, y) = heapq.heappop(todo)
        if (x, y) in done:
            continue
        done.add((x, y))
        if (x, y) == goal:
            a, b = counts[goal]
            return a + b * math.sqrt(2.0)
        a, b = counts[(x, y)]
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if (dx, dy) == (0, 0) or not free(x + dx, y + dy):
                    continue
                diagonal = dx != 0 and dy != 0
                if diagonal and not corner_cutting and not (free(x + dx, y) and free(x, y + dy)):
                    continue
                n = (x + dx, y + dy)
                nc = (a, b + 1) if diagonal else (a + 1, b)
                nd = nc[0] + nc[1] * math.sqrt(2.0)
                if n not in done and nd < best.get(n, math.inf) - 1e-12:
                    best[n] = nd
                    counts[n] = nc
                    heapq.heappush(todo, (nd, n))
    return math.inf


@pytest.fixture
def oracle() -> Oracle:
    """``oracle(blocked, start, goal, corner_cutting)``: the optimal length by Dijkstra."""
    return dijkstra_length
