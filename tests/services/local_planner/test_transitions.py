"""The local planner's state machine: every row of TRANSITIONS, each taken once, from the state
it names, to the state it names. The robot never moves between calls unless a test moves it;
times are binary fractions so that window arithmetic is exact."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from common.clearance import DistanceField
from common.kinematics import RobotState
from common.messages import LocalState, TrackedObstacle
from services.local_planner.config import Evaluation
from services.local_planner.controller import TRANSITIONS, LocalPlanner, Transition
from tests.services.local_planner import test_car as car
from tests.services.local_planner.test_controller import (
    AHEAD,
    AT,
    DWA,
    NO_POINTS,
    ROBOT,
    at_yaw,
    control,
    planner,
)

BEHIND = (5.0, 10.0)


def recovering() -> LocalPlanner:
    """A planner one cycle into its first recovery (a second without progress)."""
    lp = planner()
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    lp.step(1.0, AT, AHEAD, NO_POINTS, [])
    assert lp.state is LocalState.RECOVERING
    return lp


def recovery_goes_on() -> LocalPlanner:
    lp = recovering()
    lp.step(1.25, AT, AHEAD, NO_POINTS, [])  # rotate_time 0.5: under way
    return lp


def keeps_turning() -> LocalPlanner:
    lp = planner(stuck_time=100.0)
    lp.step(0.0, at_yaw(-1.5), AHEAD, NO_POINTS, [])  # beyond rotate_above: turns
    lp.step(0.125, at_yaw(-1.0), AHEAD, NO_POINTS, [])  # between the thresholds
    return lp


def faces_away() -> LocalPlanner:
    lp = planner()
    lp.step(0.0, AT, BEHIND, NO_POINTS, [])
    return lp


def evades() -> LocalPlanner:
    lp = planner()
    coming = TrackedObstacle(1, 12.0, 10.0, -0.75, 0.0, 0.3)  # head-on, at rest
    lp.step(0.0, AT, (14.0, 10.0), NO_POINTS, [coming])
    return lp


def stalled_while_moving() -> LocalPlanner:
    lp = planner()
    moving = RobotState(x=10.0, y=10.0, v=0.5)
    lp.step(0.0, moving, AHEAD, NO_POINTS, [])
    lp.step(1.0, moving, AHEAD, NO_POINTS, [])  # a second without progress, still at 0.5 m/s
    return lp


def recoveries_used_up() -> LocalPlanner:
    lp = planner(max_recoveries=0)
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    lp.step(1.0, AT, AHEAD, NO_POINTS, [])
    return lp


def no_recovery_arc() -> LocalPlanner:
    boxed = np.concatenate([car.wall(9.3), car.wall(10.7)])  # walls 0.7 m south and north
    lp = car.planner()
    lp.step(0.0, car.AT, car.AHEAD, boxed, [])
    lp.step(1.0, car.AT, car.AHEAD, boxed, [])
    return lp


def starts_recovery() -> LocalPlanner:
    return recovering()


def nothing_admissible() -> LocalPlanner:
    """Progress made (0.5 m closer) at 0.875 m/s 0.5 m short of a wall: no rollout can stop
    short of it, yet the robot is not stalled."""
    east = -5.0 + (np.arange(400) + 1) * 0.125
    row = np.maximum(10.5 - east, 0.0).astype(np.float32)
    wall = DistanceField(np.tile(row, (400, 1)), (-5.0, -5.0), 0.125)
    lp = LocalPlanner(ROBOT, wall, Evaluation.IMPROVED, DWA, control())
    lp.step(0.0, RobotState(x=9.5, y=10.0), AHEAD, NO_POINTS, [])
    lp.step(0.125, RobotState(x=10.0, y=10.0, v=0.875), AHEAD, NO_POINTS, [])
    return lp


def drives() -> LocalPlanner:
    lp = planner()
    lp.step(0.0, AT, AHEAD, NO_POINTS, [])
    return lp


TAKEN: dict[str, Callable[[], LocalPlanner]] = {
    f.__name__: f
    for f in (
        recovery_goes_on,
        keeps_turning,
        faces_away,
        evades,
        stalled_while_moving,
        recoveries_used_up,
        no_recovery_arc,
        starts_recovery,
        nothing_admissible,
        drives,
    )
}


def test_every_row_is_tested_and_named_once() -> None:
    names = [row.name for row in TRANSITIONS]
    assert len(set(names)) == len(names)
    assert set(names) == set(TAKEN)
    assert TRANSITIONS[-1].sources == frozenset(LocalState)  # the last row always fires


@pytest.mark.parametrize("row", TRANSITIONS, ids=lambda r: r.name)
def test_each_row_is_taken_to_its_state(row: Transition) -> None:
    lp = TAKEN[row.name]()
    assert (lp.transition, lp.state) == (row.name, row.target)


def test_a_recovery_under_way_is_left_when_its_time_is_up() -> None:
    lp = recovering()
    lp.step(1.5, AT, AHEAD, NO_POINTS, [])  # rotate_time 0.5 after 1.0
    assert (lp.transition, lp.state) == ("drives", LocalState.DRIVING)


def test_rows_from_a_state_are_tried_only_from_it() -> None:
    """Turning keeps on below rotate_above only once it has begun (the hysteresis); from
    driving, the same bearing drives."""
    lp = planner(stuck_time=100.0)
    lp.step(0.0, at_yaw(-1.0), AHEAD, NO_POINTS, [])
    assert (lp.transition, lp.state) == ("drives", LocalState.DRIVING)


def test_reset_returns_the_machine_to_driving() -> None:
    lp = recovering()
    lp.reset()
    assert lp.state is LocalState.DRIVING
    assert lp.recoveries == 0
    lp.step(1.125, AT, AHEAD, NO_POINTS, [])
    assert (lp.transition, lp.state) == ("drives", LocalState.DRIVING)
