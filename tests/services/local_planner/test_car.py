"""The local planner for a car-like robot (RobotParams.kinematics == "car"): its dynamic
window keeps |w| <= |v| / min_turn_radius, its evasion has no turn on the spot, and its
controller never commands w != 0 at v = 0 (no rotation toward a target behind it; recovery
backs along its tightest arc, checked against the clearance). Every config is given in full;
values are binary fractions so that the window is exact."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from common.clearance import DistanceField, known_map_field, local_field
from common.grid import OccupancyGrid
from common.kinematics import RobotParams, RobotState, step
from common.messages import LocalState, TrackedObstacle
from services.local_planner.config import ControllerConfig, DwaConfig, Evaluation
from services.local_planner.controller import LocalPlanner
from services.local_planner.dwa import evaluate
from services.local_planner.evasion import RAMP, evade
from services.local_planner.rollouts import arc_is_clear
from services.local_planner.window import sample_window

CAR = RobotParams(
    radius=0.125, max_speed=1.0, min_speed=-0.5, max_yaw_rate=1.0, max_accel=0.5, max_brake=1.0,
    max_yaw_accel=2.0, kinematics="car", min_turn_radius=0.5,
)  # fmt: skip
UNICYCLE = dataclasses.replace(CAR, kinematics="unicycle")
DWA = DwaConfig(
    v_samples=5, w_samples=5, horizon=2.0, dt=0.125, control_period=0.25, heading_weight=1.0,
    velocity_weight=1.0, clearance_weight=1.0, moving_weight=1.0, target_radius=0.25, reach=1.0,
    safety_margin=0.125, comfort_distance=0.0, moving_lookahead=0.0, evade_v_samples=5,
    evade_w_samples=5, evade_headings=8,
)  # fmt: skip


def open_field(value: float = 10.0) -> DistanceField:
    return DistanceField(np.full((128, 128), value, dtype=np.float32), (-8.0, -8.0), 0.125)


def rows(cand: np.ndarray) -> list[list[tuple[float, float]]]:
    return [[(float(v), float(w)) for v, w in cand[i : i + 5]] for i in range(0, len(cand), 5)]


# ---------------------------------------------------------------- the dynamic window


def test_a_car_at_rest_samples_yaw_rates_inside_its_turning_band() -> None:
    # v in [-0.125, 0.125] (0.5 m/s^2 x 0.25 s), w in [-0.5, 0.5] (2 rad/s^2 x 0.25 s); at
    # each v the yaw rates are clamped into |w| <= 2 |v|
    assert rows(sample_window(RobotState(), CAR, DWA)) == [
        [(-0.125, -0.25), (-0.125, -0.125), (-0.125, 0.0), (-0.125, 0.125), (-0.125, 0.25)],
        [(-0.0625, -0.125), (-0.0625, -0.0625), (-0.0625, 0.0), (-0.0625, 0.0625),
         (-0.0625, 0.125)],
        [(0.0, 0.0)] * 5,
        [(0.0625, -0.125), (0.0625, -0.0625), (0.0625, 0.0), (0.0625, 0.0625), (0.0625, 0.125)],
        [(0.125, -0.25), (0.125, -0.125), (0.125, 0.0), (0.125, 0.125), (0.125, 0.25)],
    ]  # fmt: skip
    # the unicycle's window is the whole rectangle
    uni = sample_window(RobotState(), UNICYCLE, DWA)
    assert sorted({float(w) for w in uni[:, 1]}) == [-0.5, -0.25, 0.0, 0.25, 0.5]


def test_a_turning_cars_band_clamps_the_window_from_one_side() -> None:
    # turning left at w = 0.5 while slow: the yaw window is [0, 1.0]; v in [-0.0625, 0.25]
    # (braking through zero: 0.125 s to stop, then 0.125 s reversing at 0.5 m/s^2)
    state = RobotState(v=0.125, w=0.5)
    r = rows(sample_window(state, CAR, DWA))
    assert [row[0][0] for row in r] == [-0.0625, 0.015625, 0.09375, 0.171875, 0.25]
    assert r[0] == [(-0.0625, 0.0), (-0.0625, 0.03125), (-0.0625, 0.0625), (-0.0625, 0.09375),
                    (-0.0625, 0.125)]  # fmt: skip
    assert r[4] == [(0.25, 0.0), (0.25, 0.125), (0.25, 0.25), (0.25, 0.375), (0.25, 0.5)]


def test_a_fast_cars_window_is_the_unicycles() -> None:
    # at v in [0.25, 0.625] the band (|w| <= 0.5 .. 1.0) holds the whole yaw window [-0.5, 0.5]
    state = RobotState(v=0.5)
    np.testing.assert_array_equal(
        sample_window(state, CAR, DWA), sample_window(state, UNICYCLE, DWA)
    )


def test_every_car_candidate_and_choice_is_inside_the_band() -> None:
    for state in (RobotState(), RobotState(v=0.25, w=-0.5), RobotState(v=-0.25, w=0.75)):
        r = evaluate(state, (-3.0, 0.5), CAR, DWA, open_field(), [], Evaluation.IMPROVED)
        assert np.all(np.abs(r.candidates[:, 1]) <= 2.0 * np.abs(r.candidates[:, 0]) + 1e-12)
        assert r.found
        assert abs(r.w) <= 2.0 * abs(r.v)


# ---------------------------------------------------------------- evasion


def test_a_cars_evasion_ramps_within_its_band_and_never_turns_on_the_spot() -> None:
    state = RobotState()
    mover = TrackedObstacle(1, 2.5, 0.0, -0.75, 0.0, 0.3)
    ev = evade(state, (5.0, 0.0), CAR, DWA, open_field(), [mover])
    assert ev is not None
    assert ev.goal[0] == RAMP
    assert abs(ev.w) <= 2.0 * abs(ev.v)
    # the ramp is the car's own kinematics under the constant command, step for step
    s, traj = state, []
    for _ in range(DWA.steps):
        s = step(s, ev.goal[1], ev.goal[2], DWA.dt, CAR)
        traj.append((s.x, s.y))
    np.testing.assert_allclose(ev.trajectory, np.array(traj), atol=1e-9)


# ---------------------------------------------------------------- the controller


def known() -> DistanceField:
    grid = OccupancyGrid(np.zeros((20, 20), dtype=np.bool_), 1.0)
    return known_map_field(grid, resolution=0.125, margin=1.0)


CONTROL = ControllerConfig(
    rotate_above=1.25, rotate_below=0.25, stuck_time=1.0, min_progress=0.25, rotate_time=4.0,
    rotate_rate=0.75, max_recoveries=2, reverse_speed=0.25,
)  # fmt: skip
AT = RobotState(x=10.0, y=10.0, yaw=0.0)
AHEAD = (15.0, 10.0)
NO_POINTS = np.zeros((0, 2))


def wall(y: float) -> np.ndarray:
    """Scan points along y = const from x = 8 to x = 12."""
    xs = np.arange(8.0, 12.0, 0.0625)
    return np.column_stack([xs, np.full(len(xs), y)])


def planner(robot: RobotParams = CAR) -> LocalPlanner:
    return LocalPlanner(robot, known(), Evaluation.IMPROVED, DWA, CONTROL)


@pytest.mark.parametrize("target", [(5.0, 10.0), (10.0, 5.0), (10.0, 15.0)])
def test_a_car_does_not_turn_on_the_spot_toward_a_target_behind(
    target: tuple[float, float],
) -> None:
    cmd = planner().step(0.0, AT, target, NO_POINTS, [])
    assert cmd.state is LocalState.DRIVING
    assert cmd.dwa is not None
    assert abs(cmd.w) <= 2.0 * abs(cmd.v)
    # the unicycle does
    assert planner(UNICYCLE).step(0.0, AT, target, NO_POINTS, []).state is LocalState.ROTATING


def test_a_car_recovers_backing_along_its_tightest_arc_alternating_sides() -> None:
    lp = planner()
    for t in (0.0, 0.5):
        assert lp.step(t, AT, AHEAD, NO_POINTS, []).state is LocalState.DRIVING
    # a second without progress: back at 0.25 m/s turning toward the target's side (bearing
    # 0 counts as left), at |w| = 0.25 / 0.5
    cmd = lp.step(1.0, AT, AHEAD, NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.RECOVERING, -0.25, 0.5)
    cmd = lp.step(3.0, AT, AHEAD, NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w, cmd.dwa) == (LocalState.RECOVERING, -0.25, 0.5, None)
    # after rotate_time (4 s) and another second without progress: the other side
    assert lp.step(5.0, AT, AHEAD, NO_POINTS, []).state is LocalState.DRIVING
    cmd = lp.step(6.0, AT, AHEAD, NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.RECOVERING, -0.25, -0.5)


def test_a_car_that_cannot_reverse_recovers_forward() -> None:
    lp = planner(dataclasses.replace(CAR, min_speed=0.0))
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    cmd = lp.step(1.0, AT, AHEAD, NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.RECOVERING, 0.25, 0.5)


def test_a_cars_recovery_takes_the_side_whose_arc_is_clear() -> None:
    # backing with w > 0 from yaw 0 swings the robot south (1 m of arc: 0.71 m south), into
    # a wall 0.7 m south of it; backing with w < 0 swings it north, clear
    south = wall(9.3)
    assert not arc_is_clear(AT, -0.25, 0.5, 4.0, CAR, DWA, open_field_with(south))
    assert arc_is_clear(AT, -0.25, -0.5, 4.0, CAR, DWA, open_field_with(south))
    lp = planner()
    lp.step(0.0, AT, AHEAD, south, [])
    cmd = lp.step(1.0, AT, AHEAD, south, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.RECOVERING, -0.25, -0.5)
    # a wall appears north as well: the arc under way is blocked now, so it stops backing
    both = np.concatenate([south, wall(10.7)])
    cmd = lp.step(1.25, AT, AHEAD, both, [])
    assert cmd.state is not LocalState.RECOVERING
    assert cmd.dwa is not None


def test_a_boxed_in_car_with_no_clear_arc_is_stuck() -> None:
    both = np.concatenate([wall(9.3), wall(10.7)])
    lp = planner()
    lp.step(0.0, AT, AHEAD, both, [])
    cmd = lp.step(1.0, AT, AHEAD, both, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.STUCK, 0.0, 0.0)


def open_field_with(points: np.ndarray) -> DistanceField:
    fld, _ = local_field(known(), (10.0, 10.0), 4.0, points, DWA.reach)
    return fld
