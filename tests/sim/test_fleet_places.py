from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest

from common.clearance import obstacle_distance
from common.kinematics import RobotParams
from sim.fleet import ROOM, FleetError, fleet_names, place_fleet
from sim.obstacles import true_grid
from sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "zennav" / "scenarios" / "paper_fusion.yaml"
ROBOT = RobotParams()


def test_names_count_on_from_the_namespace() -> None:
    assert fleet_names("robot0", 3) == ("robot0", "robot1", "robot2")
    assert fleet_names("r7", 2) == ("r7", "r8")
    assert fleet_names("ugv", 2) == ("ugv0", "ugv1")
    with pytest.raises(FleetError):
        fleet_names("robot0", 0)


def test_robot_zero_keeps_the_scenario_and_the_others_are_placed_by_the_rule() -> None:
    sc = load_scenario(PAPER)
    places = place_fleet(sc, ROBOT, fleet_names("robot0", 16))
    assert places[0].start == (*sc.start, sc.start_yaw)
    assert places[0].goal == sc.goal
    points = [p.start[:2] for p in places] + [p.goal for p in places]
    assert min(math.dist(a, b) for a, b in itertools.combinations(points, 2)) >= 4 * ROBOT.radius
    grid = true_grid(sc.grid, sc.unknown)
    dist = obstacle_distance(grid.blocked, grid.resolution)
    diagonal = math.hypot(grid.width * grid.resolution, grid.height * grid.resolution)
    for p in places[1:]:
        for x, y in (p.start[:2], p.goal):
            col, row = grid.world_to_cell(x, y)
            assert dist[row, col] >= ROBOT.radius + ROOM
        assert math.dist(p.start[:2], p.goal) >= diagonal / 3
        facing = math.atan2(p.goal[1] - p.start[1], p.goal[0] - p.start[0])
        assert p.start[2] == pytest.approx(facing)


def test_the_same_seed_gives_the_same_fleet_and_another_seed_another() -> None:
    sc = load_scenario(PAPER)
    names = fleet_names("robot0", 6)
    assert place_fleet(sc, ROBOT, names, seed=3) == place_fleet(sc, ROBOT, names, seed=3)
    assert place_fleet(sc, ROBOT, names, seed=3) != place_fleet(sc, ROBOT, names, seed=4)
    # a larger fleet begins as the smaller one: the places are drawn in the robots' order
    assert place_fleet(sc, ROBOT, names[:3], seed=3) == place_fleet(sc, ROBOT, names, seed=3)[:3]


def test_a_fleet_too_big_for_its_world_is_refused_with_the_room_there_is() -> None:
    sc = load_scenario(PAPER)
    with pytest.raises(FleetError, match=r"room for \d+ robots .* not 200"):
        place_fleet(sc, ROBOT, fleet_names("robot0", 200))
