"""Closed-loop runs: the paper's scenario for both planners, and two tiny maps.

The paper scenario runs with its file's settings (the defaults being tuned); the tiny maps
give every planner parameter explicitly.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from common.kinematics import RobotParams
from services.keypoint_manager.manager import KeypointConfig
from services.local_planner.controller import ControllerConfig
from services.local_planner.dwa import DwaConfig
from zennav.closed_loop import Arm, Outcome, RunResult, run
from zennav.scenario import Scenario, ScenarioFile, from_file_spec, load_scenario

PAPER = Path(__file__).resolve().parents[2] / "zennav" / "scenarios" / "paper_fusion.yaml"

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
    v_samples=11,
    w_samples=11,
    horizon=2.0,
    dt=0.1,
    control_period=0.1,
    heading_weight=0.1,
    velocity_weight=0.1,
    clearance_weight=0.2,
    moving_weight=0.4,
    target_radius=0.3,
    reach=0.6,
    safety_margin=0.05,
    moving_margin=0.3,
)
CONTROL = ControllerConfig(
    rotate_above=1.2,
    rotate_below=0.3,
    stuck_time=4.0,
    min_progress=0.3,
    rotate_time=1.5,
    rotate_rate=1.0,
    max_recoveries=3,
)
KEYPOINTS = KeypointConfig(
    switch_radius=0.35,
    goal_tolerance=0.3,
    pass_tolerance=0.5,
    lookahead=2,
    blocked_clearance=0.3,
    no_progress_time=10.0,
    min_progress=0.3,
)


def tiny(grid: str, start: tuple[float, float], goal: tuple[float, float], yaw: float) -> Scenario:
    spec = ScenarioFile(
        start=start,
        goal=goal,
        grid=grid,
        start_yaw=yaw,
        timeout=40.0,
        dt=0.1,
        robot=ROBOT,
        dwa=DWA,
        controller=CONTROL,
        keypoints=KEYPOINTS,
    )
    return from_file_spec(spec, Path("."), "tiny.yaml")


OPEN = "\n".join(["." * 10] * 10) + "\n"


@pytest.fixture(scope="module")
def paper_runs() -> dict[Arm, RunResult]:
    sc = load_scenario(PAPER)
    return {arm: run(sc, arm) for arm in (Arm.FUSION, Arm.DWA_GOAL)}


def test_paper_fusion_reaches_the_goal(paper_runs: dict[Arm, RunResult]) -> None:
    r = paper_runs[Arm.FUSION]
    assert r.outcome is Outcome.REACHED, r
    assert r.collisions == 0
    assert r.hit is None
    assert r.min_clearance > 0.0
    end = r.trajectory[-1, :2]
    assert math.dist(end, (18.5, 18.5)) <= 0.5
    assert len(r.global_paths) >= 1


def test_paper_dwa_goal_is_trapped(paper_runs: dict[Arm, RunResult]) -> None:
    r = paper_runs[Arm.DWA_GOAL]
    assert r.outcome is not Outcome.REACHED
    assert r.global_paths == []  # no global planner in this arm
    assert r.replans == 0


@pytest.mark.parametrize("arm", list(Arm))
def test_open_map_every_arm_reaches(arm: Arm) -> None:
    sc = tiny(OPEN, (1.5, 1.5), (8.5, 8.5), math.pi / 4)
    r = run(sc, arm)
    assert r.outcome is Outcome.REACHED, r.outcome
    assert r.collisions == 0
    straight = math.dist(sc.start, sc.goal) - KEYPOINTS.goal_tolerance
    assert straight <= r.path_length <= 1.3 * math.dist(sc.start, sc.goal)
    # the trajectory is what path_length measures, and time runs forward
    assert r.trajectory[0].tolist() == [1.5, 1.5, 0.0]
    assert (r.trajectory[1:, 2] > r.trajectory[:-1, 2]).all()
    assert r.time_s == pytest.approx(r.trajectory[-1, 2])
    assert r.time_s < sc.timeout


def test_open_map_facing_away_still_reaches() -> None:
    sc = tiny(OPEN, (1.5, 1.5), (8.5, 8.5), -3 * math.pi / 4)
    r = run(sc, Arm.FUSION)
    assert r.outcome is Outcome.REACHED
    assert r.collisions == 0


WALLED = "\n".join(["....@....."] * 10) + "\n"


@pytest.mark.parametrize("arm", [Arm.FUSION, Arm.FUSION_ASTAR])
def test_goal_walled_off_ends_stuck_at_once(arm: Arm) -> None:
    sc = tiny(WALLED, (1.5, 5.5), (8.5, 5.5), 0.0)
    r = run(sc, arm)
    assert r.outcome is Outcome.STUCK
    assert r.time_s == 0.0  # the global planner found no path: nothing was driven
    assert r.path_length == 0.0
    assert r.collisions == 0
    assert r.global_paths == []
