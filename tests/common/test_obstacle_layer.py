"""The obstacle layer's test of which scan hits are new, on hand-made grids."""

import numpy as np

from common.grid import OccupancyGrid
from common.obstacle_layer import unexplained_hits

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


def test_clearing_frees_the_cells_a_beam_passed_through() -> None:
    from common.obstacle_layer import clear_along_beams

    known = np.zeros((4, 4), dtype=np.bool_)
    sensed = known.copy()
    sensed[3, 1] = True  # world [1, 2] x [0, 1]: marked earlier, now gone
    sensed[3, 3] = True  # world [3, 4] x [0, 1]: the beam ends on it
    freed = clear_along_beams(
        sensed, known, (0.5, 0.5), np.array([[3.0, 0.5]]), np.array([True]), GRID
    )
    assert freed == 1
    assert not sensed[3, 1]
    assert sensed[3, 3]  # the hit's own cell stays


def test_clearing_never_frees_the_known_map_nor_beyond_a_miss() -> None:
    from common.obstacle_layer import clear_along_beams

    known = np.zeros((4, 4), dtype=np.bool_)
    known[3, 2] = True
    sensed = known.copy()
    sensed[0, 0] = True  # off the beam
    freed = clear_along_beams(
        sensed, known, (0.5, 0.5), np.array([[2.2, 0.5]]), np.array([False]), GRID
    )
    assert freed == 0
    assert sensed[3, 2]
    assert sensed[0, 0]
