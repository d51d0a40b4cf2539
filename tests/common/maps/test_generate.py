from __future__ import annotations

import math
import re
from collections import deque

import numpy as np
import pytest

from common.maps import GeneratedMap, generate_paper_map


def connected(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """Independent 4-connected flood fill."""
    height, width = blocked.shape
    seen = {start}
    todo = deque([start])
    while todo:
        x, y = todo.popleft()
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if (
                0 <= nx < width
                and 0 <= ny < height
                and not blocked[ny, nx]
                and (nx, ny) not in seen
            ):
                seen.add((nx, ny))
                todo.append((nx, ny))
    return goal in seen


def check(m: GeneratedMap, size: int, rate: float) -> None:
    b = m.grid.blocked
    assert b.shape == (size, size)
    assert m.grid.resolution == 1.0
    assert m.grid.origin == (0.0, 0.0)
    assert int(b.sum()) == round(rate * size * size)
    assert m.obstacle_rate == m.grid.obstacle_rate == round(rate * size * size) / size**2
    assert m.start == (1, size - 2)
    assert m.goal == (size - 2, 1)
    for x, y in (m.start, m.goal):
        assert not b[y - 1 : y + 2, x - 1 : x + 2].any()  # a free 3x3 pocket
    assert connected(b, m.start, m.goal)
    assert m.attempts >= 1


@pytest.mark.parametrize("size", [8, 20, 50, 101])
@pytest.mark.parametrize("rate", [0.0, 0.1, 0.25, 0.5])
def test_maps_meet_the_contract(size: int, rate: float) -> None:
    for seed in range(3):
        m = generate_paper_map(size, rate, seed)
        assert m.seed == seed
        check(m, size, rate)


def test_deterministic() -> None:
    a = generate_paper_map(40, 0.3, 12)
    b = generate_paper_map(40, 0.3, 12)
    np.testing.assert_array_equal(a.grid.blocked, b.grid.blocked)
    assert (a.start, a.goal, a.attempts, a.obstacle_rate) == (
        b.start,
        b.goal,
        b.attempts,
        b.obstacle_rate,
    )
    c = generate_paper_map(40, 0.3, 13)
    assert not np.array_equal(a.grid.blocked, c.grid.blocked)


def test_unsolvable_layouts_are_redrawn_deterministically() -> None:
    # At half the cells blocked on a small map, first layouts are often cut off.
    retried = [s for s in range(30) if generate_paper_map(20, 0.5, s).attempts > 1]
    assert retried
    for seed in retried[:3]:
        a, b = generate_paper_map(20, 0.5, seed), generate_paper_map(20, 0.5, seed)
        np.testing.assert_array_equal(a.grid.blocked, b.grid.blocked)
        assert a.attempts == b.attempts
        check(a, 20, 0.5)


def test_obstacles_are_blocky() -> None:
    # Rectangles, not salt-and-pepper: most blocked cells have a blocked 4-neighbour.
    b = generate_paper_map(60, 0.3, 3).grid.blocked
    padded = np.pad(b, 1)
    neighbour = padded[:-2, 1:-1] | padded[2:, 1:-1] | padded[1:-1, :-2] | padded[1:-1, 2:]
    assert (b & neighbour).sum() / b.sum() > 0.8


@pytest.mark.parametrize(
    ("size", "rate", "seed", "message"),
    [
        (7, 0.1, 0, "size must be at least 8 cells, got 7"),
        (20, -0.01, 0, "obstacle_rate must lie in [0, 0.5], got -0.01"),
        (20, 0.51, 0, "obstacle_rate must lie in [0, 0.5], got 0.51"),
        (20, math.nan, 0, "obstacle_rate must lie in [0, 0.5], got nan"),
        (20, 0.1, -1, "seed must be non-negative, got -1"),
    ],
)
def test_rejects_bad_arguments(size: int, rate: float, seed: int, message: str) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        generate_paper_map(size, rate, seed)
