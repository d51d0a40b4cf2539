"""The obstacle layer's test of which scan hits are new, on hand-made grids."""

import numpy as np

from common.grid import OccupancyGrid
from services.map_server.obstacle_layer import unexplained_hits

# 4 x 4 cells of 1 m; (x=1, y=1) blocked, i.e. world [1, 2] x [2, 3].
BLOCKED = np.zeros((4, 4), dtype=np.bool_)
BLOCKED[1, 1] = True
GRID = OccupancyGrid(BLOCKED)


def test_a_hit_on_a_known_wall_is_explained() -> None:
    new, _ = unexplained_hits(np.array([[1.0, 2.5]]), (0.5, 2.5), BLOCKED, GRID)
    assert new.tolist() == [False]


def test_a_beam_grazing_a_known_corner_marks_nothing() -> None:
    # The hit at the corner (2, 2) touches the blocked cell: explained, though a hair beyond it
    # along this beam lies the free cell (2, 2) in map cells.
    new, _ = unexplained_hits(np.array([[2.0, 2.0]]), (3.5, 0.5), BLOCKED, GRID)
    assert new.tolist() == [False]


def test_a_hit_in_free_space_is_new_and_its_cell_lies_beyond_it() -> None:
    free = np.zeros((4, 4), dtype=np.bool_)
    new, cells = unexplained_hits(np.array([[3.0, 0.5]]), (0.5, 0.5), free, GRID)
    assert new.tolist() == [True]
    assert cells.tolist() == [[3, 3]]  # x = 3 (beyond x = 3.0 going east), row 3 is y in [0, 1]


def test_hits_on_the_map_edge_are_explained() -> None:
    free = np.zeros((4, 4), dtype=np.bool_)
    new, _ = unexplained_hits(np.array([[4.0, 1.5], [0.0, 3.5]]), (2.0, 2.0), free, GRID)
    assert new.tolist() == [False, False]
