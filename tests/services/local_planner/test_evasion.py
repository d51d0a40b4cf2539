"""dwa.evade: ramps and turn-then-drive manoeuvres beyond the dynamic window, for a robot that
every window rollout leaves in a mover's way. Hand-made scenes; every config given in full."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.clearance import DistanceField
from common.kinematics import RobotParams, RobotState, step, wrap_angle
from common.messages import TrackedObstacle
from services.local_planner.config import DwaConfig, Evaluation
from services.local_planner.dwa import evaluate
from services.local_planner.evasion import RAMP, TURN_THEN_DRIVE, Evasion, evade
from services.local_planner.rollouts import command_is_clear
from services.local_planner.window import dynamic_window

ROBOT = RobotParams(
    radius=0.125, max_speed=1.0, min_speed=0.0, max_yaw_rate=2.0, max_accel=0.5, max_brake=1.0,
    max_yaw_accel=4.0,
)  # fmt: skip


def cfg(**kw: float) -> DwaConfig:
    base: dict[str, float] = {
        "v_samples": 5,
        "w_samples": 5,
        "horizon": 3.0,
        "dt": 0.125,
        "control_period": 0.25,
        "heading_weight": 1.0,
        "velocity_weight": 1.0,
        "clearance_weight": 1.0,
        "moving_weight": 1.0,
        "target_radius": 0.25,
        "reach": 1.0,
        "safety_margin": 0.1,
        "comfort_distance": 0.0,
        "moving_lookahead": 0.0,
        "evade_v_samples": 5,
        "evade_w_samples": 5,
        "evade_headings": 8,
    }
    base.update(kw)
    return DwaConfig(**base)  # type: ignore[arg-type]


def open_field(res: float = 0.125, value: float = 10.0) -> DistanceField:
    n = round(16.0 / res)
    return DistanceField(np.full((n, n), value, dtype=np.float32), (-8.0, -8.0), res)


def wall_ahead(wall_x: float, res: float = 0.125) -> DistanceField:
    """x >= wall_x blocked; each cell holds the distance from its east edge to the wall."""
    n = round(16.0 / res)
    east = -8.0 + (np.arange(n) + 1) * res
    row = np.maximum(wall_x - east, 0.0).astype(np.float32)
    return DistanceField(np.tile(row, (n, 1)), (-8.0, -8.0), res)


def replay(state: RobotState, ev: Evasion, c: DwaConfig, robot: RobotParams) -> np.ndarray:
    """The evasion's manoeuvre driven through common.kinematics.step, the world sim's model."""
    out = []
    s = state
    driving = False
    for _ in range(c.steps):
        kind, a, b = ev.goal
        if kind == RAMP:
            v_cmd, w_cmd = a, b
        else:
            err = wrap_angle(a - s.yaw)
            w_cmd = math.copysign(
                min(robot.max_yaw_rate, math.sqrt(2 * robot.max_yaw_accel * abs(err))), err
            )
            driving = driving or (abs(err) < 0.1 and abs(s.w) <= robot.max_yaw_accel * c.dt)
            v_cmd = b if driving else 0.0
        s = step(s, v_cmd, w_cmd, c.dt, robot)
        out.append((s.x, s.y))
    return np.array(out)


def clearance_to(traj: np.ndarray, mover: TrackedObstacle, c: DwaConfig) -> float:
    t = c.dt * np.arange(1, len(traj) + 1)
    d = np.hypot(traj[:, 0] - (mover.x + mover.vx * t), traj[:, 1] - (mover.y + mover.vy * t))
    return float((d - mover.radius - ROBOT.radius).min())


def test_a_robot_at_rest_drives_out_of_a_head_on_movers_way() -> None:
    """At rest, the window reaches 0.125 m/s: every rollout is still in the lane when a disc
    coming head-on at 0.75 m/s arrives. Evasion finds a manoeuvre that keeps farther from it
    than any of them and never touches it; its first command lies inside the dynamic window,
    and it is what the robot's own kinematics would drive."""
    c = cfg()
    state = RobotState()
    mover = TrackedObstacle(7, 2.5, 0.0, -0.75, 0.0, 0.3)
    field = open_field()
    r = evaluate(state, (5.0, 0.0), ROBOT, c, field, [mover], Evaluation.IMPROVED)
    assert r.threatened
    ev = evade(state, (5.0, 0.0), ROBOT, c, field, [mover])
    assert ev is not None
    v_lo, v_hi, w_lo, w_hi = dynamic_window(state, ROBOT, cfg(control_period=c.dt))
    assert v_lo <= ev.v <= v_hi
    assert w_lo <= ev.w <= w_hi
    traj = replay(state, ev, c, ROBOT)
    np.testing.assert_allclose(ev.trajectory, traj, atol=1e-9)
    window_best = max(clearance_to(tr, mover, c) for tr in r.trajectories)
    assert clearance_to(traj, mover, c) > max(window_best, 0.0)


def test_a_ramp_is_the_robots_kinematics_at_constant_command() -> None:
    """A robot already at speed, a mover closing from behind: the chosen ramp is the world
    sim's step() under a constant command, step for step."""
    c = cfg()
    state = RobotState(x=0.0, y=0.0, yaw=0.0, v=0.5, w=0.25)
    mover = TrackedObstacle(2, -1.5, 0.0, 1.5, 0.0, 0.3)
    ev = evade(state, (5.0, 0.0), ROBOT, c, open_field(), [mover])
    assert ev is not None
    np.testing.assert_allclose(ev.trajectory, replay(state, ev, c, ROBOT), atol=1e-9)


def test_a_robot_facing_a_wall_turns_on_the_spot_then_drives_off() -> None:
    """Facing a wall 0.35 m ahead (the disc 0.1 m from it), with a mover coming down the line
    it stands on: any forward arc runs into the wall or circles on the spot in the mover's way,
    so the way out is to face south (away from the mover) and drive."""
    c = cfg()
    state = RobotState()
    mover = TrackedObstacle(3, 0.0, 1.8, 0.0, -0.5, 0.3)
    field = wall_ahead(0.35)
    ev = evade(state, (5.0, 0.0), ROBOT, c, field, [mover])
    assert ev is not None
    assert ev.goal[0] == TURN_THEN_DRIVE
    assert ev.goal[1] == -math.pi / 2
    assert ev.violation == 0.0
    traj = replay(state, ev, c, ROBOT)
    np.testing.assert_allclose(ev.trajectory, traj, atol=1e-9)
    assert traj[:, 0].max() <= 0.35 - ROBOT.radius  # inside the margin: the bare radius


def test_no_evasion_when_every_manoeuvre_meets_a_wall() -> None:
    """At 1 m/s with a wall 0.45 m ahead the robot cannot stop in time whatever it does."""
    c = cfg()
    state = RobotState(v=1.0)
    mover = TrackedObstacle(4, -1.0, 0.0, 0.5, 0.0, 0.3)
    assert evade(state, (5.0, 0.0), ROBOT, c, wall_ahead(0.45), [mover]) is None


def test_the_first_step_of_an_evasion_passes_the_controllers_last_check() -> None:
    """At 0.75 m/s toward a wall 0.65 m ahead, a mover coming from behind on the left: the
    ramp that keeps farthest from the mover starts at full speed, which could not stop short
    of the wall on its arc (command_is_clear), so the controller would veto it and brake in
    the mover's way. The evasion takes the best ramp whose first step passes instead."""
    c = cfg()
    state = RobotState(yaw=0.4, v=0.75)
    mover = TrackedObstacle(5, -1.0, -1.5, 0.5, 0.5, 0.3)
    field = wall_ahead(0.65)
    ev = evade(state, (5.0, 0.0), ROBOT, c, field, [mover])
    assert ev is not None
    assert (ev.v, ev.w) == (0.625, 0.5)
    assert command_is_clear(state, ev.v, ev.w, ROBOT, c, field)
    assert not command_is_clear(state, 0.75, 0.5, ROBOT, c, field)  # the one it would have been


def test_an_evasion_does_not_stop_where_the_mover_is_still_coming() -> None:
    """A mover 3 m off coming down the lane the robot stands on, toward the wall that ends the
    lane; the target lies up the lane. Over the 3 s horizon no manoeuvre comes near the mover,
    so the horizon alone picks the best heading, which ends in the lane: the meeting is only put
    off. With the end pose held for moving_lookahead, as dist_m holds it, the robot leaves
    the lane instead."""
    state = RobotState(yaw=math.pi / 2)
    mover = TrackedObstacle(6, -3.0, 0.0, 0.5, 0.0, 0.3)
    field = wall_ahead(0.6)
    lane = mover.radius + ROBOT.radius
    blind = evade(state, (-5.0, 0.0), ROBOT, cfg(), field, [mover])
    assert blind is not None
    assert abs(blind.trajectory[-1, 1]) < lane  # still in the mover's way
    held = evade(state, (-5.0, 0.0), ROBOT, cfg(moving_lookahead=3.0), field, [mover])
    assert held is not None
    assert held.violation == 0.0
    end = held.trajectory[-1]
    # where the mover is once the lookahead is over (the wall stops it at x = 0.3)
    assert math.hypot(end[0] - min(-3.0 + 0.5 * 6.0, 0.3), end[1]) > lane


def test_an_evasion_keeps_its_manoeuvre_while_it_is_as_good() -> None:
    """Head-on, the ways out to the left and to the right are mirror images, equally good: the
    one followed the cycle before goes on (re-deciding between them every cycle spent the time
    a turn takes on turning back). A manoeuvre that is no longer among the best is dropped."""
    c = cfg()
    state = RobotState()
    mover = TrackedObstacle(7, 2.5, 0.0, -0.75, 0.0, 0.3)
    field = open_field()
    first = evade(state, (5.0, 0.0), ROBOT, c, field, [mover])
    assert first is not None
    kind, a, b = first.goal
    mirrored = (kind, -a, b) if kind == TURN_THEN_DRIVE else (kind, a, -b)
    assert mirrored != first.goal
    kept = evade(state, (5.0, 0.0), ROBOT, c, field, [mover], keep=mirrored)
    assert kept is not None
    assert kept.goal == mirrored
    assert kept.violation == pytest.approx(first.violation, abs=1e-9)
    head_on = evade(state, (5.0, 0.0), ROBOT, c, field, [mover], keep=(RAMP, 1.0, 0.0))
    assert head_on is not None
    assert head_on.goal == first.goal


def test_an_evasion_takes_the_widest_berth_round_a_mover_that_turned_back() -> None:
    """Following a mover down an aisle with a rack to the south, the mover turns back toward
    the robot. The least time inside the margin is a tight loop north and back east past the
    mover, with 4 mm between the discs as predicted: a guess of a mover's motion is never
    that good (a collision, warehouse_7149). The widest berth turns to face north and drives
    off, at 0.27 m."""
    robot = RobotParams(
        radius=0.25, max_speed=1.0, min_speed=-0.2, max_yaw_rate=1.5, max_accel=1.0,
        max_brake=1.0, max_yaw_accel=3.0,
    )  # fmt: skip
    c = DwaConfig(
        v_samples=21, w_samples=21, horizon=3.0, dt=0.1, control_period=0.1,
        heading_weight=0.05, velocity_weight=0.1, clearance_weight=0.2, moving_weight=0.4,
        target_radius=0.3, reach=0.6, safety_margin=0.05, clearance_scale=0.1,
        comfort_distance=0.5, moving_lookahead=3.0, evade_v_samples=9, evade_w_samples=13,
        evade_headings=16,
    )  # fmt: skip
    res, n = 0.05, 320
    south_edges = -8.0 + np.arange(n) * res
    rack = np.maximum(south_edges - (-0.6), 0.0).astype(np.float32)  # y <= -0.6 blocked
    field = DistanceField(np.tile(rack[:, None], (1, n)), (-8.0, -8.0), res)
    state = RobotState(x=0.0, y=0.0, yaw=-0.437, v=0.45, w=0.48)
    mover = TrackedObstacle(8, 1.708, -0.094, -0.328, 0.0, 0.394)
    ev = evade(state, (14.8, 0.43), robot, c, field, [mover])
    assert ev is not None
    assert ev.goal == (TURN_THEN_DRIVE, math.pi / 2, 1.0)
    t = c.dt * np.arange(1, c.steps + 1)
    gap = np.hypot(ev.trajectory[:, 0] - (mover.x + mover.vx * t), ev.trajectory[:, 1] - mover.y)
    assert float((gap - mover.radius - robot.radius).min()) > 0.25
