"""Redundant-node removal (paper section 3.4) and the path measures, on hand-made paths."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import pytest

from common.maps import generate_paper_map, parse_ascii_grid
from services.global_planner import astar, smoothing
from services.global_planner.planner import GridPlanner, PlannerOptions

SQRT2 = math.sqrt(2.0)
D_ST = math.sqrt(2.0) / 2.0
# The `contacts` fixture (conftest.py): blocked cells a polyline touches.
Contacts = Callable[[npt.NDArray[np.bool_], npt.ArrayLike], set[tuple[int, int]]]
CELL_PATH = PlannerOptions(remove_redundant=False, weight=1.0)  # no corner cutting


def pts(*points: tuple[float, float]) -> npt.NDArray[np.int64]:
    return np.array(points, dtype=np.int64).reshape(-1, 2)


def blocked_of(text: str) -> npt.NDArray[np.bool_]:
    return parse_ascii_grid(text).grid.blocked


def is_safe(blocked: npt.NDArray[np.bool_], p: tuple[float, float], q: tuple[float, float]) -> bool:
    padded = astar.pad_blocked(blocked)
    stride = blocked.shape[1] + 2
    return bool(smoothing.segment_is_safe(padded, stride, *map(float, p), *map(float, q)))


def both_ways(
    blocked: npt.NDArray[np.bool_], p: tuple[float, float], q: tuple[float, float]
) -> bool:
    forward, backward = is_safe(blocked, p, q), is_safe(blocked, q, p)
    assert forward == backward, f"direction changed the answer for {p} -> {q}"
    return forward


def one_blocked(w: int, h: int, x: int, y: int) -> npt.NDArray[np.bool_]:
    b = np.zeros((h, w), dtype=np.bool_)
    b[y, x] = True
    return b


def reference_distance(blocked: npt.NDArray[np.bool_], p: npt.ArrayLike, q: npt.ArrayLike) -> float:
    """Smallest distance from a blocked (or ring) cell centre to segment p-q, by brute force."""
    h, w = blocked.shape
    padded = np.ones((h + 2, w + 2), dtype=np.bool_)
    padded[1:-1, 1:-1] = blocked
    cy, cx = np.nonzero(padded)
    c = np.stack([cx - 1, cy - 1], axis=1).astype(np.float64)
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    d = q - p
    ll = float(d @ d)
    t = np.zeros(len(c)) if ll == 0.0 else np.clip((c - p) @ d / ll, 0.0, 1.0)
    return float(np.min(np.linalg.norm(c - (p + t[:, None] * d), axis=1)))


# --- turning_points ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("path", "expected"),
    [
        ([(0, 0)], [(0, 0)]),
        ([(0, 0), (1, 1)], [(0, 0), (1, 1)]),
        ([(0, 0), (1, 0), (2, 0), (3, 0)], [(0, 0), (3, 0)]),
        ([(0, 0), (1, 1), (2, 2), (3, 3)], [(0, 0), (3, 3)]),
        (
            [(0, 0), (1, 0), (2, 0), (3, 1), (4, 2), (4, 3), (4, 4)],
            [(0, 0), (2, 0), (4, 2), (4, 4)],
        ),
        ([(0, 0), (1, 1), (2, 0), (3, 1), (4, 0)], [(0, 0), (1, 1), (2, 0), (3, 1), (4, 0)]),
        ([(3, 3), (3, 2), (2, 1), (1, 0), (0, 0)], [(3, 3), (3, 2), (1, 0), (0, 0)]),
        # a knight-like alternation: every step changes direction
        ([(0, 0), (1, 0), (2, 1), (3, 1), (4, 2)], [(0, 0), (1, 0), (2, 1), (3, 1), (4, 2)]),
    ],
)
def test_turning_points(path: list[tuple[int, int]], expected: list[tuple[int, int]]) -> None:
    p = pts(*path)
    out = smoothing.turning_points(p)
    np.testing.assert_array_equal(out, pts(*expected))
    assert out.dtype == np.int64
    np.testing.assert_array_equal(p, pts(*path))  # the input is untouched


def test_turning_points_returns_a_copy_for_short_paths() -> None:
    p = pts((0, 0), (1, 0))
    out = smoothing.turning_points(p)
    out[0, 0] = 9
    assert p[0, 0] == 0


# --- segment_is_safe --------------------------------------------------------------------------


def test_segment_through_a_blocked_corner_is_unsafe() -> None:
    # (1,0)->(2,1) passes the corner (1.5, 0.5) of blocked (1,1): L == D_st exactly.
    b = one_blocked(3, 3, 1, 1)
    assert both_ways(b, (1, 0), (2, 1)) is False
    assert reference_distance(b, (1, 0), (2, 1)) == pytest.approx(D_ST, abs=1e-15)
    # the same step one cell away from the block touches nothing
    assert both_ways(b, (0, 1), (0, 2)) is True
    assert both_ways(one_blocked(3, 3, 2, 2), (1, 0), (2, 1)) is True  # 1 from (2, 2)
    # a longer diagonal grazing the corner (2.5, 1.5) of blocked (2, 1)... and of (3, 2)
    b = one_blocked(5, 4, 2, 1)
    assert both_ways(b, (0, 0), (3, 3)) is False
    assert both_ways(b, (1, 0), (4, 3)) is False
    assert both_ways(b, (2, 2), (4, 0)) is False  # the anti-diagonal through (2.5, 1.5)
    assert both_ways(b, (0, 1), (1, 0)) is True


def test_diagonal_step_and_its_corner_cells() -> None:
    # For the step (1,0)->(2,1), only the two cells (2,0) and (1,1) sit at exactly D_st.
    for x in range(4):
        for y in range(3):
            b = one_blocked(4, 3, x, y)
            if (x, y) in ((1, 0), (2, 1)):
                continue  # the endpoints themselves
            expected = (x, y) not in ((2, 0), (1, 1))
            assert both_ways(b, (1, 0), (2, 1)) is expected, (x, y)


@pytest.mark.parametrize(
    ("offset", "safe"), [(0.75, True), (0.72, True), (0.7, False), (0.5, False), (0.0, False)]
)
def test_distance_from_a_blocked_centre(offset: float, safe: bool) -> None:
    b = one_blocked(7, 7, 3, 3)
    # horizontal, vertical, and slanted (direction (3, 4)/5, normal (4, -3)/5) segments
    assert both_ways(b, (0.0, 3 + offset), (6.0, 3 + offset)) is safe
    assert both_ways(b, (3 - offset, 0.0), (3 - offset, 6.0)) is safe
    cx, cy = 3 + 0.8 * offset, 3 - 0.6 * offset
    assert both_ways(b, (cx - 1.8, cy - 2.4), (cx + 1.8, cy + 2.4)) is safe
    # the segment ends short of the block: the endpoint is the nearest point
    assert both_ways(b, (0.0, 3.0), (3 - offset, 3.0)) is safe


@pytest.mark.parametrize(("offset", "safe"), [(0.75, True), (0.7, False)])
def test_off_map_counts_as_blocked(offset: float, safe: bool) -> None:
    free = np.zeros((3, 4), dtype=np.bool_)
    # near the top, bottom, left and right edges: the ring cell is `offset` away
    assert both_ways(free, (0.0, -1 + offset), (3.0, -1 + offset)) is safe
    assert both_ways(free, (0.0, 3 - offset), (3.0, 3 - offset)) is safe
    assert both_ways(free, (-1 + offset, 0.0), (-1 + offset, 2.0)) is safe
    assert both_ways(free, (4 - offset, 0.0), (4 - offset, 2.0)) is safe


def test_segments_along_the_map_edges_are_safe() -> None:
    free = np.zeros((3, 4), dtype=np.bool_)
    for p, q in [((0, 0), (3, 0)), ((0, 2), (3, 2)), ((0, 0), (0, 2)), ((3, 0), (3, 2))]:
        assert both_ways(free, p, q) is True
    assert both_ways(free, (0, 0), (3, 2)) is True
    assert both_ways(free, (0, 2), (3, 0)) is True
    single = np.zeros((1, 1), dtype=np.bool_)
    assert both_ways(single, (0, 0), (0, 0)) is True


def test_horizontal_and_vertical_segments() -> None:
    b = blocked_of("......\n......\n..#...\n......")
    assert both_ways(b, (0, 0), (5, 0)) is True  # two rows away
    assert both_ways(b, (0, 1), (5, 1)) is True  # passing 1 cell away
    assert both_ways(b, (0, 2), (1, 2)) is True  # ends beside the block, 1 away
    assert both_ways(b, (0, 2), (5, 2)) is False  # through it
    assert both_ways(b, (1, 0), (1, 3)) is True
    assert both_ways(b, (2, 0), (2, 1)) is True  # stops 1 above it
    assert both_ways(b, (2, 0), (2, 3)) is False
    assert both_ways(b, (3, 0), (3, 3)) is True


def test_steep_segments() -> None:
    b = blocked_of(".....\n.....\n.....\n..#..\n.....\n.....\n.....")
    assert both_ways(b, (1, 0), (2, 6)) is False  # 0.5 * 6 / sqrt(37) = 0.49 from (2, 3)
    assert both_ways(b, (0, 0), (1, 6)) is True  # 1.5 / sqrt(37) * 6 = 1.48 away
    assert both_ways(b, (1, 0), (1, 6)) is True  # exactly 1 away
    assert both_ways(b, (3, 0), (4, 6)) is True
    assert both_ways(b, (2, 0), (3, 6)) is False  # 0.5 * 6 / sqrt(37) = 0.49 away
    for p, q in [((1, 0), (2, 6)), ((0, 0), (1, 6)), ((3, 0), (4, 6))]:
        expected = reference_distance(b, p, q) > D_ST
        assert both_ways(b, p, q) is expected


def test_degenerate_zero_length_segments() -> None:
    b = one_blocked(3, 3, 1, 1)
    assert both_ways(b, (0, 0), (0, 0)) is True  # sqrt(2) from the block
    assert both_ways(b, (1, 0), (1, 0)) is True  # 1 from it
    assert both_ways(b, (1, 1), (1, 1)) is False  # on it
    assert both_ways(b, (1.3, 1.3), (1.3, 1.3)) is False
    assert both_ways(b, (1.75, 1.0), (1.75, 1.0)) is True


@pytest.mark.parametrize("seed", range(5))
def test_segment_is_safe_matches_a_brute_force_distance(seed: int) -> None:
    rng = np.random.default_rng(seed)
    b = rng.random((9, 11)) < 0.15
    checked = 0
    for _ in range(400):
        p = rng.uniform(-0.4, [10.4, 8.4])
        q = p + rng.normal(0.0, 4.0, 2) if rng.random() < 0.8 else p.copy()
        if rng.random() < 0.3:  # axis-parallel
            k = int(rng.integers(2))
            q[k] = p[k]
        d = reference_distance(b, p, q)
        if abs(d - D_ST) < 1e-6:
            continue
        assert both_ways(b, tuple(p), tuple(q)) is (d > D_ST), (p, q, d)
        checked += 1
    assert checked > 350


# --- shortcut ---------------------------------------------------------------------------------


def shortcut(
    blocked: npt.NDArray[np.bool_], points: npt.NDArray[np.int64]
) -> npt.NDArray[np.int64]:
    return smoothing.shortcut(astar.pad_blocked(blocked), blocked.shape[1] + 2, points)


def test_shortcut_of_an_l_on_open_ground_is_one_segment() -> None:
    free = np.zeros((5, 5), dtype=np.bool_)
    np.testing.assert_array_equal(shortcut(free, pts((0, 0), (4, 0), (4, 4))), pts((0, 0), (4, 4)))


def test_shortcut_keeps_the_corner_when_the_chord_is_blocked() -> None:
    b = one_blocked(5, 5, 2, 2)
    corners = pts((0, 0), (4, 0), (4, 4))
    np.testing.assert_array_equal(shortcut(b, corners), corners)


def test_shortcut_greedy_reaches_as_far_as_it_can() -> None:
    b = blocked_of("..........\n.......#..\n....#.....\n..........\n..........")
    # a staircase of turning points from (0,0) to (9,4), each step safe
    corners = pts((0, 0), (2, 0), (3, 1), (5, 1), (6, 2), (8, 2), (9, 3), (9, 4))
    out = shortcut(b, corners)
    # (0,0)->(5,1) clears (4,2) by 6/sqrt(26) = 1.18, (0,0)->(6,2) only by 4/sqrt(40) = 0.63;
    # (5,1)->(8,2) passes (7,1) at 2/sqrt(10) = 0.63, so (6,2) stays; (6,2)->(9,4) is clear.
    np.testing.assert_array_equal(out, pts((0, 0), (5, 1), (6, 2), (9, 4)))
    assert reference_distance(b, (0, 0), (6, 2)) == pytest.approx(4 / math.sqrt(40))
    assert reference_distance(b, (5, 1), (8, 2)) == pytest.approx(2 / math.sqrt(10))
    free = np.zeros_like(b)
    np.testing.assert_array_equal(shortcut(free, corners), pts((0, 0), (9, 4)))


def test_shortcut_short_inputs_are_copied() -> None:
    free = np.zeros((2, 2), dtype=np.bool_)
    for p in (pts((0, 0)), pts((0, 0), (1, 1))):
        out = shortcut(free, p)
        np.testing.assert_array_equal(out, p)
        out[0, 0] = 7
        assert p[0, 0] == 0


def is_subsequence(sub: npt.NDArray[np.int64], full: npt.NDArray[np.int64]) -> bool:
    it = iter(map(tuple, full.tolist()))
    return all(any(row == f for f in it) for row in map(tuple, sub.tolist()))


@pytest.mark.parametrize(
    ("size", "rate", "seed"), [(20, 0.25, 1), (30, 0.3, 2), (45, 0.35, 3), (60, 0.4, 4)]
)
def test_shortcut_on_searched_paths_is_safe_everywhere(
    size: int, rate: float, seed: int, contacts: Contacts
) -> None:
    m = generate_paper_map(size, rate, seed)
    b = m.grid.blocked
    planner = GridPlanner(m.grid)
    corners = planner.plan(m.start, m.goal, CELL_PATH).key_points
    np.testing.assert_array_equal(
        corners, smoothing.turning_points(planner.plan(m.start, m.goal, CELL_PATH).path)
    )
    out = shortcut(b, corners)
    np.testing.assert_array_equal(out[0], m.start)
    np.testing.assert_array_equal(out[-1], m.goal)
    assert is_subsequence(out, corners)
    assert len(out) <= len(corners)
    for p, q in zip(out[:-1].tolist(), out[1:].tolist(), strict=True):
        assert is_safe(b, p, q)
        assert reference_distance(b, p, q) > D_ST
    assert contacts(b, out) == set()
    assert smoothing.polyline_length(out) <= smoothing.polyline_length(corners) + 1e-9


def test_contacts_checker_sees_a_corner_graze(contacts: Contacts) -> None:
    # The checkers themselves: a diagonal squeeze between two blocks touches both corners.
    b = blocked_of(".#\n#.")
    assert contacts(b, pts((0, 0), (1, 1))) == {(1, 0), (0, 1)}
    assert contacts(np.zeros((2, 2), dtype=np.bool_), pts((0, 0), (1, 1))) == set()


# --- count_turns and polyline_length ----------------------------------------------------------


@pytest.mark.parametrize(
    ("points", "turns"),
    [
        ([(0, 0)], 0),
        ([(0, 0), (5, 0)], 0),
        ([(0, 0), (2, 0), (5, 0)], 0),  # collinear vertex
        ([(0, 0), (2, 2), (2, 2), (4, 4)], 0),  # repeated point
        ([(0, 0), (0, 0)], 0),
        ([(0, 0), (3, 0), (3, 4)], 1),  # L
        ([(0, 0), (3, 0), (3, 0), (3, 4)], 1),  # L with a repeat at the corner
        ([(0, 0), (1, 1), (2, 0), (3, 1), (4, 0)], 3),  # zig-zag
        ([(0, 0), (1, 2), (2, 0), (3, 2), (4, 0), (5, 2), (6, 0)], 5),
        ([(0, 0), (3, 0), (1, 0)], 1),  # reversal
        ([(0, 0), (2, 0), (0, 0), (2, 0)], 2),
        ([(0, 0), (2, 0), (4, 1), (6, 2), (8, 3)], 1),  # collinear after the turn
        ([(0, 0), (2, 1), (4, 2), (6, 2)], 1),  # (2,1) and (4,2): same direction, no turn
    ],
)
def test_count_turns(points: list[tuple[int, int]], turns: int) -> None:
    assert smoothing.count_turns(pts(*points)) == turns


@pytest.mark.parametrize(
    ("points", "length"),
    [
        ([(0, 0)], 0.0),
        ([(0, 0), (0, 0)], 0.0),
        ([(0, 0), (3, 4)], 5.0),
        ([(0, 0), (3, 4), (3, 0)], 9.0),
        ([(1, 1), (4, 5), (16, 0)], 18.0),
        ([(0, 0), (1, 1)], SQRT2),
        ([(0, 0), (2, 0), (2, 2), (0, 0)], 4 + 2 * SQRT2),
    ],
)
def test_polyline_length(points: list[tuple[int, int]], length: float) -> None:
    assert smoothing.polyline_length(pts(*points)) == length
