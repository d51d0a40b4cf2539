"""The dynamic window's three constraints (paper section 4.1): V_m ∩ V_d (eq. 5-6) and V_a (eq. 7).

Every state, limit and field here is made by hand; nothing relies on DwaConfig's defaults.
Limits and periods are binary fractions so that the window bounds are exact.
"""

from __future__ import annotations

import math

import numpy as np

from common.clearance import DistanceField
from common.kinematics import RobotParams, RobotState, arc_pose, limit_command
from common.messages import TrackedObstacle
from services.local_planner.config import DwaConfig, Evaluation
from services.local_planner.dwa import evaluate
from services.local_planner.rollouts import predict_movers
from services.local_planner.window import dynamic_window, sample_window


def cfg(**kw: float) -> DwaConfig:
    """A DwaConfig with every field given (the defaults are being tuned)."""
    base: dict[str, float] = {
        "v_samples": 5,
        "w_samples": 5,
        "horizon": 2.0,
        "dt": 0.125,
        "control_period": 0.25,
        "heading_weight": 1.0,
        "velocity_weight": 1.0,
        "clearance_weight": 1.0,
        "moving_weight": 1.0,
        "target_radius": 0.25,
        "reach": 1.0,
        "safety_margin": 0.1,
        "comfort_distance": 0.0,  # radius + margin = 0.225: never a tie with the fields' values
        "moving_lookahead": 0.0,  # the held end pose has its own tests
    }
    base.update(kw)
    return DwaConfig(**base)  # type: ignore[arg-type]


ROBOT = RobotParams(
    radius=0.125,
    max_speed=1.0,
    min_speed=0.0,
    max_yaw_rate=1.0,
    max_accel=0.5,
    max_brake=1.0,
    max_yaw_accel=2.0,
)


def open_field(
    x0: float = -4.0, y0: float = -4.0, size: float = 8.0, res: float = 0.125, value: float = 10.0
) -> DistanceField:
    """A square window [x0, x0 + size] x [y0, y0 + size] with no obstacle nearer than value."""
    n = round(size / res)
    return DistanceField(np.full((n, n), value, dtype=np.float32), (x0, y0), res)


def wall_field(
    wall_x: float, x0: float = -4.0, y0: float = -4.0, size: float = 8.0, res: float = 0.125
) -> DistanceField:
    """A wall filling x >= wall_x: each cell holds the distance from its east edge to the wall
    (a lower bound for every point of the cell, as the real fields are)."""
    n = round(size / res)
    east = x0 + (np.arange(n) + 1) * res
    row = np.maximum(wall_x - east, 0.0).astype(np.float32)
    return DistanceField(np.tile(row, (n, 1)), (x0, y0), res)


# ---------------------------------------------------------------- V_m ∩ V_d (eq. 5-6)


def test_window_at_rest() -> None:
    # v: brake/accel 1.0/0.5 m/s^2 over 0.25 s, floored at min_speed 0; w: 2 rad/s^2 * 0.25 s
    assert dynamic_window(RobotState(), ROBOT, cfg()) == (0.0, 0.125, -0.5, 0.5)


def test_window_mid_speed_uses_brake_down_and_accel_up() -> None:
    # slowing by max_brake * dt = 0.25, speeding up by max_accel * dt = 0.125
    assert dynamic_window(RobotState(v=0.5), ROBOT, cfg()) == (0.25, 0.625, -0.5, 0.5)


def test_window_brake_and_accel_limits_are_not_swapped() -> None:
    robot = RobotParams(max_accel=2.0, max_brake=0.25, max_speed=2.0, max_yaw_accel=2.0)
    # down by 0.25 * 0.25 = 0.0625, up by 2 * 0.25 = 0.5
    assert dynamic_window(RobotState(v=1.0), robot, cfg())[:2] == (0.9375, 1.5)


def test_window_at_max_speed_is_capped_by_v_max() -> None:
    assert dynamic_window(RobotState(v=1.0), ROBOT, cfg())[:2] == (0.75, 1.0)


def test_window_near_max_speed_is_cut_at_v_max() -> None:
    assert dynamic_window(RobotState(v=0.9375), ROBOT, cfg())[:2] == (0.6875, 1.0)


def test_window_reversing_speeds_up_with_accel_and_slows_with_brake() -> None:
    robot = RobotParams(min_speed=-0.5, max_accel=0.5, max_brake=1.0, max_yaw_accel=2.0)
    # v < 0: more negative is speeding up (accel 0.125), toward 0 is braking (0.25)
    assert dynamic_window(RobotState(v=-0.25), robot, cfg())[:2] == (-0.375, 0.0)
    # and the floor is min_speed
    assert dynamic_window(RobotState(v=-0.5), robot, cfg())[:2] == (-0.5, -0.25)


def test_window_forward_with_negative_min_speed_can_cross_zero() -> None:
    robot = RobotParams(min_speed=-1.0, max_accel=0.5, max_brake=1.0, max_yaw_accel=2.0)
    assert dynamic_window(RobotState(v=0.5), robot, cfg())[:2] == (0.25, 0.625)


def test_window_reversing_from_rest_is_an_acceleration() -> None:
    robot = RobotParams(min_speed=-1.0, max_accel=0.5, max_brake=2.0, max_yaw_accel=2.0)
    v_lo, v_hi, _, _ = dynamic_window(RobotState(), robot, cfg())
    # the robot's own limits: from rest, commanding full reverse for 0.25 s
    reachable, _ = limit_command(RobotState(), -1.0, 0.0, 0.25, robot)
    assert reachable == -0.125
    assert (v_lo, v_hi) == (-0.125, 0.125)


def test_window_yaw_rate_limits() -> None:
    # w in [w - 0.5, w + 0.5] cut at +-max_yaw_rate 1.0
    assert dynamic_window(RobotState(w=0.75), ROBOT, cfg())[2:] == (0.25, 1.0)
    assert dynamic_window(RobotState(w=-1.0), ROBOT, cfg())[2:] == (-1.0, -0.5)
    assert dynamic_window(RobotState(w=0.25), ROBOT, cfg())[2:] == (-0.25, 0.75)


def test_window_of_a_state_outside_V_m_collapses_to_the_nearest_limit() -> None:
    # faster and turning harder than the (lowered) limits allow: the window is one point,
    # the limit itself, which makes the robot brake (and unwind) as hard as it can
    state = RobotState(v=1.5, w=2.0)
    assert dynamic_window(state, ROBOT, cfg()) == (1.0, 1.0, 1.0, 1.0)
    state = RobotState(v=-0.75, w=-1.75)  # below min_speed 0 and beyond -max_yaw_rate
    assert dynamic_window(state, ROBOT, cfg()) == (0.0, 0.0, -1.0, -1.0)


def test_window_of_a_fast_state_that_can_brake_into_V_m_is_not_collapsed() -> None:
    robot = RobotParams(max_brake=4.0, max_yaw_accel=2.0)
    # 1.5 - 4 * 0.25 = 0.5 <= max_speed: an ordinary window inside V_m
    assert dynamic_window(RobotState(v=1.5), robot, cfg())[:2] == (0.5, 1.0)


# ---------------------------------------------------------------- sampling


def test_sample_window_shape_and_ends() -> None:
    c = cfg(v_samples=3, w_samples=5)
    cand = sample_window(RobotState(v=0.5), ROBOT, c)
    assert cand.shape == (15, 2)
    vs, ws = np.unique(cand[:, 0]), np.unique(cand[:, 1])
    np.testing.assert_array_equal(vs, [0.25, 0.4375, 0.625])
    np.testing.assert_array_equal(ws, [-0.5, -0.25, 0.0, 0.25, 0.5])
    # the full grid, every (v, w) pair once
    assert len({(float(v), float(w)) for v, w in cand}) == 15


def test_sample_window_puts_w_zero_in_when_the_grid_misses_it() -> None:
    c = cfg(v_samples=2, w_samples=4)  # linspace(-0.5, 0.5, 4) has no 0
    cand = sample_window(RobotState(), ROBOT, c)
    assert cand.shape == (8, 2)
    ws = np.unique(cand[:, 1])
    assert 0.0 in ws
    assert ws[0] == -0.5
    assert ws[-1] == 0.5  # the ends stay
    assert len(ws) == 4


def test_sample_window_no_w_zero_outside_the_window() -> None:
    c = cfg(v_samples=2, w_samples=4)
    cand = sample_window(RobotState(w=1.0), ROBOT, c)  # w in [0.5, 1.0]
    assert cand[:, 1].min() == 0.5
    assert cand[:, 1].max() == 1.0
    assert 0.0 not in cand[:, 1]


def test_sample_window_single_sample_stays_inside_the_window() -> None:
    c = cfg(v_samples=1, w_samples=1)
    v_lo, v_hi, w_lo, w_hi = dynamic_window(RobotState(w=1.0), ROBOT, c)
    cand = sample_window(RobotState(w=1.0), ROBOT, c)
    assert cand.shape == (1, 2)
    assert v_lo <= cand[0, 0] <= v_hi
    assert w_lo <= cand[0, 1] <= w_hi


def test_sample_window_single_samples_inside_the_window() -> None:
    cand = sample_window(RobotState(v=0.5), ROBOT, cfg(v_samples=1, w_samples=1))
    np.testing.assert_array_equal(cand, [[0.625, 0.0]])


# ---------------------------------------------------------------- V_a (eq. 7)


def _first_contact(v: float, w: float, steps: int, dt: float, wall_x: float, res: float) -> int:
    """The first rollout step whose pose the wall field calls a collision, recomputed here."""
    for k in range(steps):
        x, _, _ = arc_pose(0.0, 0.0, 0.0, v, w, (k + 1) * dt)
        east = -4.0 + (math.floor((x + 4.0) / res) + 1) * res
        if max(wall_x - east, 0.0) - 0.225 < 0.0:  # radius + safety_margin
            return k
    return -1


def test_braking_constraint_on_speed() -> None:
    """A wall 1 m ahead: at 1 m/s with 0.5 m/s^2 of brake the robot needs 1 m to stop and its
    disc meets the wall after ~0.75 m, so that candidate is out; 0.25 m/s needs 0.0625 m."""
    robot = RobotParams(
        radius=0.125, max_speed=1.0, max_accel=0.5, max_brake=0.5, max_yaw_accel=2.0
    )
    c = cfg(v_samples=2, w_samples=1, control_period=1.0, horizon=4.0, dt=0.125)
    state = RobotState(v=0.75)  # window [0.75 - 0.5, 0.75 + 0.5 cut at max_speed 1]
    res = 0.125
    field = wall_field(1.0, res=res)
    r = evaluate(state, (5.0, 0.0), robot, c, field, [], Evaluation.TRADITIONAL)
    np.testing.assert_array_equal(r.candidates, [[0.25, 0.0], [1.0, 0.0]])
    # both rollouts reach the wall within the horizon
    for v in (0.25, 1.0):
        assert _first_contact(v, 0.0, c.steps, c.dt, 1.0, res) >= 0
    k_fast = _first_contact(1.0, 0.0, c.steps, c.dt, 1.0, res)
    dist_fast = 1.0 * k_fast * c.dt  # arc length before the first colliding pose
    assert math.sqrt(2 * dist_fast * robot.max_brake) < 1.0
    k_slow = _first_contact(0.25, 0.0, c.steps, c.dt, 1.0, res)
    assert math.sqrt(2 * 0.25 * k_slow * c.dt * robot.max_brake) >= 0.25
    # ... even less the distance covered in one control period before braking can start
    assert math.sqrt(2 * 0.25 * (k_slow * c.dt - c.control_period) * robot.max_brake) >= 0.25
    np.testing.assert_array_equal(r.admissible, [True, False])
    assert r.best == 0
    assert (r.v, r.w) == (0.25, 0.0)
    # a late collision keeps the candidate but zeroes its clearance term
    assert r.terms[0, 2] == 0.0


def test_fast_candidates_are_admissible_without_obstacles() -> None:
    robot = RobotParams(max_brake=0.125, max_yaw_accel=0.125, max_speed=2.0)
    c = cfg(v_samples=3, w_samples=3, control_period=4.0)
    field = open_field(-10, -10, 20)
    r = evaluate(RobotState(v=1.0), (5.0, 0.0), robot, c, field, [], Evaluation.IMPROVED)
    assert r.admissible.all()


def test_braking_constraint_on_yaw_rate() -> None:
    """At 0.5 m/s a wall 0.625 m ahead is met by the 1 rad/s arc after ~0.375 m: the speed
    clause holds (4 m/s^2 of brake), only |w| <= sqrt(2 dist w'_b) can rule it out."""
    res = 0.125
    field = wall_field(0.625, res=res)
    state = RobotState(v=0.5, w=1.0)  # turning at the yaw-rate limit already
    c = cfg(v_samples=1, w_samples=2, control_period=0.25, horizon=2.0, dt=0.125)
    k = _first_contact(0.5, 1.0, c.steps, c.dt, 0.625, res)
    assert k >= 0
    dist = 0.5 * k * c.dt
    # even less a control period's travel, the speed clause holds
    assert math.sqrt(2 * (dist - 0.5 * c.control_period) * 4.0) >= 0.5

    def admissible_w1(max_yaw_accel: float) -> bool:
        robot = RobotParams(
            radius=0.125, max_speed=0.5, max_accel=0.5, max_brake=4.0, max_yaw_rate=1.0,
            max_yaw_accel=max_yaw_accel,
        )  # fmt: skip
        r = evaluate(state, (5.0, 0.0), robot, c, field, [], Evaluation.TRADITIONAL)
        (i,) = np.flatnonzero((r.candidates[:, 0] == 0.5) & (r.candidates[:, 1] == 1.0))
        return bool(r.admissible[i])

    assert math.sqrt(2 * dist * 0.5) < 1.0
    assert not admissible_w1(0.5)  # cannot stop turning before the wall
    assert math.sqrt(2 * (dist - 0.5 * c.control_period) * 4.0) >= 1.0
    assert admissible_w1(4.0)  # can


def test_robot_inside_its_margin_may_back_out_but_not_come_closer() -> None:
    """Starting within radius + safety_margin of a wall (the field is conservative), the robot
    may back out or stand still, but not drive closer."""
    robot = RobotParams(
        radius=0.125, min_speed=-0.5, max_accel=0.5, max_brake=0.5, max_yaw_accel=2.0
    )
    c = cfg(v_samples=3, w_samples=1, control_period=1.0)  # v in {-0.5, 0, 0.5}
    field = wall_field(0.25)  # the start cell holds 0.125 < 0.225
    r = evaluate(RobotState(), (5.0, 0.0), robot, c, field, [], Evaluation.TRADITIONAL)
    np.testing.assert_array_equal(r.candidates, [[-0.5, 0.0], [0.0, 0.0], [0.5, 0.0]])
    # forward: the next cell holds 0, closer than the start -> collision after 0.0625 m,
    # too soon to stop from 0.5 m/s; backing away or standing still is fine
    np.testing.assert_array_equal(r.admissible, [True, True, False])
    assert (r.v, r.w) == (-0.5, 0.0)


def test_nothing_admissible_gives_a_stop_command() -> None:
    robot = RobotParams(radius=0.125, max_accel=0.5, max_brake=0.5, max_yaw_accel=2.0)
    c = cfg(v_samples=3, w_samples=3, control_period=0.25)  # v in [0.875, 1.0]
    field = wall_field(0.5)  # contact within 0.25 m, stopping takes ~0.8 m
    r = evaluate(RobotState(v=1.0), (5.0, 0.0), robot, c, field, [], Evaluation.TRADITIONAL)
    assert not r.admissible.any()
    assert not r.found
    assert (r.best, r.v, r.w) == (-1, 0.0, 0.0)
    assert np.isneginf(r.scores).all()


# ---------------------------------------------------------------- predicted moving obstacles


MOVER_ROBOT = RobotParams(
    radius=0.125, max_speed=0.5, min_speed=0.0, max_accel=0.5, max_brake=1.0, max_yaw_rate=1.0,
    max_yaw_accel=0.5,
)  # fmt: skip


def test_rollout_meeting_a_mover_is_excluded() -> None:
    # a parked "mover" 1.5 m ahead: the straight rollout (0.5 m/s for 3 s) meets it, the
    # +-1 rad/s arcs (radius 0.5 m) never leave 1 m of the start
    c = cfg(v_samples=1, w_samples=3, control_period=2.0, horizon=3.0, dt=0.125)
    mover = TrackedObstacle(1, 1.5, 0.0, 0.0, 0.0, 0.25)
    state = RobotState(v=0.5)
    r = evaluate(state, (5.0, 0.0), MOVER_ROBOT, c, open_field(), [mover], Evaluation.IMPROVED)
    np.testing.assert_array_equal(r.candidates[:, 1], [-1.0, 0.0, 1.0])
    np.testing.assert_array_equal(r.admissible, [True, False, True])
    assert r.terms[1, 3] == 0.0
    # the traditional evaluation does not look at `moving`
    r = evaluate(state, (5.0, 0.0), MOVER_ROBOT, c, open_field(), [mover], Evaluation.TRADITIONAL)
    assert r.admissible.all()


def _hit_time(v: float, w: float, c: DwaConfig, mover: TrackedObstacle) -> float:
    for k in range(c.steps):
        t = (k + 1) * c.dt
        x, y, _ = arc_pose(0.0, 0.0, 0.0, v, w, t)
        d = math.hypot(x - (mover.x + mover.vx * t), y - (mover.y + mover.vy * t))
        if d - mover.radius - MOVER_ROBOT.radius - c.safety_margin <= 0.0:
            return t
    return math.inf


def _min_clearance(v: float, w: float, c: DwaConfig, mover: TrackedObstacle) -> float:
    """The rollout's closest approach to the mover's predicted disc over the horizon."""
    out = math.inf
    for k in range(c.steps):
        t = (k + 1) * c.dt
        x, y, _ = arc_pose(0.0, 0.0, 0.0, v, w, t)
        d = math.hypot(x - (mover.x + mover.vx * t), y - (mover.y + mover.vy * t))
        out = min(out, d - mover.radius - MOVER_ROBOT.radius - c.safety_margin)
    return out


def test_when_every_rollout_meets_a_mover_the_least_bad_ones_are_kept() -> None:
    """A wide disc coming head-on at 1 m/s: no rollout escapes it within 3 s. Kept are those
    that come least close to it over the horizon (dwa.evaluate: 'keep those that come least
    close'): here the full-speed, full-turn arcs, which swing out of its way, although they
    meet it sooner than standing still does."""
    c = cfg(v_samples=2, w_samples=3, control_period=2.0, horizon=3.0, dt=0.125)
    mover = TrackedObstacle(2, 4.0, 0.0, -1.0, 0.0, 1.5)
    state = RobotState(v=0.5)
    r = evaluate(state, (5.0, 0.0), MOVER_ROBOT, c, open_field(), [mover], Evaluation.IMPROVED)
    hits = np.array([_hit_time(v, w, c, mover) for v, w in r.candidates])
    assert np.isfinite(hits).all()
    closest = np.array([_min_clearance(v, w, c, mover) for v, w in r.candidates])
    np.testing.assert_array_equal(r.admissible, closest >= closest.max() - 1e-9)
    np.testing.assert_array_equal(r.candidates[r.admissible], [[0.5, -1.0], [0.5, 1.0]])
    assert r.found
    assert tuple(r.candidates[r.best]) in {(0.5, -1.0), (0.5, 1.0)}


def test_mover_rule_applies_after_braking_rule() -> None:
    """'Latest meeting' is taken over the V_a-admissible candidates only: a fast mover from
    behind meets the slow candidate first, but the fast one is out by V_a (a wall ahead)."""
    c = cfg(v_samples=2, w_samples=1, control_period=1.0, horizon=2.0, dt=0.125)
    robot = RobotParams(
        radius=0.125, max_speed=1.0, max_accel=0.5, max_brake=0.5, max_yaw_accel=2.0
    )
    mover = TrackedObstacle(3, -2.0, 0.0, 3.0, 0.0, 0.25)
    field = wall_field(1.0)
    r = evaluate(RobotState(v=0.75), (5.0, 0.0), robot, c, field, [mover], Evaluation.IMPROVED)
    np.testing.assert_array_equal(r.candidates, [[0.25, 0.0], [1.0, 0.0]])
    hits = [_hit_time(v, w, c, mover) for v, w in r.candidates]
    assert hits[0] < hits[1] < math.inf
    np.testing.assert_array_equal(r.admissible, [True, False])
    assert (r.v, r.w) == (0.25, 0.0)


# ---------------------------------------------------------------- the held end pose


def _parked_robot_cfg(lookahead: float) -> DwaConfig:
    # from rest the window reaches 0.125 m/s (0.5 m/s^2 x 0.25 s): every rollout ends within
    # 0.25 m of the start after the 2 s horizon
    return cfg(v_samples=2, w_samples=1, horizon=2.0, dt=0.125, moving_lookahead=lookahead)


def test_a_mover_that_runs_over_the_held_end_pose_excludes_the_rollout() -> None:
    """A mover 3 m off, crossing the robot's spot at t = 3 s, after the 2 s horizon: the
    rollouts alone never meet it, but a robot that stops where they end is run over."""
    mover = TrackedObstacle(6, 0.125, -3.0, 0.0, 1.0, 0.25)
    field = open_field()
    blind = evaluate(
        RobotState(), (5.0, 0.0), MOVER_ROBOT, _parked_robot_cfg(0.0), field, [mover],
        Evaluation.IMPROVED,
    )  # fmt: skip
    np.testing.assert_array_equal(blind.candidates, [[0.0, 0.0], [0.125, 0.0]])
    assert blind.admissible.all()
    assert not blind.threatened
    held = evaluate(
        RobotState(), (5.0, 0.0), MOVER_ROBOT, _parked_robot_cfg(2.0), field, [mover],
        Evaluation.IMPROVED,
    )  # fmt: skip
    assert held.threatened  # nothing clear of statics is clear of the mover
    np.testing.assert_array_equal(held.terms[:, 3], [0.0, 0.0])


def test_the_held_end_pose_counts_in_dist_m() -> None:
    """A mover crossing 1 m ahead at the end of the lookahead: dist_m is the held end pose's closest
    approach to it, 1 - x_end - (0.25 + 0.125 + 0.1) m, no longer the capped reach."""
    mover = TrackedObstacle(5, 1.0, -4.0, 0.0, 1.0, 0.25)
    field = open_field()
    blind = evaluate(
        RobotState(), (5.0, 0.0), MOVER_ROBOT, _parked_robot_cfg(0.0), field, [mover],
        Evaluation.IMPROVED,
    )  # fmt: skip
    np.testing.assert_allclose(blind.terms[:, 3], [1.0, 1.0])  # capped at reach
    held = evaluate(
        RobotState(), (5.0, 0.0), MOVER_ROBOT, _parked_robot_cfg(2.0), field, [mover],
        Evaluation.IMPROVED,
    )  # fmt: skip
    # the mover reaches y = 0 at t = 4 s, the last held step (horizon 2 s + 16 x 0.125 s)
    np.testing.assert_allclose(held.terms[:, 3], [0.525, 0.275], atol=1e-12)
    assert held.admissible.all()
    assert not held.threatened


def test_predicted_movers_keep_constant_velocity() -> None:
    movers = np.array([[1.0, 2.0, 0.5, -0.25, 0.3], [0.0, 0.0, 0.0, 0.0, 0.2]])
    out = predict_movers(movers, 4, 0.5)
    assert out.shape == (2, 4, 2)
    np.testing.assert_array_equal(out[0], [[1.25, 1.875], [1.5, 1.75], [1.75, 1.625], [2.0, 1.5]])
    np.testing.assert_array_equal(out[1], np.zeros((4, 2)))
    assert predict_movers(np.zeros((0, 5)), 3, 0.1).shape == (0, 3, 2)


def test_predicted_movers_stop_where_they_would_run_into_a_wall() -> None:
    # a wall filling x >= 2 on a 1/16 m field: a cell's value is 2 less its east edge, and a
    # mover of radius 0.25 stops before a cell below 0.25 - 2 x 0.0625 = 0.125 (x >= 1.8125)
    field = wall_field(2.0, res=0.0625)
    movers = np.array(
        [
            [0.5, 0.0, 0.5, 0.0, 0.25],  # heading into the wall
            [0.5, 1.0, -0.5, 0.0, 0.25],  # heading away from it
            [1.75, -1.0, 0.0, 0.25, 0.25],  # along it, 0.1875 clear
            [-5.0, 2.0, 0.5, 0.0, 0.25],  # coming in from outside the window
        ]
    )
    out = predict_movers(movers, 12, 0.25, field)
    into = [0.625 + 0.125 * k for k in range(10)] + [1.75, 1.75]  # 1.875 would touch: held
    np.testing.assert_array_equal(out[0, :, 0], into)
    np.testing.assert_array_equal(out[0, :, 1], np.zeros(12))
    np.testing.assert_array_equal(out[1:], predict_movers(movers[1:], 12, 0.25))
    # without a field: constant velocity through the wall
    assert predict_movers(movers, 12, 0.25)[0, -1, 0] == 2.0


def test_a_mover_behind_a_wall_does_not_run_over_the_held_end_pose() -> None:
    """The held end pose case above, with a wall across the mover's way (y in [-2, -1.5]):
    the mover stops at the wall instead of coming through it, and nothing is threatened."""
    res = 0.0625
    n = round(8.0 / res)
    lo = -4.0 + np.arange(n) * res  # each row's south edge
    col = np.where(lo + res <= -2.0, -2.0 - (lo + res), np.where(lo >= -1.5, lo + 1.5, 0.0))
    field = DistanceField(np.tile(col.astype(np.float32)[:, None], (1, n)), (-4.0, -4.0), res)
    mover = TrackedObstacle(6, 0.125, -3.0, 0.0, 1.0, 0.25)
    held = evaluate(
        RobotState(), (5.0, 0.0), MOVER_ROBOT, _parked_robot_cfg(2.0), field, [mover],
        Evaluation.IMPROVED,
    )  # fmt: skip
    assert held.admissible.all()
    assert not held.threatened
    np.testing.assert_array_equal(held.terms[:, 3], [1.0, 1.0])  # held at the wall: reach
