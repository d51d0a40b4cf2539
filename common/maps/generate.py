"""Random blocky maps like the paper's Figure 5, always with a path from start to goal.

Layout: square obstacle-free pockets around a start near the bottom-left corner and a goal near
the top-right; rectangles of 1x1 up to about N/6 cells a side are dropped uniformly at random
until exactly ``round(obstacle_rate * N * N)`` cells are blocked (a rectangle never overshoots:
its area is capped by the cells still to block). If the start cannot reach the goal
(4-connected), the layout is redrawn from the next derived seed: attempt 0 uses
``default_rng(seed)``, attempt k >= 1 uses ``default_rng([seed, k])``. So the map is a pure
function of ``(size, obstacle_rate, seed)``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from common.grid import BoolGrid, OccupancyGrid

MIN_SIZE = 8  # [cells] smaller maps cannot hold the two pockets and half the cells blocked
MAX_RATE = 0.5  # above this, random blocks rarely leave a path and retries would dominate
MAX_ATTEMPTS = 1000
POCKET = 1  # [cells] Chebyshev radius kept free around start and goal


@dataclass(frozen=True)
class GeneratedMap:
    """A generated map with its query."""

    grid: OccupancyGrid
    start: tuple[int, int]  # (x=column, y=row), near the bottom-left corner
    goal: tuple[int, int]  # (x=column, y=row), near the top-right corner
    seed: int  # as requested
    obstacle_rate: float  # blocked share actually achieved [0..1]
    attempts: int  # layouts drawn until one was solvable; 1 = the first


def _reachable(blocked: BoolGrid, start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """4-connected breadth-first search."""
    rows = blocked.tolist()
    height, width = len(rows), len(rows[0])
    seen = [[False] * width for _ in range(height)]
    queue = deque([start])
    seen[start[1]][start[0]] = True
    while queue:
        x, y = queue.popleft()
        if (x, y) == goal:
            return True
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if 0 <= nx < width and 0 <= ny < height and not seen[ny][nx] and not rows[ny][nx]:
                seen[ny][nx] = True
                queue.append((nx, ny))
    return False


def _layout(size: int, target: int, keep_free: BoolGrid, rng: np.random.Generator) -> BoolGrid:
    blocked = np.zeros((size, size), dtype=np.bool_)
    max_side = max(1, round(size / 6))
    count = 0
    while count < target:
        remaining = target - count
        w = int(rng.integers(1, min(max_side, remaining) + 1))
        h = int(rng.integers(1, min(max_side, remaining // w) + 1))
        x = int(rng.integers(0, size - w + 1))
        y = int(rng.integers(0, size - h + 1))
        new = ~blocked[y : y + h, x : x + w] & ~keep_free[y : y + h, x : x + w]
        blocked[y : y + h, x : x + w] |= new
        count += int(new.sum())
    return blocked


def generate_paper_map(
    size: int,  # [cells] N, the side of the square map; cells are 1 m
    obstacle_rate: float,  # [0..0.5] share of all cells to block
    seed: int,  # >= 0
) -> GeneratedMap:
    """An N x N map with a start/goal pair that a 4-connected path joins."""
    if size < MIN_SIZE:
        raise ValueError(f"size must be at least {MIN_SIZE} cells, got {size}")
    if not (math.isfinite(obstacle_rate) and 0.0 <= obstacle_rate <= MAX_RATE):
        raise ValueError(f"obstacle_rate must lie in [0, {MAX_RATE}], got {obstacle_rate}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")

    start = (POCKET, size - 1 - POCKET)
    goal = (size - 1 - POCKET, POCKET)
    keep_free = np.zeros((size, size), dtype=np.bool_)
    for x, y in (start, goal):
        keep_free[y - POCKET : y + POCKET + 1, x - POCKET : x + POCKET + 1] = True
    target = round(obstacle_rate * size * size)

    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(seed if attempt == 0 else [seed, attempt])
        blocked = _layout(size, target, keep_free, rng)
        if _reachable(blocked, start, goal):
            grid = OccupancyGrid(blocked, source=f"generated:{size}:{obstacle_rate}:{seed}")
            return GeneratedMap(grid, start, goal, seed, grid.obstacle_rate, attempt + 1)
    raise RuntimeError(
        f"no solvable {size}x{size} layout at obstacle_rate {obstacle_rate} "
        f"in {MAX_ATTEMPTS} attempts (seed {seed})"
    )
