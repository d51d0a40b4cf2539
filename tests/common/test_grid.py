from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from common.grid import GridError, OccupancyGrid


def make_grid() -> OccupancyGrid:
    # 3 rows x 4 columns; the single blocked cell is the top-right one.
    blocked = np.zeros((3, 4), dtype=np.bool_)
    blocked[0, 3] = True
    return OccupancyGrid(blocked, resolution=0.5, origin=(10.0, 20.0), source="test")


def test_shape_and_rate() -> None:
    grid = make_grid()
    assert (grid.height, grid.width) == (3, 4)
    assert grid.obstacle_rate == pytest.approx(1 / 12)
    assert grid.resolution == 0.5
    assert grid.origin == (10.0, 20.0)
    assert grid.source == "test"


def test_cell_to_world_flips_rows_into_enu() -> None:
    grid = make_grid()
    # Row 2 is the bottom row, so its centre is half a cell above origin_y.
    assert grid.cell_to_world(0, 2) == (10.25, 20.25)
    assert grid.cell_to_world(0, 0) == (10.25, 21.25)
    assert grid.cell_to_world(3, 0) == (11.75, 21.25)
    assert grid.cell_to_world(3, 2) == (11.75, 20.25)
    # Fractional cells: halfway between (0, 0) and (1, 1).
    assert grid.cell_to_world(0.5, 0.5) == (10.5, 21.0)


def test_world_to_cell_inverts_cell_to_world() -> None:
    grid = make_grid()
    for y in range(grid.height):
        for x in range(grid.width):
            assert grid.world_to_cell(*grid.cell_to_world(x, y)) == (x, y)


def test_world_to_cell_edges_and_off_map() -> None:
    grid = make_grid()
    assert grid.world_to_cell(10.0, 20.0) == (0, 2)  # bottom-left corner belongs to the cell
    assert grid.world_to_cell(11.999, 21.499) == (3, 0)
    assert grid.world_to_cell(12.0, 21.5) == (4, -1)  # the far corner is off the map
    assert grid.world_to_cell(9.99, 20.0) == (-1, 2)
    assert grid.world_to_cell(10.0, 19.99) == (0, 3)


def test_off_map_cells_are_blocked() -> None:
    grid = make_grid()
    assert grid.is_blocked(3, 0)
    assert not grid.is_blocked(0, 0)
    for x, y in ((-1, 0), (0, -1), (4, 0), (0, 3)):
        assert not grid.in_bounds(x, y)
        assert grid.is_blocked(x, y)


def test_grid_is_immutable() -> None:
    grid = OccupancyGrid(np.array([[0, 1], [1, 0]]))
    assert grid.blocked.dtype == np.bool_
    assert not grid.blocked.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        grid.blocked[0, 0] = True
    with pytest.raises(dataclasses.FrozenInstanceError):
        grid.resolution = 2.0  # type: ignore[misc]


def test_with_blocked_keeps_placement() -> None:
    grid = make_grid()
    other = grid.with_blocked(np.ones((3, 4), dtype=np.bool_))
    assert other.obstacle_rate == 1.0
    assert (other.resolution, other.origin, other.source) == (0.5, (10.0, 20.0), "test")
    assert grid.obstacle_rate == pytest.approx(1 / 12)
    with pytest.raises(GridError, match=r"shape \(2, 2\) does not match"):
        grid.with_blocked(np.ones((2, 2), dtype=np.bool_))


@pytest.mark.parametrize(
    "blocked", [np.zeros((0, 3), dtype=np.bool_), np.zeros(3, dtype=np.bool_), np.zeros((2, 2, 2))]
)
def test_rejects_bad_shapes(blocked: np.ndarray) -> None:
    with pytest.raises(GridError, match="non-empty 2-D array"):
        OccupancyGrid(blocked)


@pytest.mark.parametrize("resolution", [0.0, -1.0, math.nan, math.inf])
def test_rejects_bad_resolution(resolution: float) -> None:
    with pytest.raises(GridError, match="resolution must be a positive number"):
        OccupancyGrid(np.zeros((2, 2), dtype=np.bool_), resolution=resolution)


def test_rejects_non_finite_origin() -> None:
    with pytest.raises(GridError, match="origin must be finite"):
        OccupancyGrid(np.zeros((2, 2), dtype=np.bool_), origin=(0.0, math.nan))
