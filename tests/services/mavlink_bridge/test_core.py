"""The bridge's core: commands, dead-man, send-gating, start-up, arming, preflight. Exact."""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any

import pytest

from common.kinematics import RobotParams
from services.mavlink_bridge import core as c
from services.mavlink_bridge import protocol as p
from services.mavlink_bridge.config import MavlinkBridgeConfig
from services.mavlink_bridge.frames import MapPlacement

ROBOT = RobotParams(max_speed=1.0, min_speed=-0.2, max_yaw_rate=1.5)
ARMED = p.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | p.MAV_MODE_FLAG_SAFETY_ARMED
DISARMED = p.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def make(**overrides: Any) -> c.BridgeCore:
    cfg = dataclasses.replace(MavlinkBridgeConfig(), **overrides)
    return c.BridgeCore(cfg.settings(), ROBOT)


def heartbeat(mode: int = p.ROVER_MODE_GUIDED, base: int = ARMED) -> c.Heartbeat:
    return c.Heartbeat(p.MAV_TYPE_GROUND_ROVER, p.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode)


def ready(core: c.BridgeCore, now: float = 0.0) -> None:
    """A live, GUIDED, armed vehicle with a position."""
    core.on_link(True, now)
    core.on_heartbeat(heartbeat(), now)
    core.on_attitude(c.Attitude(0.0, 0.0))
    core.on_local_position(c.LocalPosition(0.0, 0.0, 0.0, 0.0), now)


def targets(actions: list[c.Action]) -> list[c.VelocityTarget]:
    return [a for a in actions if isinstance(a, c.VelocityTarget)]


# --- the command ----------------------------------------------------------------------------


def test_a_command_becomes_a_body_frame_velocity_and_clockwise_yaw_rate() -> None:
    t = c.velocity_target(0.6, 0.4, ROBOT)
    assert t == c.VelocityTarget(vx=0.6, vy=0.0, yaw_rate=-0.4, type_mask=1511, frame=8)
    assert c.velocity_target(0.0, -0.5, ROBOT).yaw_rate == 0.5
    assert math.copysign(1.0, c.velocity_target(0.0, 0.0, ROBOT).yaw_rate) == 1.0  # no -0.0


def test_a_command_is_clamped_to_the_robot_profile() -> None:
    assert c.clamp_command(3.0, 9.0, ROBOT) == (1.0, 1.5)
    assert c.clamp_command(-1.0, -9.0, ROBOT) == (-0.2, -1.5)
    assert c.clamp_command(0.5, 0.25, ROBOT) == (0.5, 0.25)


def test_a_car_is_clamped_to_its_turning_radius() -> None:
    car = RobotParams(kinematics="car", min_turn_radius=2.0)
    assert c.clamp_command(1.0, 1.5, car) == (1.0, 0.5)  # |w| <= |v| / r_min
    assert c.clamp_command(-0.2, -1.0, car) == (-0.2, -0.1)
    assert c.clamp_command(0.0, 1.0, car) == (0.0, 0.0)  # no turn at rest


@pytest.mark.parametrize(("v", "w"), [(math.nan, 0.0), (0.0, math.inf), (-math.inf, math.nan)])
def test_a_non_finite_command_is_refused(v: float, w: float) -> None:
    with pytest.raises(c.CommandRefused):
        c.velocity_target(v, w, ROBOT)
    core = make()
    ready(core)
    assert core.on_command(0.5, 0.1, 0.0)
    assert not core.on_command(v, w, 0.05)
    assert core.refused == 1
    sent = targets(core.due(0.1))
    assert sent == [c.VelocityTarget(0.5, 0.0, -0.1)]  # the last good command stands


# --- the dead-man and the rate ------------------------------------------------------------


def test_the_dead_man_sends_zero_half_a_second_after_the_last_command() -> None:
    core = make(command_rate=10.0, command_timeout=0.5)
    ready(core)
    core.on_command(0.8, 0.2, 0.0)
    seen = {}
    for i in range(12):
        now = round(0.1 * i, 3)
        for t in targets(core.due(now)):
            seen[now] = (t.vx, t.yaw_rate)
    assert [seen[t] for t in (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)] == [(0.8, -0.2)] * 6
    assert [seen[t] for t in (0.6, 0.7, 0.8, 0.9, 1.0, 1.1)] == [(0.0, 0.0)] * 6  # zero, on
    assert core.sent == 12


def test_the_zero_goes_out_the_moment_the_command_goes_stale() -> None:
    core = make(command_rate=10.0, command_timeout=0.5)
    ready(core)
    core.on_command(0.8, 0.0, 0.0)
    assert core.next_wake() == -math.inf  # no period yet: at once
    sent = {}
    for i in range(70):
        now = round(0.01 * i, 2)
        for t in targets(core.due(now)):
            sent[now] = t.vx
        if now == 0.4:
            assert core.next_wake() == pytest.approx(0.5)  # the next period, before expiry
        if now == 0.5:
            assert core.next_wake() == pytest.approx(0.5 + c.SLACK)  # the expiry itself
    assert sent == {
        0.0: 0.8,
        0.1: 0.8,
        0.2: 0.8,
        0.3: 0.8,
        0.4: 0.8,
        0.5: 0.8,
        0.51: 0.0,
        0.61: 0.0,
    }
    assert not core.moving_target
    assert core.next_wake() == pytest.approx(0.71)  # back on the period, from the zero


def test_a_stale_command_the_vehicle_cannot_hear_does_not_spin() -> None:
    core = make(command_timeout=0.5)
    ready(core)
    core.on_command(0.8, 0.0, 0.0)
    core.due(0.0)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_HOLD), 0.1)  # the pilot took over
    assert targets(core.due(0.6)) == []  # stale, and nothing may be sent
    assert core.next_wake() == pytest.approx(0.7)  # not the past expiry: no busy loop


def test_the_newest_command_is_repeated_at_the_command_rate() -> None:
    core = make(command_rate=5.0)
    ready(core)
    core.on_command(0.3, 0.0, 0.0)
    times = [round(0.01 * i, 2) for i in range(50) if targets(core.due(round(0.01 * i, 2)))]
    assert times == [0.0, 0.2, 0.4]  # every 1/5 s, the due ticks only
    core.on_command(0.4, 0.0, 0.41)
    assert targets(core.due(0.6)) == [c.VelocityTarget(0.4, 0.0, 0.0)]


# --- gating ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("mode", "base"),
    [(p.ROVER_MODE_MANUAL, ARMED), (p.ROVER_MODE_HOLD, ARMED), (p.ROVER_MODE_GUIDED, DISARMED)],
)
def test_nothing_is_sent_unless_guided_and_armed(mode: int, base: int) -> None:
    core = make()
    core.on_link(True, 0.0)
    core.on_heartbeat(heartbeat(mode, base), 0.0)
    core.on_command(0.5, 0.0, 0.0)
    assert targets(core.due(0.0)) == []
    assert core.suppressed == 1
    assert core.sent == 0


def test_nothing_is_sent_without_a_fresh_heartbeat() -> None:
    core = make(heartbeat_timeout=3.0)
    ready(core)
    core.on_command(0.5, 0.0, 3.0)
    assert targets(core.due(3.0)) != []
    core.on_command(0.5, 0.0, 3.05)
    assert targets(core.due(3.2)) == []  # last heartbeat at 0: stale at 3.2
    assert not core.link_up  # reported as a drop
    assert core.reconnects == 1
    assert core.preflight(3.2)[0].startswith(
        "no heartbeat from the vehicle (no heartbeat for 3.2 s"
    )


def test_a_pilots_mode_change_is_respected_and_reported() -> None:
    core = make(set_guided=True)
    ready(core)
    core.take_events()
    assert core.stage(1.0) is c.Stage.DRIVING
    core.on_heartbeat(heartbeat(p.ROVER_MODE_HOLD), 1.0)
    assert core.take_events() == [
        "mode GUIDED -> HOLD",
        "mode changed to HOLD by the pilot: not commanding",
    ]
    assert core.stage(1.0) is c.Stage.PILOT
    core.on_command(0.5, 0.0, 1.0)
    actions = core.due(1.5)
    assert targets(actions) == []
    assert not [a for a in actions if isinstance(a, c.SetMode)]  # never asks for GUIDED again
    assert not [a for a in core.due(3.0) if isinstance(a, c.SetMode)]
    assert core.preflight(1.5)[0] == (
        "the pilot has it (mode HOLD, armed): mode changed to HOLD by the pilot: not commanding"
    )
    # the pilot hands GUIDED back: without resume_after_pilot the bridge keeps its hands off
    core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED), 4.0)
    core.on_command(0.5, 0.0, 4.0)
    assert targets(core.due(4.0)) == []
    assert core.stage(4.0) is c.Stage.PILOT
    assert "resume_after_pilot: false" in core.preflight(4.0)[0]


def test_with_resume_after_pilot_the_bridge_takes_guided_back() -> None:
    core = make(resume_after_pilot=True, arm=True)
    ready(core)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_HOLD, DISARMED), 1.0)  # HOLD and disarmed
    assert core.stage(1.0) is c.Stage.PILOT
    assert not [a for a in core.due(1.5) if isinstance(a, c.SetMode | c.Arm)]
    core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, DISARMED), 2.0)
    assert core.stage(2.0) is c.Stage.ARMING  # started over: armed again, as configured
    assert c.Arm() in core.due(2.0)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, ARMED), 2.5)
    core.on_command(0.5, 0.0, 2.5)
    assert targets(core.due(2.5)) == [c.VelocityTarget(0.5, 0.0, 0.0)]


def test_a_disarm_the_bridge_did_not_ask_for_is_the_pilots() -> None:
    core = make(arm=True)
    ready(core)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, DISARMED), 1.0)
    assert core.stage(1.0) is c.Stage.PILOT
    assert core.pilot_note == "disarmed by the pilot: not commanding"
    assert not [a for a in core.due(5.0) if isinstance(a, c.Arm)]  # not armed again


# --- start-up ------------------------------------------------------------------------------


def test_start_up_asks_for_the_streams_the_origin_and_guided() -> None:
    core = make(telemetry_rate=20.0, status_rate=2.0, heartbeat_rate=10.0, set_guided=True)
    core.on_link(True, 0.0)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 0.0)
    actions = core.due(0.0)
    assert actions == [
        c.SendHeartbeat(),
        c.RequestInterval(0, 100_000),
        c.RequestInterval(32, 50_000),
        c.RequestInterval(30, 50_000),
        c.RequestInterval(33, 500_000),
        c.RequestInterval(1, 500_000),
        c.RequestInterval(24, 500_000),
        c.RequestMessage(49),
        c.SetMode(p.ROVER_MODE_GUIDED),
    ]
    assert core.due(0.5) == []  # nothing repeats before its period
    core.on_local_position(c.LocalPosition(0, 0, 0, 0), 0.6)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 0.7)  # 0.7 s after the last
    again = core.due(2.0)
    assert c.RequestInterval(32, 50_000) not in again  # a stream that arrives: done
    assert c.RequestInterval(0, 100_000) in again  # heartbeats still at 1 Hz: asked again
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 2.1)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 2.2)
    assert c.RequestInterval(0, 100_000) not in core.due(4.0)


def test_the_ekf_origin_is_set_only_without_gps_and_when_configured() -> None:
    core = make(ekf_origin=(-35.0, 149.0, 584.0))
    core.on_link(True, 0.0)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 0.0)
    assert c.SetOrigin(-35.0, 149.0, 584.0) in core.due(0.0)
    core.on_gps_raw(c.GpsRaw(3))
    assert not [a for a in core.due(5.0) if isinstance(a, c.SetOrigin)]  # GPS: the EKF's own
    core.on_gps_raw(c.GpsRaw(0))
    core.on_origin(c.GpsOrigin(-35.0, 149.0, 584.0))
    assert not [a for a in core.due(10.0) if isinstance(a, c.SetOrigin | c.RequestMessage)]
    unset = make()  # no ekf_origin configured: never sent
    unset.on_link(True, 0.0)
    unset.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 0.0)
    assert not [a for a in unset.due(0.0) if isinstance(a, c.SetOrigin)]


def test_arming_is_retried_with_a_doubling_back_off_only_when_configured() -> None:
    core = make(arm=True, arm_retry_first=1.0, arm_retry_max=4.0)
    core.on_link(True, 0.0)
    attempts = []
    for i in range(0, 200):
        now = i * 0.1
        core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, DISARMED), now)
        if any(isinstance(a, c.Arm) for a in core.due(now)):
            attempts.append(round(now, 1))
            core.on_ack(c.CommandAck(p.MAV_CMD_COMPONENT_ARM_DISARM, p.MAV_RESULT_FAILED), now)
            core.on_text(c.StatusText(2, "Arm: AHRS: waiting for home"), now)
    assert attempts == [0.0, 1.0, 3.0, 7.0, 11.0, 15.0, 19.0]
    assert core.preflight(20.0)[0] == (
        "not armed: Arm: AHRS: waiting for home (arming attempt 7, retrying)"
    )
    core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, ARMED), 20.0)
    assert not [a for a in core.due(30.0) if isinstance(a, c.Arm)]
    never = make(arm=False)
    never.on_link(True, 0.0)
    never.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, DISARMED), 0.0)
    assert not [a for a in never.due(0.0) if isinstance(a, c.Arm)]
    assert never.stage(0.0) is c.Stage.OPERATOR


def test_arming_waits_for_guided() -> None:
    core = make(arm=True)
    core.on_link(True, 0.0)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 0.0)
    assert not [a for a in core.due(0.0) if isinstance(a, c.Arm)]


def booting() -> c.Heartbeat:
    return c.Heartbeat(
        p.MAV_TYPE_GROUND_ROVER,
        p.MAV_AUTOPILOT_ARDUPILOTMEGA,
        DISARMED,
        p.ROVER_MODE_INITIALISING,
        p.MAV_STATE_CALIBRATING,
    )


def test_the_sitls_start_up_as_measured_boot_refusal_manual_then_guided_and_armed() -> None:
    """The Rover SITL's own sequence: INITIALISING (no mode change takes), a GUIDED that
    flashes and is refused, MANUAL (its initial mode: nobody's decision), arming refused
    until the EKF uses GPS, then GUIDED and armed: the bridge's, commanded."""
    core = make(arm=True, mode_period=1.0, arm_retry_first=1.0, arm_retry_max=2.0)
    core.on_link(True, 0.0)
    core.on_heartbeat(booting(), 0.0)
    assert core.stage(0.0) is c.Stage.BOOTING
    assert not [a for a in core.due(0.0) if isinstance(a, c.SetMode | c.Arm)]
    assert core.preflight(0.0)[0] == "the vehicle is starting (INITIALISING)"
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 2.3)  # up, in MANUAL
    assert core.stage(2.3) is c.Stage.MODE
    assert c.SetMode(p.ROVER_MODE_GUIDED) in core.due(2.3)
    core.on_text(c.StatusText(4, "Flight mode change failed"), 2.4)
    assert c.SetMode(p.ROVER_MODE_GUIDED) in core.due(2.5)  # refused: asked again at once
    assert core.preflight(2.5)[0] == (
        "not in GUIDED (mode MANUAL): asked 2x: Flight mode change failed"
    )
    core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, DISARMED), 3.0)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 3.1)  # it reverted
    assert core.stage(3.1) is c.Stage.MODE  # not the pilot's: asked again
    assert c.SetMode(p.ROVER_MODE_GUIDED) in core.due(3.6)
    core.on_ack(c.CommandAck(p.MAV_CMD_DO_SET_MODE, p.MAV_RESULT_DENIED), 3.6)
    assert core.refusal == "GUIDED refused (DENIED)"
    assert c.SetMode(p.ROVER_MODE_GUIDED) in core.due(4.7)
    arms = []
    for i in range(40, 420):
        now = i * 0.1
        core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, DISARMED), now)
        if c.Arm() in core.due(now):
            arms.append(round(now, 1))
            core.on_text(c.StatusText(2, "PreArm: AHRS: not using configured AHRS type"), now)
    assert core.stage(42.0) is c.Stage.ARMING
    assert arms[:3] == [4.0, 5.0, 7.0]
    assert all(b - a == 2.0 for a, b in itertools.pairwise(arms[2:]))  # at most arm_retry_max
    assert "PreArm: AHRS: not using configured AHRS type" in core.preflight(42.0)[0]
    core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, ARMED), 42.1)
    assert core.stage(42.1) is c.Stage.DRIVING
    assert core.refusal == ""
    core.on_command(0.5, 0.0, 42.1)
    assert targets(core.due(42.1)) == [c.VelocityTarget(0.5, 0.0, 0.0)]


def test_a_vehicle_that_reboots_is_started_over() -> None:
    core = make(arm=True)
    ready(core)
    core.on_boot_time(60_000, 0.0)
    core.on_command(0.5, 0.0, 0.0)
    assert targets(core.due(0.0))
    core.on_heartbeat(booting(), 0.5)  # INITIALISING again
    assert core.stage(0.5) is c.Stage.BOOTING
    assert core.reboots == 1
    assert not core.engaged
    assert "the vehicle rebooted (INITIALISING again): starting it over" in core.take_events()
    core.on_command(0.5, 0.0, 0.5)
    assert targets(core.due(0.5)) == []
    requests = core.due(2.6)
    assert c.RequestInterval(p.MSG_LOCAL_POSITION_NED, 50_000) in requests  # the streams again
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 3.0)
    assert c.SetMode(p.ROVER_MODE_GUIDED) in core.due(3.0)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, DISARMED), 3.5)
    assert c.Arm() in core.due(3.5)  # the back-off started over too


def test_a_boot_time_that_goes_back_is_a_reboot() -> None:
    core = make(arm=True)
    ready(core)
    core.on_boot_time(120_000, 0.0)
    core.on_boot_time(120_100, 0.1)
    assert core.reboots == 0
    core.on_boot_time(119_500, 0.15)  # within the slack: reordered, not a reboot
    assert core.reboots == 0
    core.on_boot_time(800, 0.2)
    assert core.reboots == 1
    assert core.stage(0.2) is c.Stage.BOOTING  # until a heartbeat says it is up
    core.on_heartbeat(heartbeat(p.ROVER_MODE_GUIDED, ARMED), 0.3)
    assert core.stage(0.3) is c.Stage.DRIVING  # came back GUIDED and armed: the bridge's


# --- telemetry ------------------------------------------------------------------------------


def test_the_pose_is_ned_to_enu_placed_on_the_map() -> None:
    core = make(map_origin=(10.0, 20.0), map_heading=math.pi / 2)
    core.on_link(True, 0.0)
    core.on_heartbeat(heartbeat(), 0.0)
    assert core.on_local_position(c.LocalPosition(1.0, 2.0, 0.5, 0.0), 0.0) is None  # no yaw yet
    core.on_attitude(c.Attitude(0.0, 0.2))  # heading north, turning clockwise
    out = core.on_local_position(c.LocalPosition(1.0, 2.0, 0.5, 0.0), 0.1)
    assert out is not None
    # ENU (2, 1, pi/2), rotated by pi/2 and moved to (10, 20): (9, 22, pi)
    assert (out.x, out.y, out.yaw) == pytest.approx((9.0, 22.0, math.pi))
    assert (out.v, out.w) == pytest.approx((0.5, -0.2))


# --- the preflight --------------------------------------------------------------------------


def test_the_preflight_in_words() -> None:
    core = make(arm=False)
    assert core.preflight(0.0) == ["no heartbeat from the vehicle (no link yet)"]
    core.on_link(False, 0.0, "tcp:127.0.0.1:5760: Connection refused")
    assert core.preflight(0.0) == [
        "no heartbeat from the vehicle (tcp:127.0.0.1:5760: Connection refused)"
    ]
    core.on_link(True, 0.0)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 0.0)
    assert core.preflight(0.0) == [
        "not in GUIDED (mode MANUAL): asked 0x",
        "no EKF origin: no LOCAL_POSITION_NED (set ekf_origin when there is no GPS)",
    ]
    operator = make(arm=False, set_guided=False)
    operator.on_link(True, 0.0)
    operator.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 0.0)
    assert operator.preflight(0.5) == [
        "not in GUIDED (mode MANUAL; set_guided: false: set it yourself)",
        "not armed (arm: false: arm it yourself)",
        "no EKF origin: no LOCAL_POSITION_NED (set ekf_origin when there is no GPS)",
    ]
    ready(core, 1.0)
    assert core.preflight(1.0) == []


def test_targets_ignored_when_the_position_does_not_change_while_commanding() -> None:
    core = make(ignored_after=2.0, moving_speed=0.05, moved_distance=0.02)
    ready(core)
    for i in range(31):
        now = 0.1 * i
        core.on_heartbeat(heartbeat(), now)
        core.on_command(0.5, 0.0, now)
        core.due(now)
        core.on_local_position(c.LocalPosition(0.0005 * i, 0.0, 0.0, 0.0), now)
    assert core.preflight(3.0) == [
        "targets ignored: no LOCAL_POSITION change while commanding for 3.0 s"
    ]
    moving = make(ignored_after=2.0)
    ready(moving)
    for i in range(31):
        now = 0.1 * i
        moving.on_heartbeat(heartbeat(), now)
        moving.on_command(0.5, 0.0, now)
        moving.due(now)
        moving.on_local_position(c.LocalPosition(0.05 * i, 0.0, 0.5, 0.0), now)
    assert moving.preflight(3.0) == []


def test_a_link_drop_stops_commanding_and_is_reported() -> None:
    core = make()
    ready(core)
    core.on_command(0.5, 0.0, 0.0)
    assert targets(core.due(0.0))
    core.on_link(False, 0.05, "tcp:127.0.0.1:5760: closed by the vehicle")
    core.on_command(0.5, 0.0, 0.1)
    assert targets(core.due(0.1)) == []
    assert core.take_events()[-1] == "link down: tcp:127.0.0.1:5760: closed by the vehicle"
    assert core.preflight(0.1) == [
        "no heartbeat from the vehicle (tcp:127.0.0.1:5760: closed by the vehicle)"
    ]
    assert core.reconnects == 1
    ready(core, 1.0)  # back, still GUIDED and armed: commanding resumes
    core.on_command(0.5, 0.0, 1.0)
    assert targets(core.due(1.0)) == [c.VelocityTarget(0.5, 0.0, 0.0)]


def test_a_ground_stations_heartbeat_is_not_the_vehicles() -> None:
    core = make()
    core.on_link(True, 0.0)
    core.on_heartbeat(c.Heartbeat(p.MAV_TYPE_GCS, p.MAV_AUTOPILOT_INVALID, 0, 0), 0.0)
    assert core.heartbeats == 0


def test_the_placement_comes_from_the_config() -> None:
    s = MavlinkBridgeConfig(map_origin=(1.0, 2.0), map_heading=0.5).settings()
    assert s.placement == MapPlacement((1.0, 2.0), 0.5)


# --- signing ---------------------------------------------------------------------------------


def test_a_vehicle_whose_signatures_fail_the_key_is_said_while_it_lasts() -> None:
    core = make(signing_key="vehicle.key")
    core.on_link(True, 0.0)
    core.on_signatures(4, 0, 1.0)
    core.on_signatures(3, 0, 2.0)
    why = (
        "7 messages from the vehicle refused for their signature: it signs with another key "
        "than signing_key, or not at all"
    )
    assert core.preflight(2.0) == ["no heartbeat from the vehicle", why]
    assert core.preflight(5.0) == ["no heartbeat from the vehicle", why]  # heartbeat_timeout 3 s
    assert core.preflight(5.1) == ["no heartbeat from the vehicle"]


def test_a_signing_vehicle_and_no_key_is_said_while_the_bridge_asks_in_vain() -> None:
    why = (
        "the vehicle signs its messages and no signing_key is set: it ignores the bridge's "
        "unsigned commands"
    )
    core = make()
    core.on_link(True, 0.0)
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 0.0)
    assert why not in core.preflight(0.0)  # nothing signed heard yet
    core.on_signatures(0, 5, 0.5)
    assert core.stage(0.5) is c.Stage.MODE
    assert core.preflight(0.5)[:2] == ["not in GUIDED (mode MANUAL): asked 0x", why]
    core.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 3.0)
    assert why not in core.preflight(3.6)  # nothing signed for heartbeat_timeout
    keyed = make(signing_key="vehicle.key")
    keyed.on_link(True, 0.0)
    keyed.on_heartbeat(heartbeat(p.ROVER_MODE_MANUAL, DISARMED), 0.0)
    keyed.on_signatures(0, 5, 0.5)
    assert why not in keyed.preflight(0.5)  # it signs too: its commands count
