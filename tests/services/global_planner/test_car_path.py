"""services.global_planner.car_path: key points joined by arcs a car can turn, checked against
the clearance; exact geometry on hand-made corners, then the paper's scenario."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from common.clearance import known_map_field
from services.global_planner.car_path import CarPathConfig, car_path, fillet, turn_to
from services.global_planner.config import GlobalPlannerConfig
from services.global_planner.planner import IMPROVED, GridPlanner, for_costmap
from sim.scenario import load_scenario

SCENARIO = Path(__file__).parents[3] / "zennav" / "scenarios" / "paper_fusion.yaml"


def open_ground(points: np.ndarray) -> np.ndarray:
    return np.full(len(points), 10.0)


def headings(poses: np.ndarray) -> np.ndarray:
    d = np.diff(poses, axis=0)
    return np.arctan2(d[:, 1], d[:, 0])


def curvature(poses: np.ndarray) -> float:
    """[1/m] the largest heading change per metre between successive samples (chords: a
    hair above the arc's own)."""
    h = headings(poses)
    turn = np.abs(np.angle(np.exp(1j * np.diff(h))))
    step = np.hypot(*np.diff(poses, axis=0).T)[1:]
    return float((turn / step).max())


def test_a_right_angle_gets_the_preferred_arc_tangent_to_both_legs() -> None:
    arc = fillet((0.0, 0.0), (5.0, 0.0), (5.0, 5.0), 1.5, 5.0, 2.5)
    assert arc is not None
    assert (arc.cx, arc.cy) == pytest.approx((3.5, 1.5))  # left turn: centre to the left
    assert arc.at(0.0) == pytest.approx((3.5, 0.0))  # R tan(45 deg) before the corner
    assert arc.at(1.0) == pytest.approx((5.0, 1.5))  # and after it
    assert arc.sweep == pytest.approx(math.pi / 2)
    assert arc.length == pytest.approx(1.5 * math.pi / 2)


def test_a_fillet_that_needs_more_leg_than_there_is_is_refused() -> None:
    assert fillet((0.0, 0.0), (5.0, 0.0), (5.0, 5.0), 1.5, 5.0, 1.4) is None
    assert fillet((0.0, 0.0), (1.0, 0.0), (5.0, 0.0), 1.0, 9.0, 9.0) is None  # straight on


def test_a_right_turn_puts_the_centre_on_the_right() -> None:
    arc = fillet((0.0, 0.0), (5.0, 0.0), (5.0, -5.0), 1.0, 5.0, 5.0)
    assert arc is not None
    assert (arc.cx, arc.cy) == pytest.approx((4.0, -1.0))
    assert arc.sweep == pytest.approx(-math.pi / 2)


def test_turn_to_ends_facing_the_target() -> None:
    arc = turn_to((0.0, 0.0), 0.0, (0.0, 5.0), 1.0, 1.0)  # facing east, target north
    assert arc is not None
    end = arc.at(1.0)
    a = arc.start + arc.sweep
    tangent = np.sign(arc.sweep) * np.array([-math.sin(a), math.cos(a)])  # direction of travel
    to_target = np.subtract((0.0, 5.0), end)
    cross = tangent[0] * to_target[1] - tangent[1] * to_target[0]
    assert cross == pytest.approx(0.0, abs=1e-9)
    assert np.dot(tangent, to_target) > 0
    assert turn_to((0.0, 0.0), 0.0, (0.0, 1.5), 1.0, 1.0) is None  # inside its circle


def test_the_route_keeps_every_key_point_and_the_car_curvature() -> None:
    kps = [(0.0, 0.0), (6.0, 0.0), (6.0, 6.0), (12.0, 6.0)]
    route = car_path(kps, 0.0, 1.0, 0.25, open_ground, 0.05)
    assert [a.radius for a in route.arcs] == pytest.approx([1.5, 1.5])  # the preferred
    assert route.corners == ()
    assert tuple(route.key_points[0]) == (0.0, 0.0)
    assert tuple(route.key_points[-1]) == (12.0, 6.0)
    assert tuple(route.poses[-1]) == pytest.approx((12.0, 6.0))
    assert curvature(route.poses) <= 1.001 / 1.5
    # Two quarter arcs instead of two corners: shorter by 2 (2R - R pi / 2).
    assert route.length == pytest.approx(18.0 - 2 * (3.0 - 1.5 * math.pi / 2))
    # Key points: start, each tangent-in point, the arcs in steps of at most 45 deg, the goal.
    assert len(route.key_points) == 1 + 2 * (1 + 2) + 1


def test_short_legs_shrink_the_arc_and_a_leg_too_short_for_any_keeps_the_corner() -> None:
    # 2.2 m legs. The first corner may use half the shared leg, 1.1 m: of the radii tried
    # (1.5, 1.33, 1.17, 1.0 m) a 90 deg turn fits 1.0. The second takes the 1.2 m left of it
    # and its own last leg: 1.17.
    kps = [(0.0, 0.0), (2.2, 0.0), (2.2, 2.2), (4.4, 2.2)]
    route = car_path(kps, 0.0, 1.0, 0.25, open_ground, 0.05)
    assert [a.radius for a in route.arcs] == pytest.approx([1.0, 7 / 6])
    tight = car_path([(0.0, 0.0), (0.5, 0.0), (0.5, 0.5)], 0.0, 1.0, 0.25, open_ground, 0.05)
    assert tight.arcs == ()
    assert tight.corners == ((0.5, 0.0),)


def test_an_obstacle_inside_the_bend_narrows_the_arc_or_keeps_the_corner() -> None:
    def post(at: tuple[float, float]):  # a point obstacle
        return lambda p: np.hypot(p[:, 0] - at[0], p[:, 1] - at[1])

    kps = [(0.0, 0.0), (6.0, 0.0), (6.0, 6.0)]
    # An arc of radius R passes R (sqrt 2 - 1) inside the corner on its bisector, its centre
    # R sqrt 2 in. A post 0.9 m in is 0.28 m from the 1.5 m arc, 0.35 m from the 1.33 m one.
    inside = (6.0 - 0.9 / math.sqrt(2), 0.9 / math.sqrt(2))
    route = car_path(kps, 0.0, 1.0, 0.25, post(inside), 0.02)
    (arc,) = route.arcs
    assert arc.radius == pytest.approx(4 / 3)
    assert (post(inside)(route.poses) >= 0.3 - 1e-9).all()
    # 0.5 m in: within 0.3 m of every arc from 1.0 m (0.41 m in) to 1.5 m (0.62 m in).
    middle = (6.0 - 0.5 / math.sqrt(2), 0.5 / math.sqrt(2))
    blocked = car_path(kps, 0.0, 1.0, 0.25, post(middle), 0.02)
    assert blocked.arcs == ()
    assert blocked.corners == ((6.0, 0.0),)


def test_a_car_facing_away_from_its_first_leg_turns_onto_it_from_its_heading() -> None:
    route = car_path([(0.0, 0.0), (0.0, 6.0)], 0.0, 1.0, 0.25, open_ground, 0.05)
    (arc,) = route.arcs
    assert arc.sweep > 0  # a left turn: the target is to the left
    assert headings(route.poses[:3])[0] == pytest.approx(0.0, abs=0.1)  # starts east
    assert curvature(route.poses) <= 1.001 / 1.5
    ahead = car_path([(0.0, 0.0), (0.0, 6.0)], math.pi / 2, 1.0, 0.25, open_ground, 0.05)
    assert ahead.arcs == ()  # already facing it


def test_config_rejects_a_preferred_radius_below_the_tightest() -> None:
    with pytest.raises(ValueError, match="preferred_scale"):
        CarPathConfig(preferred_scale=0.9)


def test_the_paper_scenario_route_is_clear_and_drivable() -> None:
    sc = load_scenario(SCENARIO)
    cfg = GlobalPlannerConfig()
    options = for_costmap(IMPROVED, cfg.costmap, 0.25, cfg.inflation)
    _, kps = GridPlanner(sc.grid).plan_from_pose(sc.start, sc.goal, options, 0.25)
    fld = known_map_field(sc.grid, 0.1)
    route = car_path(kps, sc.start_yaw, 1.0, 0.25, fld.at_points, fld.resolution / 2)
    assert route.corners == ()  # every turn of the improved A*'s route has its arc
    assert len(route.arcs) >= len(kps) - 2
    assert curvature(route.poses) <= 1.001
    assert fld.at_points(route.poses).min() >= 0.25  # the robot's disc never touches
    assert tuple(route.poses[-1]) == pytest.approx(sc.goal)
    assert headings(route.poses[:3])[0] == pytest.approx(sc.start_yaw, abs=0.1)
