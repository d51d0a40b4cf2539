"""sim.rover_emulator's vehicle: Rover's rules for modes, arming, origin and targets, and its
motion, stepped in time (no sockets)."""

from __future__ import annotations

import math

import pytest

from common.kinematics import Response, RobotParams, step
from sim.rover_emulator import (
    GUIDED,
    HOLD,
    INITIALISING,
    MANUAL,
    EmulatorConfig,
    RoverModel,
    config_of,
    parser,
)

MASK = 1511  # velocity + yaw rate
BODY = 8


def rover(**kw: object) -> RoverModel:
    base = {"arm_delay": 1.0, "boot_time": 0.0, "rc_switch_delay": 0.0, **kw}
    m = RoverModel(EmulatorConfig(**base))  # type: ignore[arg-type]
    m.step(0.0, 0.0)  # the boot and the RC switch, when they take no time
    return m


def guided(m: RoverModel, now: float = 1.0) -> None:
    m.step(0.02, now)  # the EKF takes home as origin (gps)
    assert m.set_mode(GUIDED) == (True, "")
    assert m.arm(True, now) == (True, "")


def drive(m: RoverModel, vx: float, yaw_rate: float, t0: float, seconds: float) -> float:
    """Send the target every 0.1 s and step; the time at the end."""
    t = t0
    steps = round(seconds / m.cfg.step)
    for i in range(steps):
        if i % 5 == 0:
            m.position_target(BODY, MASK, vx, 0.0, yaw_rate, t)
        t += m.cfg.step
        m.step(m.cfg.step, t)
    return t


def test_arming_is_refused_until_the_ekf_is_ready() -> None:
    m = rover(arm_delay=5.0)
    ok, why = m.arm(True, 4.9)
    assert not ok
    assert why == "Arm: AHRS: not using configured AHRS type"  # the SITL's words
    assert m.arm(True, 5.0) == (True, "")
    assert m.armed


def test_guided_needs_an_origin_and_without_gps_only_the_message_sets_it() -> None:
    m = rover(gps=False)
    m.step(0.02, 10.0)
    assert m.origin is None
    assert m.set_mode(GUIDED) == (False, "Mode change to GUIDED failed: requires position")
    assert m.set_mode(HOLD) == (True, "")
    assert m.set_origin(-35.0, 149.0, 500.0)
    assert not m.set_origin(1.0, 2.0, 3.0)  # only while it has none
    assert m.origin == (-35.0, 149.0, 500.0)
    assert m.set_mode(GUIDED) == (True, "")
    assert m.set_mode(99) == (False, "unknown mode 99")


def test_targets_are_dropped_as_rover_drops_them() -> None:
    m = rover()
    m.step(0.02, 1.0)
    assert m.position_target(BODY, MASK, 1.0, 0.0, 0.0, 1.0) == "not in GUIDED (MANUAL)"
    guided(m)
    assert m.position_target(3, MASK, 1.0, 0.0, 0.0, 1.0) == "unsupported frame 3"
    assert m.position_target(BODY, 0b110111111000, 1.0, 0.0, 0.0, 1.0) == (
        "unsupported type_mask 3576"
    )  # position only... with velocity and accel
    assert m.position_target(BODY, MASK, math.nan, 0.0, 0.0, 1.0) == "not finite"
    assert m.position_target(BODY, MASK, 0.5, 0.0, 0.1, 1.0) == ""
    assert m.accepted == 1
    assert sum(m.dropped.values()) == 4
    assert m.target is not None
    assert (m.target.speed, m.target.turn_rate) == (0.5, 0.1)


def test_a_sideways_velocity_adds_to_the_speed() -> None:
    m = rover()
    guided(m)
    m.position_target(BODY, MASK, 0.3, 0.4, 0.0, 1.0)
    assert m.target is not None
    assert m.target.speed == pytest.approx(0.5)
    m.position_target(BODY, MASK, -0.3, 0.4, 0.2, 1.0)
    assert m.target is not None
    assert m.target.speed == pytest.approx(-0.5)


def test_the_rover_accelerates_within_its_limits_and_drives_north() -> None:
    m = rover(robot=RobotParams(max_accel=0.5, max_speed=1.0), heading=0.0)
    guided(m)
    t = drive(m, 1.0, 0.0, 1.0, 1.0)
    x, y, vx, vy = m.local_ned()
    assert vx == pytest.approx(0.5, abs=0.02)  # 1 s at 0.5 m/s^2
    assert vy == pytest.approx(0.0, abs=1e-9)
    drive(m, 1.0, 0.0, t, 3.0)
    x, y, vx, _ = m.local_ned()
    assert vx == pytest.approx(1.0)
    assert x > 2.5
    assert y == pytest.approx(0.0, abs=1e-9)
    assert m.yaw_ned() == pytest.approx(0.0)


def test_a_clockwise_yaw_rate_turns_it_clockwise() -> None:
    m = rover(heading=0.0)
    guided(m)
    drive(m, 0.0, 0.5, 1.0, 2.0)
    assert m.yaw_ned() > 0.5  # skid steering pivots clockwise from north toward east
    assert m.yawspeed_ned() == pytest.approx(0.5)
    assert m.local_ned()[:2] == pytest.approx((0.0, 0.0), abs=1e-9)


def test_a_car_cannot_turn_in_place_and_keeps_to_its_radius() -> None:
    m = rover(robot=RobotParams(kinematics="car", min_turn_radius=2.0))
    guided(m)
    drive(m, 0.0, 1.0, 1.0, 2.0)
    assert m.yaw_ned() == pytest.approx(0.0, abs=1e-9)
    drive(m, 0.5, 1.0, 3.0, 4.0)
    assert abs(m.state.w) <= abs(m.state.v) / 2.0 + 1e-12
    assert m.yawspeed_ned() == pytest.approx(0.25, abs=1e-6)  # |v| / r_min


@pytest.mark.parametrize("kinematics", ["unicycle", "car"])
def test_its_motion_is_the_stacks_kinematics_step_by_step(kinematics: str) -> None:
    robot = RobotParams(kinematics=kinematics, min_turn_radius=1.5)  # type: ignore[arg-type]
    m = rover(robot=robot)
    guided(m)
    t = 1.0
    for i in range(100):
        m.position_target(BODY, MASK, 0.8, 0.0, 1.2 if i < 60 else -1.2, t)
        before = m.state
        t += m.cfg.step
        m.step(m.cfg.step, t)
        assert m.state == step(before, 0.8, -1.2 if i < 60 else 1.2, m.cfg.step, robot)
    assert m.state.v == pytest.approx(0.8)
    if kinematics == "car":
        assert abs(m.state.w) == pytest.approx(0.8 / 1.5)


def test_the_guided_timeout_stops_the_rover_after_three_seconds() -> None:
    m = rover()
    guided(m)
    m.position_target(BODY, MASK, 1.0, 0.0, 0.0, 1.0)
    t = 1.0
    while t < 3.9:
        t += 0.02
        m.step(0.02, t)
    assert m.state.v == pytest.approx(1.0)  # still driving 2.9 s after the target
    while t < 6.0:
        t += 0.02
        m.step(0.02, t)
    assert m.target is None
    assert m.state.v == 0.0


@pytest.mark.parametrize("leave", ["mode", "disarm"])
def test_out_of_guided_or_disarmed_it_stops(leave: str) -> None:
    m = rover()
    guided(m)
    t = drive(m, 1.0, 0.0, 1.0, 2.0)
    if leave == "mode":
        assert m.set_mode(MANUAL) == (True, "")
    else:
        m.arm(False, t)
    assert m.target is None or leave == "disarm"
    drive(m, 1.0, 0.0, t, 2.0)  # sent, dropped (or ignored while disarmed)
    assert m.state.v == 0.0


def test_the_start_pose_and_heading_are_sitls() -> None:
    m = rover(heading=90.0, start=(2.0, 3.0))
    x, y, _, _ = m.local_ned()
    assert (x, y) == pytest.approx((2.0, 3.0))
    assert m.yaw_ned() == pytest.approx(math.pi / 2)


def test_the_command_line_has_help() -> None:
    text = parser().format_help()
    for option in ("--tcp", "--udp", "--kinematics", "--min-turn-radius", "--arm-delay", "--home"):
        assert option in text


@pytest.mark.parametrize(
    ("typed", "kinematics"), [("unicycle", "unicycle"), ("skid", "unicycle"), ("car", "car")]
)
def test_the_command_line_names_the_kinematics_as_the_robot_profile_does(
    typed: str, kinematics: str
) -> None:
    args = parser().parse_args(["--kinematics", typed, "--min-turn-radius", "0.92"])
    robot = config_of(args).robot
    assert (robot.kinematics, robot.min_turn_radius) == (kinematics, 0.92)
    assert config_of(parser().parse_args([])).robot == RobotParams()  # its defaults are its
    with pytest.raises(SystemExit):
        parser().parse_args(["--kinematics", "tank"])


def test_it_boots_as_the_sitl_does_a_mode_asked_for_then_fails_and_it_comes_up_in_manual() -> None:
    m = rover(boot_time=2.3)
    assert m.reported_mode == INITIALISING
    assert m.set_mode(GUIDED) == (True, "")  # acked, as the SITL acks it
    m.step(0.02, 1.0)
    assert m.reported_mode == INITIALISING
    assert m.take_texts() == []
    m.step(0.02, 2.3)
    assert (m.reported_mode, m.mode) == (MANUAL, MANUAL)
    assert m.take_texts() == ["Flight mode change failed", "ArduPilot Ready"]
    assert m.set_mode(GUIDED) == (True, "")  # up: it takes it now
    assert m.reported_mode == GUIDED


def test_the_answer_to_a_target_comes_after_its_dead_time_with_its_time_constant() -> None:
    robot = RobotParams(max_speed=3.0, max_accel=50.0, max_brake=50.0, max_yaw_accel=50.0)
    m = rover(robot=robot, response=Response(speed_delay=0.4, speed_tau=0.6))
    guided(m, 1.0)
    speeds = {}
    t = 1.0
    for i in range(150):  # 3 s at the integration step, the target sent every step
        m.position_target(BODY, MASK, 1.0, 0.0, 0.0, t)
        t = round(t + m.cfg.step, 6)
        m.step(m.cfg.step, t)
        speeds[i + 1] = m.state.v
    assert speeds[20] == 0.0  # 0.4 s: nothing yet
    # one time constant after the dead time: 63%, to within the step's discretisation
    assert speeds[50] == pytest.approx(1.0 - math.exp(-1.0), abs=0.02)
    assert speeds[150] == pytest.approx(1.0 - math.exp(-2.6 / 0.6), abs=0.02)


def test_a_guided_taken_right_after_the_boot_is_lost_to_the_rc_switch_once() -> None:
    # The SITL: GUIDED asked for just after "ArduPilot Ready" is taken, then MANUAL (its RC
    # mode switch read) 0.5 s later, with no word; asked again, it holds. Arming waits for
    # the RC input.
    m = RoverModel(EmulatorConfig(boot_time=2.3, rc_switch_delay=0.5, arm_delay=0.0))
    m.step(0.02, 2.32)
    assert m.set_mode(GUIDED) == (True, "")
    assert m.arm(True, 2.4) == (False, "Arm: RC not found")
    m.step(0.02, 2.78)
    assert m.mode == GUIDED
    m.step(0.02, 2.8)
    assert m.mode == MANUAL
    assert m.take_texts() == ["ArduPilot Ready"]
    assert m.set_mode(GUIDED) == (True, "")
    m.step(0.02, 10.0)
    assert m.mode == GUIDED
    assert m.arm(True, 10.0) == (True, "")
