"""The local planner's last check: no command goes out that would drive the disc into an
obstacle before the robot could stop (dwa.command_is_clear, applied in LocalPlanner.step)."""

from __future__ import annotations

import numpy as np
import pytest

from common.clearance import DistanceField, local_field
from common.kinematics import RobotState
from common.messages import LocalState
from services.local_planner import controller
from services.local_planner.config import Evaluation
from services.local_planner.controller import LocalPlanner
from services.local_planner.dwa import DwaResult
from services.local_planner.rollouts import command_is_clear
from tests.services.local_planner.test_controller import (
    DWA,
    NO_POINTS,
    ROBOT,
    control,
    known,
)

AT = RobotState(x=10.0, y=10.0, yaw=0.0, v=0.0, w=0.0)


def wall_east(x: float) -> np.ndarray:
    """Scan points along a north-south wall at ``x`` [m]."""
    ys = np.arange(8.0, 12.0, 0.05)
    return np.column_stack([np.full_like(ys, x), ys])


def field_with(points: np.ndarray) -> DistanceField:
    fld, _ = local_field(known(), (10.0, 10.0), 4.0, points, DWA.reach)
    return fld


def test_a_command_into_a_wall_within_its_stopping_distance_is_not_clear() -> None:
    # Disc edge 0.35 m from the wall (less the field's lower bound and the safety margin):
    # 0.8 m/s sweeps 0.1 m in one period and brakes over 0.32 m.
    fld = field_with(wall_east(10.6))
    assert not command_is_clear(AT, 0.8, 0.0, ROBOT, DWA, fld)
    # slow enough to stop short of it
    assert command_is_clear(AT, 0.1, 0.0, ROBOT, DWA, fld)
    # away from it, and turning on the spot (a disc sweeps nothing)
    assert command_is_clear(AT, -0.2, 0.0, ROBOT, DWA, fld)
    assert command_is_clear(AT, 0.0, 1.0, ROBOT, DWA, fld)


def test_turning_on_the_spot_beside_a_wall_is_clear() -> None:
    fld = field_with(wall_east(10.3))  # the disc almost touching it
    assert command_is_clear(AT, 0.0, -1.0, ROBOT, DWA, fld)


def test_a_command_that_would_touch_a_wall_is_refused_and_counted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Whatever proposes a command (here a faulty DWA that drives at the wall), the gate
    replaces it by braking."""

    def into_the_wall(*_args: object, **_kw: object) -> DwaResult:
        cand = np.array([[0.8, 0.0]])
        return DwaResult(
            0.8,
            0.0,
            0,
            cand,
            np.array([True]),
            np.array([1.0]),
            np.zeros((1, 4)),
            np.zeros((1, 1, 2)),
        )

    monkeypatch.setattr(controller, "evaluate", into_the_wall)
    lp = LocalPlanner(ROBOT, known(), Evaluation.IMPROVED, DWA, control())
    moving = RobotState(x=10.0, y=10.0, yaw=0.0, v=0.8, w=0.0)
    cmd = lp.step(0.0, moving, (15.0, 10.0), wall_east(10.6), [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.BRAKING, 0.0, 0.0)
    assert lp.refused == 1
    # in the open the same command goes out
    cmd = lp.step(0.125, moving, (15.0, 10.0), NO_POINTS, [])
    assert (cmd.state, cmd.v, cmd.w) == (LocalState.DRIVING, 0.8, 0.0)
    assert lp.refused == 1
