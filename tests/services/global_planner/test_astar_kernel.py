"""The compiled A* kernel on small hand-made grids: move masks, padding, status, exact lengths."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest

from common.maps import parse_ascii_grid
from services.global_planner import astar

SQRT2 = math.sqrt(2.0)
# Step k of a move mask, as the kernel documents it: orthogonals first, then diagonals.
STEPS = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]


def grid(text: str) -> npt.NDArray[np.bool_]:
    return parse_ascii_grid(text).grid.blocked


def node(blocked: npt.NDArray[np.bool_], x: int, y: int) -> int:
    return (y + 1) * (blocked.shape[1] + 2) + (x + 1)


def mask_at(blocked: npt.NDArray[np.bool_], x: int, y: int, corner_cutting: bool) -> int:
    return int(astar.move_masks(blocked, corner_cutting)[node(blocked, x, y)])


def bits(*steps: tuple[int, int]) -> int:
    return sum(1 << STEPS.index(s) for s in steps)


@dataclass
class Search:
    status: int
    expanded: int
    generated: int
    length: float
    path: npt.NDArray[np.int64] | None


def run(
    blocked: npt.NDArray[np.bool_],
    start: tuple[int, int],
    goal: tuple[int, int],
    *,
    corner_cutting: bool = False,
    heuristic: int = astar.OCTILE,
    weight: float = 1.0,
    ws: astar.Workspace | None = None,
    cancel: bool = False,
) -> Search:
    moves = astar.move_masks(blocked, corner_cutting)
    stride = blocked.shape[1] + 2
    if ws is None:
        ws = astar.Workspace.for_size((blocked.shape[0] + 2) * stride)
    s, g = node(blocked, *start), node(blocked, *goal)
    flag = np.array([1 if cancel else 0], dtype=np.uint8)
    buffers = (ws.g, ws.parent, ws.state, ws.heap_pos, ws.next_id(), flag, astar.NO_COST, 0.0)
    status, expanded, generated = astar.search(moves, stride, s, g, heuristic, weight, *buffers)
    if status != astar.FOUND:
        return Search(status, expanded, generated, math.nan, None)
    path = astar.trace_path(ws.parent, stride, g)
    return Search(status, expanded, generated, float(ws.g[g]), path)


def reference_masks(blocked: npt.NDArray[np.bool_], corner_cutting: bool) -> npt.NDArray[np.uint8]:
    """The move rule written out cell by cell, without array shifts."""
    h, w = blocked.shape

    def free(x: int, y: int) -> bool:
        return 0 <= x < w and 0 <= y < h and not blocked[y, x]

    out = np.zeros((h + 2) * (w + 2), dtype=np.uint8)
    for y in range(h):
        for x in range(w):
            if not free(x, y):
                continue
            m = 0
            for k, (dx, dy) in enumerate(STEPS):
                ok = free(x + dx, y + dy)
                if k >= 4 and not corner_cutting:
                    ok = ok and free(x + dx, y) and free(x, y + dy)
                m |= int(ok) << k
            out[node(blocked, x, y)] = m
    return out


# --- move masks -------------------------------------------------------------------------------


def test_step_order_is_the_documented_one() -> None:
    assert list(zip(astar._DX.tolist(), astar._DY.tolist(), strict=True)) == STEPS


def test_diagonal_between_two_blocked_orthogonals_only_with_corner_cutting() -> None:
    b = grid(".#.\n#..\n...")
    assert mask_at(b, 0, 0, corner_cutting=True) == bits((1, 1))
    assert mask_at(b, 0, 0, corner_cutting=False) == 0
    # and the reverse step, from (1, 1) back up-left
    full = bits((1, 0), (0, 1), (1, 1))
    assert mask_at(b, 1, 1, corner_cutting=True) == full | bits((-1, 1), (1, -1), (-1, -1))
    # (1,1)->(2,0) passes (1,0) blocked; (1,1)->(0,2) passes (0,1) blocked: both forbidden
    assert mask_at(b, 1, 1, corner_cutting=False) == full


def test_diagonal_past_one_blocked_orthogonal_is_forbidden_without_corner_cutting() -> None:
    b = grid(".#.\n...\n...")
    assert mask_at(b, 0, 0, corner_cutting=True) == bits((0, 1), (1, 1))
    assert mask_at(b, 0, 0, corner_cutting=False) == bits((0, 1))
    # the cell below the wall: its two upward diagonals each pass (1, 0)
    assert mask_at(b, 1, 1, corner_cutting=False) == bits((1, 0), (-1, 0), (0, 1), (1, 1), (-1, 1))
    assert mask_at(b, 1, 1, corner_cutting=True) == bits(
        (1, 0), (-1, 0), (0, 1), (1, 1), (-1, 1), (1, -1), (-1, -1)
    )


def test_blocked_cells_have_no_moves_and_no_move_enters_them() -> None:
    b = grid("...\n.#.\n...")
    for cutting in (False, True):
        assert mask_at(b, 1, 1, cutting) == 0
    assert mask_at(b, 0, 1, False) == bits((0, 1), (0, -1))  # only down and up
    assert mask_at(b, 0, 1, True) == bits((0, 1), (0, -1), (1, 1), (1, -1))  # past the corners
    # the corner cell reaches its two free orthogonals; its diagonal (1, 1) is blocked
    assert mask_at(b, 0, 0, True) == bits((1, 0), (0, 1))


@pytest.mark.parametrize("corner_cutting", [False, True])
def test_padding_ring_no_move_leaves_the_map(corner_cutting: bool) -> None:
    h, w = 4, 6
    b = np.zeros((h, w), dtype=np.bool_)
    masks = astar.move_masks(b, corner_cutting).reshape(h + 2, w + 2)
    # the ring itself has no moves
    assert not masks[0].any()
    assert not masks[-1].any()
    assert not masks[:, 0].any()
    assert not masks[:, -1].any()
    for y in range(h):
        for x in range(w):
            m = int(masks[y + 1, x + 1])
            for k, (dx, dy) in enumerate(STEPS):
                assert bool(m >> k & 1) == (0 <= x + dx < w and 0 <= y + dy < h), (x, y, k)
    assert int(masks[1, 1]) == bits((1, 0), (0, 1), (1, 1))  # top-left: 3 moves
    assert int(masks[2, 2]) == 0xFF  # an inner cell: all 8


def test_pad_blocked_is_a_ring_of_ones() -> None:
    b = grid("..#\n#..")
    p = astar.pad_blocked(b).reshape(4, 5)
    assert p.dtype == np.uint8
    expected = np.array(
        [[1, 1, 1, 1, 1], [1, 0, 0, 1, 1], [1, 1, 0, 0, 1], [1, 1, 1, 1, 1]], dtype=np.uint8
    )
    np.testing.assert_array_equal(p, expected)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("corner_cutting", [False, True])
def test_masks_match_a_cell_by_cell_reference(seed: int, corner_cutting: bool) -> None:
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 9)), int(rng.integers(1, 9))
    b = rng.random((h, w)) < 0.35
    np.testing.assert_array_equal(
        astar.move_masks(b, corner_cutting), reference_masks(b, corner_cutting)
    )


# --- search -----------------------------------------------------------------------------------


def test_status_codes_are_distinct_constants() -> None:
    assert (astar.FOUND, astar.NO_PATH, astar.CANCELLED) == (0, 1, 2)


@pytest.mark.parametrize("heuristic", [astar.OCTILE, astar.EUCLIDEAN])
def test_empty_5x5_corner_to_corner(heuristic: int) -> None:
    b = np.zeros((5, 5), dtype=np.bool_)
    r = run(b, (0, 0), (4, 4), heuristic=heuristic)
    assert r.status == astar.FOUND
    assert r.length == pytest.approx(4 * SQRT2, abs=1e-12)
    assert r.path is not None
    np.testing.assert_array_equal(r.path, [[i, i] for i in range(5)])
    assert r.generated >= r.expanded


def test_start_equals_goal() -> None:
    b = np.zeros((3, 3), dtype=np.bool_)
    r = run(b, (1, 1), (1, 1))
    assert (r.status, r.expanded, r.generated, r.length) == (astar.FOUND, 1, 1, 0.0)
    assert r.path is not None
    np.testing.assert_array_equal(r.path, [[1, 1]])


def test_single_cell_map() -> None:
    r = run(np.zeros((1, 1), dtype=np.bool_), (0, 0), (0, 0))
    assert (r.status, r.length) == (astar.FOUND, 0.0)


def test_straight_line_costs_one_per_step() -> None:
    b = np.zeros((1, 7), dtype=np.bool_)
    r = run(b, (6, 0), (0, 0))
    assert r.length == 6.0
    assert r.path is not None
    np.testing.assert_array_equal(r.path[:, 0], [6, 5, 4, 3, 2, 1, 0])


# A wall across row 2 with its only gap at the right edge, start top-left, goal bottom-left.
WALL = """
.....
.....
####.
.....
.....
"""


def test_wall_detour_without_corner_cutting() -> None:
    # (0,0)->(4,1): 3 straight + 1 diagonal; (4,1)->(4,3) through the gap: 2 straight (no
    # diagonal may enter or leave the gap, (3,2) is blocked); (4,3)->(0,4): 3 + 1 diagonal.
    r = run(grid(WALL), (0, 0), (0, 4))
    assert r.status == astar.FOUND
    assert r.length == pytest.approx(8 + 2 * SQRT2, abs=1e-12)
    assert r.path is not None
    assert [4, 2] in r.path.tolist()
    assert [4, 1] in r.path.tolist()
    assert [4, 3] in r.path.tolist()


def test_wall_detour_with_corner_cutting_is_shorter() -> None:
    # (0,0)->(3,1): 2 + sqrt2; then (3,1)->(4,2)->(3,3) diagonally past the wall's end
    # corners: 2 sqrt2; (3,3)->(0,4): 2 + sqrt2.
    r = run(grid(WALL), (0, 0), (0, 4), corner_cutting=True)
    assert r.length == pytest.approx(4 + 4 * SQRT2, abs=1e-12)
    assert r.path is not None
    i = r.path.tolist().index([4, 2])
    assert r.path[i - 1].tolist() == [3, 1]
    assert r.path[i + 1].tolist() == [3, 3]


def test_diagonal_gap_between_two_blocks() -> None:
    # The only way from the top-left room to the bottom-right one is the diagonal squeeze
    # (1,1)->(2,2) between the blocked (2,1) and (1,2).
    b = grid("..#\n..#\n##.")
    assert run(b, (0, 0), (2, 2)).status == astar.NO_PATH
    r = run(b, (0, 0), (2, 2), corner_cutting=True)
    assert r.status == astar.FOUND
    assert r.length == pytest.approx(2 * SQRT2, abs=1e-12)


def test_no_path_explores_the_whole_component() -> None:
    b = grid("...#.\n...#.\n...#.")
    r = run(b, (0, 0), (4, 2))
    assert r.status == astar.NO_PATH
    assert r.expanded == 9  # the 3 x 3 room, each cell once
    assert r.generated >= 9  # every cell pushed once, plus any improved g (decrease-key)
    corridor = run(grid("...#."), (0, 0), (4, 0))
    assert (corridor.status, corridor.expanded, corridor.generated) == (astar.NO_PATH, 3, 3)


def test_goal_enclosed_diagonally_is_reachable_only_with_corner_cutting() -> None:
    # The free centre (2, 2) is walled in orthogonally; only its diagonals lead in.
    b = grid(".....\n..#..\n.#.#.\n..#..\n.....")
    assert run(b, (0, 0), (2, 2)).status == astar.NO_PATH
    r = run(b, (0, 0), (2, 2), corner_cutting=True)
    assert r.status == astar.FOUND
    assert r.length == pytest.approx(2 * SQRT2, abs=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_generated_at_least_expanded_and_octile_equals_euclidean(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    b = rng.random((12, 15)) < 0.3
    free = np.argwhere(~b)
    (sy, sx), (gy, gx) = free[0], free[-1]
    results = [run(b, (int(sx), int(sy)), (int(gx), int(gy)), heuristic=h) for h in (0, 1)]
    for r in results:
        assert r.generated >= r.expanded >= 1
    assert results[0].status == results[1].status
    if results[0].status == astar.FOUND:
        assert results[0].length == pytest.approx(results[1].length, abs=1e-9)


def test_weighted_search_is_bounded_suboptimal() -> None:
    b = grid(WALL)
    exact = run(b, (0, 0), (0, 4)).length
    for w in (1.0, 1.27, 1.5, 3.0):
        r = run(b, (0, 0), (0, 4), weight=w, heuristic=astar.EUCLIDEAN)
        assert exact - 1e-9 <= r.length <= w * exact + 1e-9


def test_path_steps_are_allowed_moves() -> None:
    b = grid(WALL)
    for cutting in (False, True):
        r = run(b, (0, 0), (0, 4), corner_cutting=cutting)
        assert r.path is not None
        masks = astar.move_masks(b, cutting)
        for (x0, y0), (x1, y1) in zip(r.path[:-1].tolist(), r.path[1:].tolist(), strict=True):
            k = STEPS.index((x1 - x0, y1 - y0))
            assert masks[node(b, x0, y0)] >> k & 1
        steps = np.abs(np.diff(r.path, axis=0)).sum(axis=1)
        cost = float(np.sum(np.where(steps == 2, SQRT2, 1.0)))
        assert r.length == pytest.approx(cost, abs=1e-12)


# --- workspace reuse and cancellation ---------------------------------------------------------


def test_workspace_reuse_gives_identical_results() -> None:
    rng = np.random.default_rng(7)
    b = rng.random((30, 40)) < 0.3
    free = [(int(x), int(y)) for y, x in np.argwhere(~b)]
    queries = [(free[int(i)], free[int(j)]) for i, j in rng.integers(0, len(free), (60, 2))]
    shared = astar.Workspace.for_size(32 * 42)
    for n, (s, g) in enumerate(queries, start=1):
        for cutting in (False, True):
            fresh = run(b, s, g, corner_cutting=cutting)
            reused = run(b, s, g, corner_cutting=cutting, ws=shared)
            assert (reused.status, reused.expanded, reused.generated) == (
                fresh.status,
                fresh.expanded,
                fresh.generated,
            )
            if fresh.status == astar.FOUND:
                assert reused.length == fresh.length
                assert reused.path is not None
                assert fresh.path is not None
                np.testing.assert_array_equal(reused.path, fresh.path)
        assert shared.search_id == 2 * n


def test_search_id_wraps_and_clears_the_state() -> None:
    b = grid(WALL)
    ws = astar.Workspace.for_size(7 * 7)
    before = run(b, (0, 0), (0, 4), ws=ws)
    ws.search_id = 2**30 - 2  # the next id would overflow 2 * id + 1 in int32
    after = run(b, (0, 0), (0, 4), ws=ws)
    assert ws.search_id == 1
    assert (after.status, after.expanded, after.generated, after.length) == (
        before.status,
        before.expanded,
        before.generated,
        before.length,
    )


def test_closed_mask_is_the_latest_search_only() -> None:
    b = np.zeros((3, 6), dtype=np.bool_)
    ws = astar.Workspace.for_size(5 * 8)
    run(b, (0, 1), (5, 1), ws=ws)
    first = ws.closed_mask(3, 6)
    assert first.shape == (3, 6)
    assert first[1].all()  # the straight row was expanded
    r = run(b, (0, 0), (0, 0), ws=ws)
    second = ws.closed_mask(3, 6)
    assert r.expanded == 1
    assert second.sum() == 1
    assert second[0, 0]


BIG = 300


def test_cancel_flag_set_before_a_long_search_returns_cancelled() -> None:
    b = np.zeros((BIG, BIG), dtype=np.bool_)
    b[:, BIG // 2] = True  # a full wall: the goal is unreachable, the search would fill half
    r = run(b, (0, 0), (BIG - 1, BIG - 1), cancel=True)
    assert r.status == astar.CANCELLED
    assert r.expanded == astar._CANCEL_CHECK_EVERY  # the flag is read every 4096 expansions
    assert r.generated >= r.expanded
    uncancelled = run(b, (0, 0), (BIG - 1, BIG - 1))
    assert uncancelled.status == astar.NO_PATH
    assert uncancelled.expanded == BIG * (BIG // 2)


def test_cancel_flag_on_an_empty_big_grid_with_a_long_euclidean_search() -> None:
    # Euclidean under-estimates off the diagonal, so this query expands ~26 000 nodes.
    b = np.zeros((BIG, BIG), dtype=np.bool_)
    r = run(b, (0, 0), (BIG - 1, BIG // 2), heuristic=astar.EUCLIDEAN, cancel=True)
    assert r.status == astar.CANCELLED
    done = run(b, (0, 0), (BIG - 1, BIG // 2), heuristic=astar.EUCLIDEAN)
    assert done.status == astar.FOUND
    assert done.expanded > astar._CANCEL_CHECK_EVERY
    assert done.length == pytest.approx(150 * SQRT2 + 149, abs=1e-9)
