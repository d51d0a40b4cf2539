"""Inflation: exact costs on hand-made grids, and what robot-sized plans do with them."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from common.clearance import obstacle_distance
from common.grid import OccupancyGrid
from services.global_planner import smoothing
from services.global_planner.errors import GoalBlocked, StartBlocked
from services.global_planner.inflation import Inflation, inflate
from services.global_planner.planner import IMPROVED, GridPlanner

HALF_DIAGONAL = math.sqrt(2.0) / 2.0  # [cells]
ROBOT = replace(IMPROVED, inflation=Inflation(), radius=0.25)


def pillar_grid() -> np.ndarray:
    """7 x 7 free cells around one blocked centre cell (3, 3)."""
    b = np.zeros((7, 7), dtype=np.bool_)
    b[3, 3] = True
    return b


def test_the_distance_is_the_stacks_obstacle_distance() -> None:
    blocked = np.random.default_rng(5).random((23, 31)) < 0.2
    assert np.array_equal(inflate(blocked, 0.1, 0.25, Inflation()).distance,
                          obstacle_distance(blocked, 0.1))  # fmt: skip


def test_cost_values_around_a_pillar_at_one_metre_cells() -> None:
    params = Inflation(spread=0.75, cost_scaling=3.0)
    cm = inflate(pillar_grid(), 1.0, 0.25, params)
    assert cm.lethal[3, 3]
    assert cm.cost[3, 3] == 1.0
    # 0.293 m from the pillar: clear of a 0.25 m radius, so not lethal, cost exp(-3 * 0.043).
    assert not cm.lethal[3, 2]
    assert cm.cost[3, 2] == pytest.approx(math.exp(-3.0 * (1.0 - HALF_DIAGONAL - 0.25)))
    assert cm.cost[2, 2] == pytest.approx(math.exp(-3.0 * (math.sqrt(2.0) - HALF_DIAGONAL - 0.25)))
    # 1.29 m away: beyond radius + spread = 1.0 m, no cost.
    assert cm.cost[3, 1] == 0.0


def test_lethal_within_the_radius_at_quarter_metre_cells() -> None:
    cm = inflate(pillar_grid(), 0.25, 0.25, Inflation())
    # Beside (0.073 m) and diagonal (0.177 m) cells would put the disc on the pillar.
    assert cm.lethal[3, 2]
    assert cm.lethal[2, 2]
    assert cm.lethal[4, 4]
    assert cm.cost[3, 2] == 1.0
    # Two cells out (0.323 m) the disc clears it.
    assert not cm.lethal[3, 1]
    assert cm.cost[3, 1] == pytest.approx(math.exp(-3.0 * (0.5 - 0.25 * HALF_DIAGONAL - 0.25)))


def test_a_point_robot_has_no_lethal_ring() -> None:
    cm = inflate(pillar_grid(), 1.0, 0.0, Inflation())
    assert np.array_equal(cm.lethal, pillar_grid())


def test_bad_parameters_are_one_line_errors() -> None:
    with pytest.raises(ValueError, match=r"inflation\.spread must be a number >= 0"):
        Inflation(spread=-1.0)
    with pytest.raises(ValueError, match=r"inflation\.cost_weight"):
        Inflation(cost_weight=math.nan)
    with pytest.raises(ValueError, match="radius must be"):
        inflate(pillar_grid(), 1.0, -0.1, Inflation())


def test_margin_cost() -> None:
    assert Inflation(margin=0.3, cost_scaling=3.0).margin_cost == pytest.approx(math.exp(-0.9))
    assert Inflation(margin=1.0, spread=0.75).margin_cost == 0.0


def door_grid(door_rows: range) -> OccupancyGrid:
    """10 m x 6 m at 0.25 m cells, split at column 20 by a wall with a door in ``door_rows``."""
    b = np.zeros((24, 40), dtype=np.bool_)
    b[:, 20] = True
    b[door_rows.start : door_rows.stop, 20] = False
    return OccupancyGrid(b, 0.25)


def crossing_row(points: np.ndarray, column: float) -> float:
    """The row [cells] where the polyline crosses ``column``."""
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        if min(x0, x1) <= column <= max(x0, x1) and x0 != x1:
            return float(y0 + (y1 - y0) * (column - x0) / (x1 - x0))
    raise AssertionError(f"the polyline never crosses column {column}")


def test_a_door_is_passed_through_its_middle() -> None:
    # A 5-cell (1.25 m) door, rows 8-12: its middle is row 10.
    planner = GridPlanner(door_grid(range(8, 13)))
    robot = planner.plan((2, 2), (37, 21), ROBOT)
    assert crossing_row(robot.key_points.astype(float), 20.0) == pytest.approx(10.0, abs=0.5)
    # The point-robot plan shortcuts past the door's corner: over a cell off its middle.
    paper = planner.plan((2, 2), (37, 21), IMPROVED)
    assert crossing_row(paper.key_points.astype(float), 20.0) > 11.0


def test_an_even_door_is_passed_within_half_a_cell_of_its_middle() -> None:
    planner = GridPlanner(door_grid(range(8, 12)))  # 4 cells: the middle is row 9.5
    robot = planner.plan((2, 21), (37, 2), ROBOT)
    assert abs(crossing_row(robot.key_points.astype(float), 20.0) - 9.5) <= 0.5 + 1e-9


def test_robot_sized_shortcuts_keep_the_radius_and_margin_in_a_room() -> None:
    # A 2 m x 3 m pillar in a 15 m x 10 m room: room to pass at 1 m.
    b = np.zeros((40, 60), dtype=np.bool_)
    b[14:26, 26:34] = True
    planner = GridPlanner(OccupancyGrid(b, 0.25))
    params = Inflation()
    cm = planner.costmap(0.25, params)
    res = planner.plan((2, 20), (57, 20), ROBOT)
    pts = res.key_points.astype(float)
    samples = [
        cm.distance[round(y0 + (y1 - y0) * t), round(x0 + (x1 - x0) * t)]
        for (x0, y0), (x1, y1) in itertools.pairwise(pts)
        for t in np.linspace(0.0, 1.0, 101)
    ]
    assert min(samples) >= 0.25 + params.margin
    # The cell path keeps off the lethal ring, and its length is geometric, not the search's g.
    assert not cm.lethal[res.path[:, 1], res.path[:, 0]].any()
    assert res.raw_length == pytest.approx(0.25 * smoothing.polyline_length(res.path))


def test_a_start_or_goal_within_the_radius_of_a_wall() -> None:
    planner = GridPlanner(door_grid(range(8, 13)))
    with pytest.raises(StartBlocked, match="within the robot's radius"):
        planner.plan((19, 2), (37, 21), ROBOT)
    with pytest.raises(GoalBlocked, match="within the robot's radius"):
        planner.plan((2, 2), (21, 2), ROBOT)
    # From a pose the plan starts at the nearest cell the robot may be in, and still begins
    # where the robot stands and ends where asked.
    grid = planner.grid
    start = grid.cell_to_world(19.0, 2.0)
    goal = grid.cell_to_world(21.0, 21.0)
    _, pts = planner.plan_from_pose(start, goal, ROBOT, robot_radius=0.25)
    assert pts[0] == start
    assert pts[-1] == goal


def test_the_paper_variant_is_untouched_by_inflation_parameters() -> None:
    planner = GridPlanner(door_grid(range(8, 13)))
    a = planner.plan((2, 2), (37, 21), IMPROVED)
    b = planner.plan((2, 2), (37, 21), replace(IMPROVED, radius=0.25))  # no inflation: ignored
    assert np.array_equal(a.key_points, b.key_points)
    assert a.raw_length == b.raw_length
