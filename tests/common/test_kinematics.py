"""common.kinematics' car-like option: |w| <= |v| / min_turn_radius, applied after the yaw
acceleration limit (a car holds its steering angle, its yaw rate follows its speed). Limits
and steps are binary fractions so that every expectation is exact."""

from __future__ import annotations

import dataclasses

import pytest

from common.config import ConfigError, build
from common.kinematics import RobotParams, RobotState, limit_command, step

CAR = RobotParams(
    radius=0.25, max_speed=1.0, min_speed=-0.5, max_yaw_rate=1.5, max_accel=1.0, max_brake=1.0,
    max_yaw_accel=4.0, kinematics="car", min_turn_radius=0.5,
)  # fmt: skip
UNICYCLE = dataclasses.replace(CAR, kinematics="unicycle")


def test_the_default_is_a_unicycle() -> None:
    assert RobotParams().kinematics == "unicycle"
    assert not RobotParams().is_car
    assert RobotParams().max_yaw_rate_at(0.0) == RobotParams().max_yaw_rate


def test_a_car_at_rest_does_not_turn() -> None:
    assert limit_command(RobotState(), 0.0, 1.0, 0.25, CAR) == (0.0, 0.0)
    s = step(RobotState(yaw=0.5), 0.0, -1.5, 0.25, CAR)
    assert (s.x, s.y, s.yaw, s.v, s.w) == (0.0, 0.0, 0.5, 0.0, 0.0)
    # the unicycle turns on the spot, within its yaw acceleration
    assert limit_command(RobotState(), 0.0, 1.0, 0.25, UNICYCLE) == (0.0, 1.0)


def test_a_cars_yaw_rate_follows_its_speed() -> None:
    # from rest, 0.25 s at 1 m/s^2: v = 0.25, so |w| <= 0.25 / 0.5 = 0.5 (not the 1.0 the
    # yaw acceleration would allow)
    assert limit_command(RobotState(), 1.0, 1.5, 0.25, CAR) == (0.25, 0.5)
    # reversing too, either way round
    assert limit_command(RobotState(), -1.0, -1.5, 0.25, CAR) == (-0.25, -0.5)
    assert limit_command(RobotState(), -1.0, 1.5, 0.25, CAR) == (-0.25, 0.5)
    # braking from a sharp turn tightens the yaw rate with the speed: v 1.0 -> 0.75, w 1.5
    # -> 1.5 (inside the yaw acceleration) but |w| <= 0.75 / 0.5
    assert limit_command(RobotState(v=1.0, w=1.5), 0.0, 1.5, 0.25, CAR) == (0.75, 1.5)
    assert limit_command(RobotState(v=0.5, w=1.0), 0.0, 1.0, 0.25, CAR) == (0.25, 0.5)
    # fast enough: max_yaw_rate binds, as for the unicycle
    assert CAR.max_yaw_rate_at(1.0) == 1.5
    assert CAR.max_yaw_rate_at(-0.25) == 0.5


def test_the_curvature_bound_holds_over_a_run() -> None:
    s = RobotState()
    for k in range(40):
        s = step(s, 1.0 if k < 20 else -0.5, 1.5 if k % 3 else -1.5, 0.125, CAR)
        assert abs(s.w) <= abs(s.v) / CAR.min_turn_radius


def test_the_kinematics_option_from_config() -> None:
    car = build(RobotParams, {"kinematics": "car", "min_turn_radius": 0.9})
    assert (car.kinematics, car.min_turn_radius) == ("car", 0.9)
    with pytest.raises(ConfigError, match=r"robot.kinematics: expected one of"):
        build(RobotParams, {"kinematics": "tank"}, where="robot")
    with pytest.raises(ConfigError, match="min_turn_radius must be a positive number"):
        build(RobotParams, {"kinematics": "car", "min_turn_radius": 0.0}, where="robot")
