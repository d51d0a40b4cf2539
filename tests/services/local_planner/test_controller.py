"""LocalPlanner: turning on the spot, stuck detection and recovery, driven by explicit times.

The robot never moves between calls unless a test moves it: the planner only sees the states
it is given. Times are binary fractions so that window arithmetic is exact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.clearance import DistanceField, known_map_field
from common.grid import OccupancyGrid
from common.kinematics import RobotParams, RobotState
from common.messages import LocalState, TrackedObstacle
from common.movers import static_points
from services.local_planner.config import ControllerConfig, DwaConfig, Evaluation
from services.local_planner.controller import LocalPlanner

ROBOT = RobotParams(
    radius=0.25,
    max_speed=1.0,
    min_speed=0.0,
    max_yaw_rate=1.5,
    max_accel=1.0,
    max_brake=1.0,
    max_yaw_accel=3.0,
)
DWA = DwaConfig(
    v_samples=5,
    w_samples=5,
    horizon=2.0,
    dt=0.125,
    control_period=0.125,
    heading_weight=1.0,
    velocity_weight=1.0,
    clearance_weight=1.0,
    moving_weight=1.0,
    target_radius=0.25,
    reach=0.5,
    safety_margin=0.05,
    comfort_distance=0.0,
    moving_lookahead=0.0,
    evade_v_samples=5,
    evade_w_samples=5,
    evade_headings=8,
)
NO_POINTS = np.zeros((0, 2))


def control(**kw: float) -> ControllerConfig:
    base: dict[str, float] = {
        "rotate_above": 1.25,
        "rotate_below": 0.25,
        "stuck_time": 1.0,
        "min_progress": 0.25,
        "rotate_time": 0.5,
        "rotate_rate": 0.75,
        "max_recoveries": 2,
    }
    base.update(kw)
    return ControllerConfig(**base)  # type: ignore[arg-type]


_KNOWN: DistanceField | None = None


def known() -> DistanceField:
    global _KNOWN
    if _KNOWN is None:
        grid = OccupancyGrid(np.zeros((20, 20), dtype=np.bool_), 1.0)
        _KNOWN = known_map_field(grid, resolution=0.125, margin=1.0)
    return _KNOWN


def planner(**kw: float) -> LocalPlanner:
    return LocalPlanner(ROBOT, known(), Evaluation.IMPROVED, DWA, control(**kw))


AT = RobotState(x=10.0, y=10.0, yaw=0.0)
AHEAD = (15.0, 10.0)  # bearing 0 from AT


def at_yaw(yaw: float) -> RobotState:
    return RobotState(x=10.0, y=10.0, yaw=yaw)


# ---------------------------------------------------------------- turning on the spot


@pytest.mark.parametrize(
    ("target", "sign"), [((5.0, 10.0), 1.0), ((10.0, 5.0), -1.0), ((10.0, 15.0), 1.0)]
)
def test_target_behind_rotates_in_place_toward_it(target: tuple[float, float], sign: float) -> None:
    lp = planner()
    cmd = lp.step(0.0, AT, target, NO_POINTS, [])
    assert cmd.state is LocalState.ROTATING
    assert (cmd.v, cmd.w) == (0.0, sign * 0.75)
    assert cmd.dwa is None


def test_rotation_hysteresis() -> None:
    lp = planner(stuck_time=100.0)
    # target due east; the robot's bearing error to it is -yaw
    assert lp.step(0.0, at_yaw(-1.0), AHEAD, NO_POINTS, []).state is LocalState.DRIVING  # < 1.25
    cmd = lp.step(0.125, at_yaw(-1.5), AHEAD, NO_POINTS, [])  # > rotate_above
    assert cmd.state is LocalState.ROTATING
    assert cmd.w == 0.75  # target to the left
    for t, yaw in [(0.25, -1.0), (0.375, -0.5), (0.5, -0.3)]:  # between the thresholds
        assert lp.step(t, at_yaw(yaw), AHEAD, NO_POINTS, []).state is LocalState.ROTATING
    cmd = lp.step(0.625, at_yaw(-0.2), AHEAD, NO_POINTS, [])  # < rotate_below: drive
    assert cmd.state is LocalState.DRIVING
    assert cmd.dwa is not None
    # and back above rotate_below but below rotate_above: keeps driving
    assert lp.step(0.75, at_yaw(-1.0), AHEAD, NO_POINTS, []).state is LocalState.DRIVING


def test_turning_slows_into_the_heading_and_hands_over_nearly_at_rest() -> None:
    lp = planner(stuck_time=100.0)
    # target due east; the robot's bearing error to it is -yaw
    cmd = lp.step(0.0, at_yaw(-1.5), AHEAD, NO_POINTS, [])
    assert (cmd.state, cmd.w) == (LocalState.ROTATING, 0.75)  # could stop in 1.5 rad: full rate
    # within rotate_below but still turning faster than the DWA's window can stop
    # (max_yaw_accel x control_period = 0.375 rad/s): keeps turning, at the rate that still
    # stops on the heading, sqrt(2 x 3 x 0.0625)
    turning = RobotState(x=10.0, y=10.0, yaw=-0.0625, w=0.5)
    cmd = lp.step(0.125, turning, AHEAD, NO_POINTS, [])
    assert cmd.state is LocalState.ROTATING
    assert cmd.w == math.sqrt(0.375)
    # slow enough: the DWA takes over
    settled = RobotState(x=10.0, y=10.0, yaw=-0.0625, w=0.375)
    assert lp.step(0.25, settled, AHEAD, NO_POINTS, []).state is LocalState.DRIVING


def test_no_blind_rotation_with_a_mover_close() -> None:
    lp = planner()
    # a mover heading at the robot, 1.5 m off, coming at 0.5 m/s
    mover = TrackedObstacle(1, 11.5, 10.0, -0.5, 0.0, 0.25)
    cmd = lp.step(0.0, AT, (5.0, 10.0), NO_POINTS, [mover])
    assert cmd.state is not LocalState.ROTATING
    assert cmd.dwa is not None
    # far away and moving off: rotation as usual
    far = TrackedObstacle(2, 16.0, 10.0, 0.5, 0.0, 0.25)
    assert planner().step(0.0, AT, (5.0, 10.0), NO_POINTS, [far]).state is LocalState.ROTATING


# ---------------------------------------------------------------- stuck handling


def test_no_progress_recovers_alternating_then_stuck() -> None:
    lp = planner()  # stuck_time 1, rotate_time 0.5, max_recoveries 2
    statuses: dict[float, tuple[LocalState, float]] = {}
    for k in range(0, 21):
        t = k * 0.25
        cmd = lp.step(t, AT, AHEAD, NO_POINTS, [])
        statuses[t] = (cmd.state, cmd.w)
    # 0 .. 0.75: driving (the robot just does not move)
    for t in (0.0, 0.25, 0.5, 0.75):
        assert statuses[t][0] is LocalState.DRIVING
    # 1.0: a second without progress -> first recovery, toward the target's side (bearing 0
    # counts as left), for 0.5 s
    assert statuses[1.0] == (LocalState.RECOVERING, 0.75)
    assert statuses[1.25] == (LocalState.RECOVERING, 0.75)
    # the window restarts when the rotation ends (1.5)
    for t in (1.5, 1.75, 2.0, 2.25):
        assert statuses[t][0] is LocalState.DRIVING, t
    # 2.5: second recovery, the other side
    assert statuses[2.5] == (LocalState.RECOVERING, -0.75)
    assert statuses[2.75] == (LocalState.RECOVERING, -0.75)
    for t in (3.0, 3.25, 3.5, 3.75):
        assert statuses[t][0] is LocalState.DRIVING, t
    # 4.0: max_recoveries used up -> STUCK, and it stays so
    for t in (4.0, 4.25, 5.0):
        assert statuses[t] == (LocalState.STUCK, 0.0), t


def test_first_recovery_turns_toward_a_target_on_the_right() -> None:
    lp = planner()
    target = (15.0, 9.5)  # slightly right: bearing < 0
    for t in (0.0, 0.5):
        assert lp.step(t, AT, target, NO_POINTS, []).state is LocalState.DRIVING
    cmd = lp.step(1.0, AT, target, NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.RECOVERING, 0.0, -0.75)
    lp.step(1.5, AT, target, NO_POINTS, [])
    cmd = lp.step(2.5, AT, target, NO_POINTS, [])
    assert (cmd.state, cmd.w) == (LocalState.RECOVERING, 0.75)


def test_recovery_rotation_commands_have_no_dwa_result() -> None:
    lp = planner()
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    lp.step(1.0, AT, AHEAD, NO_POINTS, [])  # starts the recovery
    cmd = lp.step(1.25, AT, AHEAD, NO_POINTS, [])
    assert cmd.state is LocalState.RECOVERING
    assert cmd.dwa is None


def test_progress_restarts_the_window() -> None:
    lp = planner()  # min_progress 0.25 per stuck_time 1
    xs = {0.0: 10.0, 0.5: 10.125, 0.75: 10.3, 1.5: 10.4, 1.75: 10.6}
    for t, x in xs.items():
        cmd = lp.step(t, RobotState(x=x, y=10.0), AHEAD, NO_POINTS, [])
        assert cmd.state is LocalState.DRIVING, t
    # 0.75 (0.3 m closer than at 0) and 1.75 (0.3 m closer than at 0.75) restarted the window;
    # without the second, 1.75 itself would have been a second without progress
    cmd = lp.step(2.75, RobotState(x=10.6, y=10.0), AHEAD, NO_POINTS, [])
    assert cmd.state is LocalState.RECOVERING


def test_small_steps_add_up_to_progress() -> None:
    lp = planner()
    for k in range(0, 12):
        t = k * 0.25
        x = 10.0 + 0.125 * k  # 0.5 m/s: 0.125 m per call, 0.5 m per second
        cmd = lp.step(t, RobotState(x=x, y=10.0), AHEAD, NO_POINTS, [])
        assert cmd.state is LocalState.DRIVING, t


def test_new_target_resets_the_recovery_count() -> None:
    lp = planner()
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    assert lp.step(1.0, AT, AHEAD, NO_POINTS, []).w == 0.75  # recovery 1 of 2
    lp.step(1.5, AT, AHEAD, NO_POINTS, [])
    # a new target (also dead ahead) at 1.75: the count and the window start over
    other = (16.0, 10.0)
    assert lp.step(1.75, AT, other, NO_POINTS, []).state is LocalState.DRIVING
    assert lp.step(2.5, AT, other, NO_POINTS, []).state is LocalState.DRIVING  # window from 1.75
    cmd = lp.step(2.75, AT, other, NO_POINTS, [])
    assert (cmd.state, cmd.w) == (LocalState.RECOVERING, 0.75)  # the first again, not -0.75
    lp.step(3.25, AT, other, NO_POINTS, [])
    assert lp.step(4.25, AT, other, NO_POINTS, []).w == -0.75  # second
    assert lp.step(5.75, AT, other, NO_POINTS, []).state is LocalState.STUCK


def test_reset_clears_stuck() -> None:
    lp = planner(max_recoveries=0)
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    assert lp.step(1.0, AT, AHEAD, NO_POINTS, []).state is LocalState.STUCK
    lp.reset()
    assert lp.step(1.125, AT, AHEAD, NO_POINTS, []).state is LocalState.DRIVING
    assert lp.step(2.125, AT, AHEAD, NO_POINTS, []).state is LocalState.STUCK


def test_reset_cancels_a_recovery_rotation() -> None:
    lp = planner()
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    assert lp.step(1.0, AT, AHEAD, NO_POINTS, []).state is LocalState.RECOVERING
    lp.reset()
    assert lp.step(1.125, AT, AHEAD, NO_POINTS, []).state is LocalState.DRIVING


def test_time_held_by_the_node_pauses_the_progress_window() -> None:
    lp = planner()  # stuck_time 1
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    lp.step(0.5, AT, AHEAD, NO_POINTS, [])
    for t in (0.75, 2.0, 5.0):  # held: an input was stale
        lp.hold(t)
    # 0.75 s without progress before the hold, none from 0.75 to 5.25 (held)
    assert lp.step(5.25, AT, AHEAD, NO_POINTS, []).state is LocalState.DRIVING
    assert lp.step(5.5, AT, AHEAD, NO_POINTS, []).state is LocalState.RECOVERING  # 1 s in all


def test_nothing_admissible_while_moving_brakes() -> None:
    # a wall filling x >= 10.5, each cell holding the distance from its east edge to it
    east = -5.0 + (np.arange(400) + 1) * 0.125
    row = np.maximum(10.5 - east, 0.0).astype(np.float32)
    wall = DistanceField(np.tile(row, (400, 1)), (-5.0, -5.0), 0.125)
    lp = LocalPlanner(ROBOT, wall, Evaluation.IMPROVED, DWA, control())
    # 0.875 m/s with 0.3 m of clearance: every rollout meets the wall too soon to stop
    moving = RobotState(x=10.0, y=10.0, v=0.875)
    cmd = lp.step(0.0, moving, AHEAD, NO_POINTS, [])
    assert cmd.dwa is not None
    assert not cmd.dwa.found
    # brakes straight first; turning on the spot waits until the robot has stopped
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.BRAKING, 0.0, 0.0)


def test_dwa_command_is_passed_through() -> None:
    lp = planner()
    cmd = lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    assert cmd.state is LocalState.DRIVING
    assert cmd.dwa is not None
    assert cmd.dwa.found
    assert (cmd.v, cmd.w) == (cmd.dwa.v, cmd.dwa.w)


def test_traditional_mode_is_passed_to_the_dwa() -> None:
    lp = LocalPlanner(ROBOT, known(), Evaluation.TRADITIONAL, DWA, control())
    mover = TrackedObstacle(3, 12.0, 10.0, 0.0, 0.0, 0.25)  # parked ahead
    cmd = lp.step(0.0, AT, AHEAD, NO_POINTS, [mover])
    assert cmd.dwa is not None
    assert (cmd.dwa.terms[:, 3] == DWA.reach).all()  # dist_m not evaluated


# ---------------------------------------------------------------- static_points


def test_static_points_drops_points_on_tracked_discs() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.3, 0.0], [1.5, 0.0], [3.0, 3.0], [1.0, 0.39]])
    mover = TrackedObstacle(4, 1.0, 0.0, 0.5, 0.0, 0.25)
    kept = static_points(pts, [mover], margin=0.125)
    # within 0.375 of (1, 0) goes: (1, 0) and (1.3, 0); (1, 0.39) stays
    np.testing.assert_array_equal(kept, [[0.0, 0.0], [1.5, 0.0], [3.0, 3.0], [1.0, 0.39]])


def test_static_points_several_movers_and_edge_cases() -> None:
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    a = TrackedObstacle(5, 0.0, 0.0, 0.0, 0.0, 0.25)
    b = TrackedObstacle(6, 4.0, 0.25, 0.0, 0.0, 0.25)
    np.testing.assert_array_equal(static_points(pts, [a, b], margin=0.0), [[2.0, 0.0]])
    # a point exactly on the disc + margin boundary goes too; just beyond it stays
    edge = np.array([[0.5, 0.0], [0.5, 0.125]])
    np.testing.assert_array_equal(static_points(edge, [a], margin=0.25), [[0.5, 0.125]])
    np.testing.assert_array_equal(static_points(pts, []), pts)
    assert static_points(np.zeros((0, 2)), [a]).shape == (0, 2)
    assert static_points(np.array([1.0, 2.0]), []).shape == (1, 2)


def test_threat_interrupts_a_recovery_rotation() -> None:
    """During a recovery rotation a threatening mover hands control back to the DWA (or to
    evasion, when the window has no way out of its path)."""
    lp = planner()
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    assert lp.step(1.0, AT, AHEAD, NO_POINTS, []).state is LocalState.RECOVERING
    mover = TrackedObstacle(13, 11.25, 10.0, -0.5, 0.0, 0.25)
    cmd = lp.step(1.25, AT, AHEAD, NO_POINTS, [mover])
    assert cmd.dwa is not None
    assert cmd.state in (LocalState.DRIVING, LocalState.BRAKING, LocalState.EVADING)
    assert math.isfinite(cmd.v)


def test_turning_on_the_spot_does_not_count_as_being_stuck() -> None:
    lp = planner(stuck_time=1.0)
    # target due east, robot facing west: turns on the spot for 2 s (the test turns it)
    for k in range(0, 8):
        t = k * 0.25
        yaw = math.pi - 0.375 * k  # not yet below rotate_below
        assert lp.step(t, at_yaw(yaw), AHEAD, NO_POINTS, []).state is LocalState.ROTATING
    cmd = lp.step(2.0, at_yaw(0.0), AHEAD, NO_POINTS, [])  # aligned: the DWA's turn
    assert cmd.state is LocalState.DRIVING


def test_a_mover_no_window_rollout_escapes_makes_the_robot_evade() -> None:
    """At rest facing a target 4 m ahead, a disc coming head-on: the window's slow rollouts all
    stay in its way, so the planner follows dwa.evade's manoeuvre instead of braking."""
    lp = planner()
    at = RobotState(10.0, 10.0, 0.0)
    mover = TrackedObstacle(8, 12.0, 10.0, -0.75, 0.0, 0.3)
    cmd = lp.step(0.0, at, (14.0, 10.0), NO_POINTS, [mover])
    assert cmd.state is LocalState.EVADING
    assert cmd.dwa is not None
    assert cmd.dwa.threatened
    assert cmd.evasion is not None
    assert (cmd.v, cmd.w) == (cmd.evasion.v, cmd.evasion.w)
    assert cmd.w != 0.0  # it turns out of the lane


def test_an_evasion_goes_on_for_evade_hold_after_the_threat() -> None:
    """Handing back to the DWA the first cycle a mover looks harmless made the two alternate
    (each undoing the other) while the mover came on: evasion is held for evade_hold."""
    lp = planner(stuck_time=100.0)  # evade_hold: the default 1 s; no recovery meanwhile
    at = RobotState(10.0, 10.0, 0.0)
    coming = TrackedObstacle(11, 12.0, 10.0, -0.75, 0.0, 0.3)
    assert lp.step(0.0, at, (14.0, 10.0), NO_POINTS, [coming]).state is LocalState.EVADING
    # The same mover, now standing aside: no rollout meets it, yet the evasion goes on ...
    aside = TrackedObstacle(12, 12.0, 12.5, 0.0, 0.0, 0.3)
    cmd = lp.step(0.5, at, (14.0, 10.0), NO_POINTS, [aside])
    assert cmd.dwa is not None
    assert not cmd.dwa.threatened
    assert cmd.state is LocalState.EVADING
    # ... until evade_hold has passed since the last threatened cycle, and not without movers.
    assert lp.step(1.125, at, (14.0, 10.0), NO_POINTS, [aside]).state is LocalState.DRIVING
    held = planner(stuck_time=100.0)
    held.step(0.0, at, (14.0, 10.0), NO_POINTS, [coming])
    assert held.step(0.25, at, (14.0, 10.0), NO_POINTS, []).state is LocalState.DRIVING


def test_without_evade_hold_the_dwa_takes_over_at_once() -> None:
    lp = LocalPlanner(
        ROBOT, known(), Evaluation.IMPROVED, DWA, control(evade_hold=0.0, stuck_time=100.0)
    )
    at = RobotState(10.0, 10.0, 0.0)
    coming = TrackedObstacle(11, 12.0, 10.0, -0.75, 0.0, 0.3)
    assert lp.step(0.0, at, (14.0, 10.0), NO_POINTS, [coming]).state is LocalState.EVADING
    aside = TrackedObstacle(12, 12.0, 12.5, 0.0, 0.0, 0.3)
    assert lp.step(0.5, at, (14.0, 10.0), NO_POINTS, [aside]).state is LocalState.DRIVING


# ---------------------------------------------------------------- backing off


def wall_points(x: float) -> np.ndarray:
    """Scan hits along the line x [m], from y = 9 to 11."""
    ys = np.arange(9.0, 11.0001, 0.0625)
    return np.column_stack([np.full(len(ys), x), ys])


def test_a_robot_crowded_by_a_wall_ahead_backs_off_instead_of_turning() -> None:
    """0.04 m from a wall ahead (inside the 0.05 m margin) with the target beyond it, a robot
    that can reverse backs straight off at reverse_speed for rotate_time, as Nav2's back-up
    behaviour does: turning on the spot would leave the wall where it is."""
    robot = RobotParams(**{**ROBOT.__dict__, "min_speed": -0.2})
    lp = LocalPlanner(robot, known(), Evaluation.IMPROVED, DWA, control())
    wall = wall_points(10.29)
    for t in (0.0, 0.5):
        assert lp.step(t, AT, AHEAD, wall, []).state is not LocalState.RECOVERING
    cmd = lp.step(1.0, AT, AHEAD, wall, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.RECOVERING, -0.2, 0.0)
    cmd = lp.step(1.25, AT, AHEAD, wall, [])  # the recovery goes on
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.RECOVERING, -0.2, 0.0)
    assert lp.refused == 0


def test_a_robot_that_cannot_back_off_turns_as_before() -> None:
    """The same wall with another 0.04 m behind: backing is not clear, so it turns; and a
    robot that cannot reverse turns too."""
    robot = RobotParams(**{**ROBOT.__dict__, "min_speed": -0.2})
    slot = np.vstack([wall_points(10.29), wall_points(9.71)])
    for lp, points in [
        (LocalPlanner(robot, known(), Evaluation.IMPROVED, DWA, control()), slot),
        (planner(), wall_points(10.29)),
    ]:
        lp.step(0.0, AT, AHEAD, points, [])
        lp.step(0.5, AT, AHEAD, points, [])
        cmd = lp.step(1.0, AT, AHEAD, points, [])
        assert (cmd.state, cmd.v, cmd.w) == (LocalState.RECOVERING, 0.0, 0.75)


# ---------------------------------------------------------------- turning starts from rest


def test_a_turn_on_the_spot_waits_until_the_robot_has_stopped() -> None:
    """A target behind a robot still driving at 0.5 m/s: it brakes straight (w = 0) before it
    turns on the spot, since v = 0 with w != 0 would brake along a curve nothing checked."""
    lp = planner()
    moving = RobotState(x=10.0, y=10.0, yaw=0.0, v=0.5)
    cmd = lp.step(0.0, moving, (5.0, 10.0), NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.ROTATING, 0.0, 0.0)
    slow = RobotState(x=10.0, y=10.0, yaw=0.0, v=0.05)
    cmd = lp.step(0.125, slow, (5.0, 10.0), NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.ROTATING, 0.0, 0.75)


def test_no_recovery_starts_while_the_robot_moves() -> None:
    """Out of progress at 0.5 m/s (the test never moves it): brake first, recover at rest."""
    lp = planner()
    moving = RobotState(x=10.0, y=10.0, yaw=0.0, v=0.5)
    lp.step(0.0, moving, AHEAD, NO_POINTS, [])
    cmd = lp.step(1.0, moving, AHEAD, NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.BRAKING, 0.0, 0.0)
    cmd = lp.step(1.125, AT, AHEAD, NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.RECOVERING, 0.0, 0.75)


def test_a_threat_ends_a_recovery_for_good() -> None:
    """A mover interrupts a 2 s recovery rotation; once it has gone the recovery is not
    resumed (warehouse_1085 resumed one after the DWA had driven off at speed)."""
    lp = planner(rotate_time=2.0)
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    assert lp.step(1.0, AT, AHEAD, NO_POINTS, []).state is LocalState.RECOVERING
    mover = TrackedObstacle(13, 11.25, 10.0, -0.5, 0.0, 0.25)
    assert lp.step(1.25, AT, AHEAD, NO_POINTS, [mover]).state is not LocalState.RECOVERING
    cmd = lp.step(1.5, AT, AHEAD, NO_POINTS, [])  # within the 2 s, the mover gone
    assert cmd.state is LocalState.DRIVING
