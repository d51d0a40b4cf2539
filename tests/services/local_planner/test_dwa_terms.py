"""The DWA's evaluation terms (eq. 9 and 10) and their normalisation, on hand-built cases.

Fields are made by hand with binary-fraction cells, the robot's radius + safety margin is
0.225 m (never a tie with a field value), and every DwaConfig field is given explicitly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.clearance import DistanceField
from common.kinematics import RobotParams, RobotState, arc_pose, wrap_angle
from common.messages import TrackedObstacle
from services.local_planner.config import DwaConfig, Evaluation
from services.local_planner.dwa import DwaResult, evaluate

R_EFF = 0.225  # robot radius 0.125 + safety margin 0.1


def cfg(**kw: float) -> DwaConfig:
    base: dict[str, float] = {
        "v_samples": 3,
        "w_samples": 3,
        "horizon": 3.0,
        "dt": 0.125,
        "control_period": 0.25,
        "heading_weight": 0.5,
        "velocity_weight": 0.25,
        "clearance_weight": 0.75,
        "moving_weight": 1.25,
        "target_radius": 0.25,
        "reach": 0.6,
        "safety_margin": 0.1,
        "comfort_distance": 0.0,
        "moving_lookahead": 0.0,  # the held end pose has its own tests
        "clearance_scale": 0.0,  # dist divided by its plain sum (its floor has its own tests)
    }
    base.update(kw)
    return DwaConfig(**base)  # type: ignore[arg-type]


def robot(**kw: float) -> RobotParams:
    base = {
        "radius": 0.125,
        "max_speed": 1.0,
        "min_speed": 0.0,
        "max_yaw_rate": 1.0,
        "max_accel": 1.0,
        "max_brake": 4.0,
        "max_yaw_accel": 2.0,
    }
    base.update(kw)
    return RobotParams(**base)


def open_field(value: float = 10.0, half: float = 8.0, res: float = 0.125) -> DistanceField:
    n = round(2 * half / res)
    return DistanceField(np.full((n, n), value, dtype=np.float32), (-half, -half), res)


def north_wall_field(wall_y: float, half: float = 8.0, res: float = 0.125) -> DistanceField:
    """A wall filling y >= wall_y; each cell holds the distance from its north edge to it."""
    n = round(2 * half / res)
    north = -half + (np.arange(n) + 1) * res
    col = np.maximum(wall_y - north, 0.0).astype(np.float32)
    return DistanceField(np.tile(col[:, None], (1, n)), (-half, -half), res)


def end_pose(state: RobotState, v: float, w: float, c: DwaConfig) -> tuple[float, float, float]:
    return arc_pose(state.x, state.y, state.yaw, v, w, c.steps * c.dt)


def expected_head(pose: tuple[float, float, float], target: tuple[float, float]) -> float:
    bearing = math.atan2(target[1] - pose[1], target[0] - pose[0])
    return math.pi - abs(wrap_angle(bearing - pose[2]))


# ---------------------------------------------------------------- rollouts


def test_rollouts_are_exact_arcs() -> None:
    c = cfg(v_samples=3, w_samples=5, control_period=0.5)
    state = RobotState(x=1.25, y=-0.5, yaw=2.5, v=0.5, w=0.25)
    r = evaluate(state, (0.0, 3.0), robot(), c, open_field(), [], Evaluation.IMPROVED)
    n = 3 * 5
    assert r.trajectories.shape == (n, c.steps, 2)
    assert c.steps == 24
    assert any(w == 0.0 for _, w in r.candidates)  # a straight line among them
    for i, (v, w) in enumerate(r.candidates):
        for k in range(c.steps):
            x, y, _ = arc_pose(state.x, state.y, state.yaw, v, w, (k + 1) * c.dt)
            assert r.trajectories[i, k, 0] == pytest.approx(x, abs=1e-9)
            assert r.trajectories[i, k, 1] == pytest.approx(y, abs=1e-9)


def lagged_pose(
    state: RobotState, v: float, w: float, c: DwaConfig, curvature: float, k: int
) -> tuple[float, float]:
    """The rollout's pose after k steps of a first-order answer, step by exact arcs."""
    a_v, a_w = c.decays()
    x, y, yaw, vk, wk = state.x, state.y, state.yaw, state.v, state.w
    for _ in range(k):
        vk = v + (vk - v) * a_v
        wk = w + (wk - w) * a_w
        wk = max(-abs(vk) * curvature, min(abs(vk) * curvature, wk))
        x, y, yaw = arc_pose(x, y, yaw, vk, wk, c.dt)
    return x, y


@pytest.mark.parametrize("kinematics", ["unicycle", "car"])
def test_lagged_rollouts_close_on_the_command_from_the_measured_velocity(kinematics: str) -> None:
    # tau = dt / ln 2: half the gap closes each step.
    c = cfg(v_samples=3, w_samples=3, speed_tau=0.125 / math.log(2), yaw_tau=0.125 / math.log(4))
    assert c.decays() == pytest.approx((0.5, 0.25))
    rob = robot(kinematics=kinematics, min_turn_radius=1.0)
    state = RobotState(x=0.5, y=-0.25, yaw=0.75, v=0.5, w=-0.5)
    curvature = 1.0 if kinematics == "car" else math.inf
    r = evaluate(state, (0.0, 3.0), rob, c, open_field(), [], Evaluation.IMPROVED)
    for i, (v, w) in enumerate(r.candidates):
        for k in (1, 2, 5, c.steps):
            x, y = lagged_pose(state, v, w, c, curvature, k)  # trig, not rotations: 1e-8 apart
            assert r.trajectories[i, k - 1, 0] == pytest.approx(x, abs=1e-6)
            assert r.trajectories[i, k - 1, 1] == pytest.approx(y, abs=1e-6)


def test_a_lagging_vehicles_window_is_round_the_last_command() -> None:
    c = cfg(v_samples=3, w_samples=3, speed_tau=0.5, yaw_tau=0.25)
    state = RobotState(v=0.25, w=0.0)  # measured: the vehicle still trails the command
    r = evaluate(state, (3.0, 0.0), robot(), c, open_field(), [], Evaluation.IMPROVED, (0.75, 0.5))
    # round the command (0.75, 0.5): +1 m/s^2 (-4 braking) x 0.25 s and +-2 rad/s^2 x 0.25 s
    assert sorted({float(v) for v, _ in r.candidates}) == [0.0, 0.5, 1.0]
    assert sorted({float(w) for _, w in r.candidates}) == [0.0, 0.5, 1.0]
    plain = evaluate(state, (3.0, 0.0), robot(), cfg(v_samples=3, w_samples=3), open_field(), [],
                     Evaluation.IMPROVED, (0.75, 0.5))  # fmt: skip
    assert sorted({float(v) for v, _ in plain.candidates}) == [0.0, 0.25, 0.5]  # measured


# ---------------------------------------------------------------- head


def test_head_is_pi_minus_the_bearing_error_at_the_end_pose() -> None:
    c = cfg(v_samples=2, w_samples=3, control_period=0.5)
    state = RobotState(x=1.0, y=2.0, yaw=0.5, v=0.5)
    target = (6.0, -3.0)  # far off to the right: no rollout passes near it
    r = evaluate(state, target, robot(), c, open_field(), [], Evaluation.IMPROVED)
    for (v, w), head in zip(r.candidates, r.terms[:, 0], strict=True):
        assert head == pytest.approx(expected_head(end_pose(state, v, w, c), target), abs=1e-9)
    # the straight, fast rollout ends nearest the target's line: a hand check of one value
    i = int(np.flatnonzero((r.candidates[:, 0] == 1.0) & (r.candidates[:, 1] == 0.0))[0])
    x, y = 1.0 + 3.0 * math.cos(0.5), 2.0 + 3.0 * math.sin(0.5)
    assert r.terms[i, 0] == pytest.approx(math.pi - (0.5 - math.atan2(-3.0 - y, 6.0 - x)))


def test_head_of_a_target_straight_behind_the_end_is_zero() -> None:
    c = cfg(v_samples=1, w_samples=1)
    state = RobotState(v=1.0)  # one candidate: (1, 0), ends at (3, 0) facing east
    r = evaluate(state, (-2.0, 0.0), robot(), c, open_field(), [], Evaluation.TRADITIONAL)
    np.testing.assert_array_equal(r.candidates, [[1.0, 0.0]])
    assert r.terms[0, 0] == pytest.approx(0.0, abs=1e-12)


def test_head_is_pi_for_a_rollout_passing_within_target_radius() -> None:
    c = cfg(v_samples=1, w_samples=1, target_radius=0.25)
    state = RobotState(v=1.0)  # (1, 0) for 3 s: passes (1.5, 0), ends at (3, 0)
    near = (1.5, 0.2)  # 0.2 m from the rollout's poses at (1.5, 0)
    r = evaluate(state, near, robot(), c, open_field(), [], Evaluation.IMPROVED)
    assert r.terms[0, 0] == math.pi
    # the end pose alone would have scored it almost backwards
    assert expected_head((3.0, 0.0, 0.0), near) < 0.2
    # 0.3 m off the line: not reached, the end pose's bearing counts
    far = (1.5, 0.3)
    r = evaluate(state, far, robot(), c, open_field(), [], Evaluation.IMPROVED)
    assert r.terms[0, 0] == pytest.approx(expected_head((3.0, 0.0, 0.0), far), abs=1e-12)


def test_head_uses_the_given_target_in_both_modes() -> None:
    c = cfg(v_samples=2, w_samples=3, control_period=0.5)
    state = RobotState(yaw=1.0, v=0.5)
    for target in ((4.0, 4.0), (-3.0, 1.0)):
        heads = [
            evaluate(state, target, robot(), c, open_field(), [], mode).terms[:, 0]
            for mode in Evaluation
        ]
        np.testing.assert_array_equal(heads[0], heads[1])
        cand = evaluate(state, target, robot(), c, open_field(), [], Evaluation.IMPROVED).candidates
        expected = [expected_head(end_pose(state, v, w, c), target) for v, w in cand]
        np.testing.assert_allclose(heads[0], expected, atol=1e-9)


# ---------------------------------------------------------------- vel


def test_vel_is_the_forward_speed_and_zero_when_reversing() -> None:
    c = cfg(v_samples=5, w_samples=1, control_period=0.5)
    rb = robot(min_speed=-0.5, max_brake=1.0, max_accel=1.0)
    r = evaluate(RobotState(), (3.0, 0.0), rb, c, open_field(), [], Evaluation.TRADITIONAL)
    np.testing.assert_array_equal(r.candidates[:, 0], [-0.5, -0.25, 0.0, 0.25, 0.5])
    np.testing.assert_array_equal(r.terms[:, 1], [0.0, 0.0, 0.0, 0.25, 0.5])


# ---------------------------------------------------------------- dist


def test_dist_along_a_wall_is_its_clearance_less_radius_and_margin() -> None:
    c = cfg(v_samples=1, w_samples=1, reach=0.6)
    state = RobotState(x=-2.0, y=0.0625, v=1.0)  # drives east 3 m in row [0, 0.125]
    # wall at y = 0.625: the row's value is 0.625 - 0.125 = 0.5, so dist = 0.5 - 0.225
    r = evaluate(state, (5.0, 0.0), robot(), c, north_wall_field(0.625), [], Evaluation.IMPROVED)
    assert r.admissible.all()
    assert r.terms[0, 2] == pytest.approx(0.275, abs=1e-12)
    # a wall far away: capped at reach
    r = evaluate(state, (5.0, 0.0), robot(), c, north_wall_field(3.0), [], Evaluation.IMPROVED)
    assert r.terms[0, 2] == 0.6
    # an unbounded field is capped too
    r = evaluate(state, (5.0, 0.0), robot(), c, open_field(100.0), [], Evaluation.IMPROVED)
    assert r.terms[0, 2] == 0.6


def test_dist_is_the_minimum_along_the_rollout() -> None:
    # turning left toward a wall at y = 1.25: the field gets smaller along the arc
    c = cfg(v_samples=1, w_samples=3, control_period=0.25, horizon=1.5, reach=1.0)
    state = RobotState(v=0.5, w=0.5)  # w in {0, 0.5, 1}
    field = north_wall_field(1.25)
    r = evaluate(state, (5.0, 5.0), robot(max_speed=0.5), c, field, [], Evaluation.IMPROVED)
    for i, (v, w) in enumerate(r.candidates):
        ys = [arc_pose(0.0, 0.0, 0.0, v, w, (k + 1) * c.dt)[1] for k in range(c.steps)]
        ymax = max(ys)
        north = -8.0 + (math.floor((ymax + 8.0) / 0.125) + 1) * 0.125
        expected = min(1.0, 1.25 - north - R_EFF)
        assert expected > 0.0
        assert r.terms[i, 2] == pytest.approx(expected, abs=1e-12)
    assert r.terms[0, 2] > r.terms[1, 2] > r.terms[2, 2]  # harder left, nearer the wall


def test_dist_is_zero_for_a_rollout_that_collides() -> None:
    c = cfg(v_samples=1, w_samples=1, horizon=3.0)
    state = RobotState(v=1.0, yaw=math.pi / 2)  # north, 3 m: through a wall at y = 2
    r = evaluate(state, (0.0, 5.0), robot(), c, north_wall_field(2.0), [], Evaluation.IMPROVED)
    assert r.terms[0, 2] == 0.0
    # it meets the wall ~1.75 m out: able to stop (4 m/s^2), so it stays admissible
    assert r.admissible.all()


# ---------------------------------------------------------------- dist_m


def straight_run() -> tuple[RobotState, DwaConfig, RobotParams]:
    """One candidate: (1 m/s, 0) east from the origin for 3 s, sampled every 0.125 s."""
    return RobotState(v=1.0), cfg(v_samples=1, w_samples=1, reach=0.6), robot()


def test_dist_m_is_time_synchronised_a_mover_crossing_behind_the_robot() -> None:
    state, c, rb = straight_run()
    # crosses the rollout's line at x = 1 at t = 2 s, a second after the robot passed there;
    # the closest approach is at t = 1.5 s: robot (1.5, 0), mover (1, -0.5)
    mover = TrackedObstacle(6, 1.0, -2.0, 0.0, 1.0, 0.1)
    r = evaluate(state, (5.0, 0.0), rb, c, open_field(), [mover], Evaluation.IMPROVED)
    assert r.terms[0, 3] == pytest.approx(math.sqrt(0.5) - 0.1 - R_EFF, abs=1e-12)
    assert r.admissible.all()
    # a second later still: clear by more than reach
    late = TrackedObstacle(2, 1.0, -3.0, 0.0, 1.0, 0.1)
    r = evaluate(state, (5.0, 0.0), rb, c, open_field(), [late], Evaluation.IMPROVED)
    assert r.terms[0, 3] == 0.6


def test_dist_m_is_zero_for_a_mover_moving_into_the_rollout() -> None:
    state, c, rb = straight_run()
    # at t = 2 s both are at (2, 0)
    mover = TrackedObstacle(7, 2.0, -2.0, 0.0, 1.0, 0.1)
    r = evaluate(state, (5.0, 0.0), rb, c, open_field(), [mover], Evaluation.IMPROVED)
    assert r.terms[0, 3] == 0.0


def test_dist_m_takes_the_nearest_of_several_movers() -> None:
    state, c, rb = straight_run()
    a = TrackedObstacle(4, 1.0, -2.0, 0.0, 1.0, 0.1)  # sqrt(0.5) - 0.325
    b = TrackedObstacle(5, 0.0, 0.75, 0.0, 0.0, 0.25)  # parked; 0.75 - 0.475 at t = 0.125
    r = evaluate(state, (5.0, 0.0), rb, c, open_field(), [a, b], Evaluation.IMPROVED)
    d_b = math.hypot(0.125, 0.75) - 0.25 - R_EFF
    assert d_b < math.sqrt(0.5) - 0.1 - R_EFF
    assert r.terms[0, 3] == pytest.approx(d_b, abs=1e-12)


def test_dist_m_keeps_comfort_distance_more_room() -> None:
    state, _, rb = straight_run()
    c = cfg(v_samples=1, w_samples=1, reach=0.6, comfort_distance=0.125)
    mover = TrackedObstacle(6, 1.0, -2.0, 0.0, 1.0, 0.1)
    r = evaluate(state, (5.0, 0.0), rb, c, open_field(), [mover], Evaluation.IMPROVED)
    assert r.terms[0, 3] == pytest.approx(math.sqrt(0.5) - 0.1 - R_EFF - 0.125, abs=1e-12)


def test_traditional_ignores_moving_obstacles() -> None:
    state, c, rb = straight_run()
    mover = TrackedObstacle(7, 2.0, -2.0, 0.0, 1.0, 0.1)
    r = evaluate(state, (5.0, 0.0), rb, c, open_field(), [mover], Evaluation.TRADITIONAL)
    assert r.terms[0, 3] == 0.6  # no mover seen: the cap
    assert r.admissible.all()  # not excluded for meeting it


# ---------------------------------------------------------------- normalisation


def recomputed_scores(r: DwaResult, weights: list[float], scale: float = 0.0) -> np.ndarray:
    sub = r.terms[r.admissible]
    g = np.zeros(len(sub))
    for j, wgt in enumerate(weights):
        total = sub[:, j].sum()
        if j == 2:
            total = max(total, len(sub) * scale)
        if total > 0:
            g += wgt * sub[:, j] / total
    out = np.full(len(r.terms), -np.inf)
    out[r.admissible] = g
    return out


Case = tuple[RobotState, DwaConfig, RobotParams, DistanceField, list[TrackedObstacle]]


def busy_case() -> Case:
    """A wall north, a mover from the south-east: every term varies across candidates, and
    some candidates are not admissible."""
    c = cfg(v_samples=4, w_samples=5, control_period=0.5)
    rb = robot(max_brake=0.5)
    state = RobotState(x=0.0, y=0.0, yaw=0.3, v=0.5)
    field = north_wall_field(1.25)
    mover = TrackedObstacle(8, 2.5, -1.5, -0.25, 0.5, 0.25)
    return state, c, rb, field, [mover]


def test_scores_are_normalised_weighted_sums_improved() -> None:
    state, c, rb, field, movers = busy_case()
    r = evaluate(state, (4.0, 0.5), rb, c, field, movers, Evaluation.IMPROVED)
    assert r.admissible.any()
    assert not r.admissible.all()
    for j in range(4):
        assert len(np.unique(r.terms[r.admissible, j])) > 1, f"term {j} does not vary"
    w = [c.heading_weight, c.velocity_weight, c.clearance_weight, c.moving_weight]
    expected = recomputed_scores(r, w)
    np.testing.assert_allclose(r.scores[r.admissible], expected[r.admissible], rtol=1e-12)
    assert np.isneginf(r.scores[~r.admissible]).all()
    assert r.best == int(np.argmax(expected))
    assert (r.v, r.w) == tuple(r.candidates[r.best])


def test_scores_are_normalised_weighted_sums_traditional() -> None:
    state, c, rb, field, movers = busy_case()
    r = evaluate(state, (4.0, 0.5), rb, c, field, movers, Evaluation.TRADITIONAL)
    w = [c.heading_weight, c.velocity_weight, c.clearance_weight]  # no dist_m
    expected = recomputed_scores(r, w)
    np.testing.assert_allclose(r.scores[r.admissible], expected[r.admissible], rtol=1e-12)
    assert r.best == int(np.argmax(expected))


def test_moving_weight_matters_only_to_the_improved_evaluation() -> None:
    state, c, rb, field, movers = busy_case()
    c2 = cfg(v_samples=4, w_samples=5, control_period=0.5, moving_weight=5.0)
    trad = [
        evaluate(state, (4.0, 0.5), rb, k, field, movers, Evaluation.TRADITIONAL) for k in (c, c2)
    ]
    np.testing.assert_array_equal(trad[0].scores, trad[1].scores)
    imp = [evaluate(state, (4.0, 0.5), rb, k, field, movers, Evaluation.IMPROVED) for k in (c, c2)]
    adm = imp[0].admissible
    assert not np.array_equal(imp[0].scores[adm], imp[1].scores[adm])


def test_a_term_that_is_zero_everywhere_adds_nothing() -> None:
    # reversing only (v in [-0.75, -0.25]): vel is 0 for every candidate, its sum 0
    c = cfg(v_samples=3, w_samples=3, control_period=0.25)
    rb = robot(min_speed=-1.0, max_accel=1.0, max_brake=1.0)
    state = RobotState(v=-0.5)
    r = evaluate(state, (3.0, 1.0), rb, c, open_field(), [], Evaluation.IMPROVED)
    assert (r.candidates[:, 0] < 0).all()
    assert (r.terms[:, 1] == 0.0).all()
    assert r.admissible.all()
    assert np.isfinite(r.scores).all()
    w = [c.heading_weight, c.velocity_weight, c.clearance_weight, c.moving_weight]
    np.testing.assert_allclose(r.scores, recomputed_scores(r, w), rtol=1e-12)


def tighter_ahead_field(res: float = 0.125, half: float = 8.0) -> DistanceField:
    """0.35 m of clearance for x < 0 and 0.25 m from x = 0 on: every way forward is tighter
    than where the robot stands (a pallet's corner at a rack end), by 10 cm."""
    n = round(2 * half / res)
    west = -half + np.arange(n) * res < 0.0
    row = np.where(west, 0.35, 0.25).astype(np.float32)
    return DistanceField(np.tile(row[None, :], (n, 1)), (-half, -half), res)


def test_clearance_scale_floors_the_sum_dist_is_divided_by() -> None:
    state, c, rb, field, movers = busy_case()
    c = cfg(v_samples=4, w_samples=5, control_period=0.5, clearance_scale=0.5)
    r = evaluate(state, (4.0, 0.5), rb, c, field, movers, Evaluation.IMPROVED)
    sub = r.terms[r.admissible]
    assert sub[:, 2].sum() < len(sub) * 0.5  # the floor is what divides here
    w = [c.heading_weight, c.velocity_weight, c.clearance_weight, c.moving_weight]
    expected = recomputed_scores(r, w, scale=0.5)
    np.testing.assert_allclose(r.scores[r.admissible], expected[r.admissible], rtol=1e-12)
    assert r.best == int(np.argmax(expected))


def test_a_few_centimetres_of_clearance_do_not_outweigh_moving_at_all() -> None:
    """At rest where every way on is tighter: divided by their plain sum, the small
    clearances decide and the robot stays put for good; with the floor it drives on."""
    at = RobotState(x=-0.0625, y=0.0, yaw=0.0)
    field = tighter_ahead_field()
    plain = evaluate(at, (4.0, 0.0), robot(), cfg(), field, [], Evaluation.IMPROVED)
    assert plain.admissible.all()
    np.testing.assert_allclose(sorted(set(plain.terms[:, 2].round(6))), [0.025, 0.125])
    assert plain.v == 0.0
    floored = evaluate(
        at, (4.0, 0.0), robot(), cfg(clearance_scale=0.2), field, [], Evaluation.IMPROVED
    )
    assert (floored.v, floored.w) == (0.25, 0.0)


@pytest.mark.parametrize(
    ("wall_y", "radius", "why"),
    [
        (0.55, R_EFF, "0.2 m beyond the margin: the margin holds"),
        (0.4, 0.125, "within one margin of the margin: the bare radius"),
    ],
)
def test_the_safety_margin_gives_way_near_obstacles(wall_y: float, radius: float, why: str) -> None:
    """A robot at rest facing a wall: its standing candidate's clearance is measured against
    the radius and margin, or, once the robot is within one margin of the margin (a 0.75 m gap
    leaves no more), against its bare radius, so that it can move through at all."""
    at = RobotState(yaw=math.pi / 2)
    field = north_wall_field(wall_y)
    f0 = wall_y - 0.125  # the robot's cell's north edge is at y = 0.125
    r = evaluate(at, (0.0, 3.0), robot(), cfg(), field, [], Evaluation.IMPROVED)
    standing = int(np.flatnonzero((r.candidates == 0.0).all(axis=1))[0])
    assert r.terms[standing, 2] == pytest.approx(f0 - radius, abs=1e-6), why
