"""The DWA's static clearance: the known map's distance field and the per-cycle scan window.

Truth is computed by brute force in world metres: a blocked cell is its closed square, off the
map is blocked, and a scan point is a point obstacle.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest

from common.clearance import (
    HALF_DIAGONAL,
    DistanceField,
    known_map_field,
    local_field,
    lookup,
    obstacle_distance,
    segment_clear,
    update_field,
)
from common.grid import OccupancyGrid


def true_distance(grid: OccupancyGrid, x: float, y: float) -> float:
    """[m] from (x, y) to the nearest blocked square or the map's outside (0 inside either)."""
    res = grid.resolution
    x0, y0 = grid.origin
    x1, y1 = x0 + grid.width * res, y0 + grid.height * res
    if not (x0 < x < x1 and y0 < y < y1):
        return 0.0
    best = min(x - x0, x1 - x, y - y0, y1 - y)
    for row, col in np.argwhere(grid.blocked):
        sx0 = x0 + col * res
        sy0 = y0 + (grid.height - 1 - row) * res
        dx = max(sx0 - x, 0.0, x - (sx0 + res))
        dy = max(sy0 - y, 0.0, y - (sy0 + res))
        best = min(best, math.hypot(dx, dy))
    return best


def random_grid(seed: int, shape: tuple[int, int], rate: float) -> npt.NDArray[np.bool_]:
    return np.random.default_rng(seed).random(shape) < rate


# ---------------------------------------------------------------- obstacle_distance


def pillar_grid() -> npt.NDArray[np.bool_]:
    """7 x 7 free cells around one blocked centre cell (3, 3)."""
    b = np.zeros((7, 7), dtype=np.bool_)
    b[3, 3] = True
    return b


def test_distance_is_the_centre_distance_less_half_a_diagonal() -> None:
    d = obstacle_distance(pillar_grid(), resolution=1.0)
    assert d[3, 3] == 0.0
    assert d[3, 2] == pytest.approx(1.0 - HALF_DIAGONAL, abs=1e-12)  # beside the pillar
    assert d[2, 2] == pytest.approx(math.sqrt(2.0) - HALF_DIAGONAL, abs=1e-12)  # its corner
    assert d[3, 1] == pytest.approx(2.0 - HALF_DIAGONAL, abs=1e-12)
    # The map's edge is blocked: a corner cell is one cell from two edges' ring cells.
    assert d[0, 0] == pytest.approx(1.0 - HALF_DIAGONAL, abs=1e-12)


def test_distance_scales_with_the_resolution() -> None:
    d = obstacle_distance(pillar_grid(), resolution=0.25)
    assert d[3, 2] == pytest.approx(0.25 * (1.0 - HALF_DIAGONAL), abs=1e-12)


def test_the_distance_is_a_lower_bound_from_each_cell_centre_at_most_half_a_diagonal_low() -> None:
    grid = OccupancyGrid(random_grid(11, (9, 12), 0.2), 0.5)
    d = obstacle_distance(grid.blocked, grid.resolution)
    for row in range(grid.height):
        for col in range(grid.width):
            truth = true_distance(grid, *grid.cell_to_world(col, row))
            assert d[row, col] <= truth + 1e-12
            assert d[row, col] >= truth - HALF_DIAGONAL * grid.resolution - 1e-12


# ---------------------------------------------------------------- known_map_field


CASES = [(1, 1.0, (0.0, 0.0), 0.25), (2, 0.5, (1.0, -2.0), 0.125), (3, 1.0, (-3.5, 2.25), 0.2)]


def field_errors(
    seed: int, res: float, origin: tuple[float, float], fine: float
) -> tuple[float, npt.NDArray[np.float64]]:
    """(fine resolution, field - true distance) at 1500 random points of a random 7 x 5 map
    and its 1 m margin."""
    grid = OccupancyGrid(random_grid(seed, (5, 7), 0.3), res, origin)
    assert grid.blocked.any()
    assert not grid.blocked.all()
    margin = 1.0
    f = known_map_field(grid, resolution=fine, margin=margin)
    rng = np.random.default_rng(100 + seed)
    x0, y0 = origin
    xs = rng.uniform(x0 - margin, x0 + grid.width * res + margin, 1500)
    ys = rng.uniform(y0 - margin, y0 + grid.height * res + margin, 1500)
    err = [f.at(x, y) - true_distance(grid, x, y) for x, y in zip(xs, ys, strict=True)]
    return f.resolution, np.array(err)


def test_at_reads_the_cell_under_a_point_and_zero_outside() -> None:
    values = np.array([[1.0, 2.0], [3.0, 4.0]], dtype=np.float32)  # row 0 south
    f = DistanceField(values, (10.0, 20.0), 0.5)
    assert f.at(10.1, 20.1) == 1.0
    assert f.at(10.6, 20.1) == 2.0
    assert f.at(10.1, 20.6) == 3.0
    assert f.at(10.99, 20.99) == 4.0
    for x, y in [(9.99, 20.1), (11.0, 20.1), (10.1, 19.99), (10.1, 21.0)]:
        assert f.at(x, y) == 0.0
    assert f.at(10.6, 20.6) == lookup(values, 10.0, 20.0, 0.5, 10.6, 20.6)


@pytest.mark.parametrize(("seed", "res", "origin", "fine"), CASES)
def test_known_field_is_a_lower_bound(
    seed: int, res: float, origin: tuple[float, float], fine: float
) -> None:
    _, err = field_errors(seed, res, origin, fine)
    assert err.max() <= 1e-6


@pytest.mark.parametrize(("seed", "res", "origin", "fine"), CASES)
def test_known_field_is_within_a_cell_of_the_true_distance(
    seed: int, res: float, origin: tuple[float, float], fine: float
) -> None:
    """What does hold today: never more than sqrt(2) - 1 fine cells high (see the xfail
    above) and never much more than a fine cell (plus a diagonal) low."""
    fine_res, err = field_errors(seed, res, origin, fine)
    assert fine_res == fine
    assert err.max() <= (math.sqrt(2.0) - 1.0) * fine_res + 1e-6
    assert err.min() >= -2.2 * fine_res


def test_known_field_resolution_divides_the_cell() -> None:
    grid = OccupancyGrid(np.zeros((2, 2), dtype=np.bool_), 1.0)
    assert known_map_field(grid, resolution=0.3).resolution == 0.25  # 1 / ceil(1 / 0.3)
    assert known_map_field(grid, resolution=0.25).resolution == 0.25
    assert known_map_field(grid, resolution=2.0).resolution == 1.0  # never coarser than a cell


def test_known_field_layout_row_zero_is_south() -> None:
    # one blocked cell in the map's top-left corner (row 0, column 0): the north-west
    blocked = np.zeros((4, 4), dtype=np.bool_)
    blocked[0, 0] = True
    grid = OccupancyGrid(blocked, 1.0, (10.0, 20.0))
    f = known_map_field(grid, resolution=0.25, margin=1.0)
    assert f.origin == (9.0, 19.0)
    assert f.values.shape == (4 * 4 + 8, 4 * 4 + 8)
    assert f.at(10.5, 23.5) == 0.0  # inside the blocked cell
    assert f.at(10.5, 20.5) > 0.0  # its mirror image in the south is free
    np.testing.assert_array_equal(f.values[::-1, :][4:8, 4:8], 0.0)  # rows flipped: the cell


def test_off_map_counts_as_blocked() -> None:
    grid = OccupancyGrid(np.zeros((6, 6), dtype=np.bool_), 1.0)
    f = known_map_field(grid, resolution=0.125, margin=1.0)
    for x, y in [(-0.3, 3.0), (6.2, 3.0), (3.0, -0.01), (3.0, 6.5), (-0.5, -0.5)]:
        assert f.at(x, y) == 0.0
    # beyond the margin, outside the field altogether: 0 as well
    assert f.at(-5.0, 3.0) == 0.0
    # 0.5 m in from the west edge of an empty map
    assert 0.5 - 1.75 * 0.125 <= f.at(0.5, 3.0) <= 0.5
    # the centre: 3 m from every edge
    assert 3.0 - 1.75 * 0.125 <= f.at(3.0, 3.0) <= 3.0


# ---------------------------------------------------------------- local_field


def empty_known(size: int = 12, fine: float = 0.125) -> tuple[OccupancyGrid, DistanceField]:
    grid = OccupancyGrid(np.zeros((size, size), dtype=np.bool_), 1.0)
    return grid, known_map_field(grid, resolution=fine, margin=1.0)


def test_local_field_stamps_scan_points() -> None:
    _, known = empty_known()
    reach = 1.0
    p = (6.3, 5.8)
    fld, stamped = local_field(known, (6.0, 6.0), 2.0, np.array([p]), reach)
    assert stamped == 1
    res = fld.resolution
    assert res == known.resolution
    rng = np.random.default_rng(7)
    for x, y in rng.uniform(4.0, 8.0, (2000, 2)):
        truth = min(math.hypot(x - p[0], y - p[1]), reach)  # the map edges are >= 2 m away
        got = fld.at(x, y)
        assert got <= truth + 1e-6, (x, y)
        assert got >= truth - 1.5 * res, (x, y)
    assert fld.at(*p) == 0.0


def test_local_field_window_placement() -> None:
    _, known = empty_known()
    fld, _ = local_field(known, (6.0, 6.0), 2.0, np.zeros((0, 2)), 1.0)
    res = known.resolution
    size = math.ceil(4.0 / res) + 1
    assert fld.values.shape == (size, size)
    ox, oy = fld.origin
    assert ox <= 4.0 < ox + res
    assert oy <= 4.0 < oy + res
    assert ox + size * res >= 8.0
    # the window's cells hold the known field's values (capped at reach)
    for x, y in [(4.1, 4.1), (6.0, 6.0), (7.9, 5.3)]:
        assert fld.at(x, y) == min(known.at(x, y), np.float32(1.0))


def test_local_field_values_are_capped_at_reach() -> None:
    _, known = empty_known(20)
    for reach in (0.6, 1.5):
        fld, _ = local_field(known, (10.0, 10.0), 3.0, np.zeros((0, 2)), reach)
        assert fld.values.max() == np.float32(reach)
        assert (fld.values == np.float32(reach)).all()  # nothing within reach of the window
        fld, _ = local_field(known, (10.0, 10.0), 3.0, np.array([[10.0, 10.0]]), reach)
        assert fld.values.max() == np.float32(reach)
        assert fld.values.min() == 0.0


def test_points_on_known_walls_are_not_counted() -> None:
    blocked = np.zeros((12, 12), dtype=np.bool_)
    blocked[5, 6] = True  # the cell [6, 7] x [6, 7] in world metres
    grid = OccupancyGrid(blocked, 1.0)
    known = known_map_field(grid, resolution=0.125, margin=1.0)
    assert known.at(6.5, 6.5) == 0.0
    base, n0 = local_field(known, (6.0, 6.0), 2.0, np.zeros((0, 2)), 1.0)
    assert n0 == 0
    on_wall = np.array([[6.5, 6.5], [6.25, 6.9]])
    fld, n = local_field(known, (6.0, 6.0), 2.0, on_wall, 1.0)
    assert n == 0
    np.testing.assert_array_equal(fld.values, base.values)
    free = np.array([[6.5, 6.5], [4.5, 4.5], [6.25, 6.9]])
    fld, n = local_field(known, (6.0, 6.0), 2.0, free, 1.0)
    assert n == 1
    assert fld.at(4.5, 4.5) == 0.0


def test_points_far_outside_the_window_are_ignored_near_ones_stamped() -> None:
    _, known = empty_known(20)
    reach = 1.0
    far = np.array([[10.0, 16.0]])  # 4 m beyond a window that ends at y = 12
    base, _ = local_field(known, (10.0, 10.0), 2.0, np.zeros((0, 2)), reach)
    fld, n = local_field(known, (10.0, 10.0), 2.0, far, reach)
    assert n == 0
    np.testing.assert_array_equal(fld.values, base.values)
    near = np.array([[10.0, 12.5]])  # just north of the window, within reach of its edge
    fld, n = local_field(known, (10.0, 10.0), 2.0, near, reach)
    assert n == 1
    got = fld.at(10.0, 11.95)
    assert 0.55 - 1.5 * fld.resolution <= got <= 0.55


def test_local_field_outside_the_known_field_is_blocked() -> None:
    grid, known = empty_known(6)
    # a window around the map's corner: reaches past the known field's 1 m margin
    fld, _ = local_field(known, (0.0, 0.0), 2.5, np.zeros((0, 2)), 1.0)
    assert fld.at(-2.0, -2.0) == 0.0  # outside the known field
    assert fld.at(-0.5, 1.0) == 0.0  # off the map, inside the margin
    assert fld.at(1.5, 1.5) > 0.0
    assert true_distance(grid, 1.5, 1.5) == 1.5


def test_segment_clear_sweeps_a_disc_along_the_segment() -> None:
    # a wall filling x >= 2 m; each cell holds its east edge's distance to it (a lower bound)
    res = 0.125
    n = 64
    east = (np.arange(n) + 1) * res
    values = np.tile(np.maximum(2.0 - east, 0.0), (n, 1)).astype(np.float32)
    f = DistanceField(values, (0.0, 0.0), res)
    assert segment_clear(f, (0.5, 1.0), (1.5, 6.0), 0.375)  # 1.5 + 0.375 is 0.125 short of it
    assert not segment_clear(f, (0.5, 1.0), (1.75, 6.0), 0.375)  # the far end touches it
    assert not segment_clear(f, (1.75, 1.0), (0.5, 6.0), 0.375)  # so does the near end
    assert segment_clear(f, (1.0, 1.0), (1.0, 1.0), 0.5)  # a point
    assert not segment_clear(f, (1.0, 1.0), (1.0, 9.0), 0.5)  # off the window is blocked


# ---------------------------------------------------------------- update_field


def _random_grid(rng: np.random.Generator, h: int, w: int, res: float) -> OccupancyGrid:
    return OccupancyGrid(rng.random((h, w)) < 0.2, res, (-1.5, 2.0))


@pytest.mark.parametrize("res", [1.0, 0.25])
@pytest.mark.parametrize("seed", range(6))
def test_update_field_equals_the_full_field_up_to_the_cap(seed: int, res: float) -> None:
    rng = np.random.default_rng(seed)
    grid = _random_grid(rng, 14, 19, res)
    field = known_map_field(grid)
    blocked = grid.blocked.copy()
    for _ in range(int(rng.integers(1, 5))):  # marks and clearings, some near the edge
        y, x = int(rng.integers(0, 14)), int(rng.integers(0, 19))
        blocked[y, x] = not blocked[y, x]
    new = grid.with_blocked(blocked)
    cap = 0.6
    updated = update_field(field, grid.blocked, new, cap)
    full = known_map_field(new)
    assert updated.origin == full.origin
    assert updated.resolution == full.resolution
    assert np.array_equal(np.minimum(updated.values, cap), np.minimum(full.values, cap))
    # a reader asking "at least r of room?" for r <= cap gets the same answer everywhere
    for r in (0.1, 0.25, cap):
        assert np.array_equal(updated.values >= r, full.values >= r)


def test_update_field_without_a_change_is_the_same_field() -> None:
    grid = _random_grid(np.random.default_rng(1), 8, 8, 1.0)
    field = known_map_field(grid)
    assert update_field(field, grid.blocked, grid, 0.6) is field


def test_update_field_of_another_map_shape_is_a_full_recompute() -> None:
    rng = np.random.default_rng(2)
    small, big = _random_grid(rng, 8, 8, 1.0), _random_grid(rng, 9, 8, 1.0)
    got = update_field(known_map_field(small), small.blocked, big, 0.6)
    assert np.array_equal(got.values, known_map_field(big).values)
