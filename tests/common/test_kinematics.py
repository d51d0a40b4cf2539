"""common.kinematics' car-like option: |w| <= |v| / min_turn_radius, applied after the yaw
acceleration limit (a car holds its steering angle, its yaw rate follows its speed). Limits
and steps are binary fractions so that every expectation is exact."""

from __future__ import annotations

import dataclasses
import math

import pytest

from common.config import ConfigError, build
from common.kinematics import Lag, Response, RobotParams, RobotState, limit_command, step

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


def test_a_lagging_answer_waits_its_dead_time_then_closes_at_its_time_constant() -> None:
    lag = Lag(Response(speed_delay=0.2, speed_tau=0.5))
    state = RobotState()
    dt = 0.1
    got = []
    for k in range(1, 7):
        v, w = lag.answer(k * dt, 1.0, 0.5, state, dt)
        got.append(v)
        state = RobotState(v=v, w=w)
        assert w == 0.5  # no yaw lag: the command at once
    # The 1 m/s sent from t = 0.1 s is in force from 0.3 s (before it, rest), approached by
    # 1 - e^(-dt / tau) of the gap a step.
    a = 1.0 - math.exp(-dt / 0.5)
    assert got[:2] == [0.0, 0.0]
    assert got[2:] == pytest.approx([1 - (1 - a) ** k for k in range(1, 5)])


def test_a_lag_holds_the_old_command_for_its_dead_time() -> None:
    lag = Lag(Response(speed_delay=0.3))
    state = RobotState()
    out = [lag.answer(t / 10, 1.0 if t >= 3 else 0.0, 0.0, state, 0.1)[0] for t in range(1, 8)]
    assert out == [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]  # sent at 0.3 s, in force at 0.6 s


def test_a_response_rejects_a_negative_time() -> None:
    with pytest.raises(ValueError, match=r"response\.yaw_tau"):
        Response(yaw_tau=-0.1)
    assert Response().instant
    assert not Response(yaw_delay=0.1).instant
