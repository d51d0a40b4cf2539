"""The lockstep runner: the real service nodes ticked on the in-memory bus with a stepped sim
clock. The paper's scenario for both planners (with the stack config's settings), determinism,
a random scenario, and tiny maps with every setting given explicitly."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from common.geometry import polyline_distance
from common.kinematics import RobotParams
from common.messages import SimState
from services.global_planner.config import GlobalPlannerConfig
from services.global_planner.planner import IMPROVED, GridPlanner, for_costmap
from services.keypoint_manager.config import KeypointManagerConfig
from services.local_planner.config import ControllerConfig, DwaConfig, LocalPlannerConfig
from sim.obstacles import true_grid
from sim.rover_emulator import SITL_RESPONSE
from sim.scenario import Scenario, ScenarioFile, from_file_spec, load_scenario, save_scenario
from zennav.lab.fusion_scenarios import MOVER_SPACING, random_scenario
from zennav.lab.lockstep import (
    Arm,
    Outcome,
    RunResult,
    StackSettings,
    default_settings,
    run,
)

REPO = Path(__file__).resolve().parents[3]
PAPER = Path(__file__).resolve().parents[3] / "zennav" / "scenarios" / "paper_fusion.yaml"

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
    comfort_distance=0.3,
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
KEYPOINTS = KeypointManagerConfig(
    switch_radius=0.35,
    goal_tolerance=0.3,
    pass_tolerance=0.5,
    lookahead=2,
    blocked_clearance=0.3,
    no_progress_time=10.0,
    min_progress=0.3,
)
SETTINGS = StackSettings(
    robot=ROBOT,
    map_server={},
    global_planner=GlobalPlannerConfig(),
    keypoint_manager=KEYPOINTS,
    local_planner=LocalPlannerConfig(dwa=DWA, controller=CONTROL),
    world_sim={},
)


def tiny(grid: str, start: tuple[float, float], goal: tuple[float, float], yaw: float) -> Scenario:
    spec = ScenarioFile(start=start, goal=goal, grid=grid, start_yaw=yaw, timeout=40.0, dt=0.1)
    return from_file_spec(spec, Path("."), "tiny.yaml")


OPEN = "\n".join(["." * 10] * 10) + "\n"
WALLED = "\n".join(["....@....."] * 10) + "\n"


def check_trajectory(r: RunResult, sc: Scenario, robot: RobotParams) -> None:
    """What any run's result must satisfy."""
    traj = r.trajectory
    assert traj.shape[1] == 3
    assert traj[0].tolist() == [sc.start[0], sc.start[1], 0.0]
    assert (np.diff(traj[:, 2]) > 0).all()  # time runs forward ...
    assert np.allclose(np.diff(traj[:, 2]), sc.spec.dt)  # ... a world step at a time
    assert r.time_s == pytest.approx(traj[-1, 2])
    assert r.time_s <= sc.timeout(robot) + 1e-9
    steps = np.hypot(*np.diff(traj[:, :2], axis=0).T)
    assert r.path_length == pytest.approx(float(steps.sum()))
    assert steps.max(initial=0.0) <= robot.max_speed * sc.spec.dt + 1e-9
    assert r.collisions == int(r.outcome is Outcome.COLLISION)
    assert r.replans == max(0, len(r.global_paths) - 1)


# ---------------------------------------------------------------- the paper's scenario


@pytest.fixture(scope="module")
def paper() -> Scenario:
    return load_scenario(PAPER)


@pytest.fixture(scope="module")
def paper_runs(paper: Scenario) -> dict[Arm, RunResult]:
    return {arm: run(paper, arm) for arm in (Arm.FUSION, Arm.DWA_GOAL)}


def test_an_outcome_is_the_sims_verdict_or_stuck() -> None:
    # a lost run (a sim restarted with no world to resume) cannot happen in lockstep
    ended = [s for s in SimState if s.ended and s is not SimState.LOST]
    assert [Outcome(s.value) for s in ended] == [
        Outcome.REACHED,
        Outcome.TIMEOUT,
        Outcome.COLLISION,
    ]
    assert set(Outcome) - {Outcome(s.value) for s in ended} == {Outcome.STUCK}
    assert Outcome.STUCK.value not in set(SimState)


def test_the_default_settings_are_the_shipped_stack_config() -> None:
    s = default_settings()
    assert s == default_settings(REPO / "configs" / "stack.yaml")  # it overrides nothing
    assert s.robot == RobotParams()
    assert s.global_planner == GlobalPlannerConfig()
    assert "scenario" not in s.world_sim  # the runner's scenario stands in for the file
    assert "scenario" not in s.map_server


def test_paper_fusion_reaches_the_goal(paper: Scenario, paper_runs: dict[Arm, RunResult]) -> None:
    r = paper_runs[Arm.FUSION]
    assert r.outcome is Outcome.REACHED, r.outcome
    assert r.collisions == 0
    assert r.hit is None
    assert r.min_clearance > 0.0
    end = r.trajectory[-1, :2]
    assert math.dist(end, paper.goal) <= paper.spec.goal_tolerance + 1e-9
    # The robot-sized route keeps off the walls, and so also off the two unknown obstacles
    # beside them that sit on the point-robot route (the paper's): no replan is needed.
    assert len(r.global_paths) >= 1
    for kps in r.global_paths:
        assert tuple(kps[-1]) == paper.goal
    check_trajectory(r, paper, default_settings().robot)


def test_paper_dwa_goal_is_stuck(paper: Scenario, paper_runs: dict[Arm, RunResult]) -> None:
    r = paper_runs[Arm.DWA_GOAL]
    assert r.outcome is Outcome.STUCK, r.outcome  # the local optimum: trapped in the cup
    assert r.collisions == 0
    assert r.global_paths == []  # no global planner in this arm
    assert r.replans == 0
    assert math.dist(r.trajectory[-1, :2], paper.goal) > 5.0
    check_trajectory(r, paper, default_settings().robot)


def test_the_same_scenario_twice_gives_the_same_trajectory(
    paper: Scenario, paper_runs: dict[Arm, RunResult]
) -> None:
    again = run(paper, Arm.FUSION)
    first = paper_runs[Arm.FUSION]
    assert again.outcome is first.outcome
    np.testing.assert_array_equal(again.trajectory, first.trajectory)
    assert len(again.global_paths) == len(first.global_paths)
    for a, b in zip(again.global_paths, first.global_paths, strict=True):
        np.testing.assert_array_equal(a, b)
    assert (again.recoveries, again.min_clearance) == (first.recoveries, first.min_clearance)


def test_a_random_scenario_runs() -> None:
    sc = random_scenario(3)
    s = default_settings()
    r = run(sc, Arm.FUSION, s)
    assert r.outcome in set(Outcome)
    check_trajectory(r, sc, s.robot)
    assert len(r.global_paths) >= 1
    assert set(r.obstacle_trails) == {m.id for m in sc.moving}
    assert r.outcome is Outcome.REACHED, r.outcome  # this one is known to be solvable


# ---------------------------------------------------------------- tiny maps, explicit settings


@pytest.mark.parametrize("arm", list(Arm))
def test_open_map_every_arm_reaches(arm: Arm) -> None:
    sc = tiny(OPEN, (1.5, 1.5), (8.5, 8.5), math.pi / 4)
    r = run(sc, arm, SETTINGS)
    assert r.outcome is Outcome.REACHED, r.outcome
    assert r.collisions == 0
    straight = math.dist(sc.start, sc.goal)
    assert straight - KEYPOINTS.goal_tolerance <= r.path_length <= 1.3 * straight
    check_trajectory(r, sc, ROBOT)
    assert r.time_s < sc.timeout(ROBOT)


def test_open_map_facing_away_still_reaches() -> None:
    sc = tiny(OPEN, (1.5, 1.5), (8.5, 8.5), -3 * math.pi / 4)
    r = run(sc, Arm.FUSION, SETTINGS)
    assert r.outcome is Outcome.REACHED
    assert r.collisions == 0


def test_the_robot_profile_drives_the_run() -> None:
    sc = tiny(OPEN, (1.5, 1.5), (8.5, 8.5), math.pi / 4)
    slow = dataclasses.replace(SETTINGS, robot=dataclasses.replace(ROBOT, max_speed=0.5))
    fast = run(sc, Arm.FUSION, SETTINGS)
    r = run(sc, Arm.FUSION, slow)
    assert r.outcome is Outcome.REACHED
    check_trajectory(r, sc, slow.robot)
    assert r.time_s > 1.5 * fast.time_s


def test_a_car_facing_away_drives_round_instead_of_turning_on_the_spot() -> None:
    sc = tiny(OPEN, (1.5, 1.5), (8.5, 8.5), -3 * math.pi / 4)
    # a car that can back out (min_speed < 0): this one starts 1.5 m from two walls
    robot = dataclasses.replace(ROBOT, kinematics="car", min_turn_radius=1.0, min_speed=-0.25)
    car = dataclasses.replace(SETTINGS, robot=robot)
    uni = run(sc, Arm.FUSION, SETTINGS)
    r = run(sc, Arm.FUSION, car)
    assert r.outcome is Outcome.REACHED
    assert r.collisions == 0
    check_trajectory(r, sc, car.robot)
    # the unicycle turns on the spot and drives the diagonal; the car loops round to face it
    assert r.path_length > uni.path_length + 1.0


def test_a_rover_configs_settings_run_in_lockstep_with_the_sims_robot(paper: Scenario) -> None:
    """configs/rover-emulator.yaml's robot profile (a car) and sections drive the lockstep run;
    its world_sim's sensors_only (a vehicle's) does not apply to the sim's own robot."""
    settings = default_settings(REPO / "configs" / "rover-emulator.yaml")
    assert settings.robot.kinematics == "car"
    assert settings.world_sim["sensors_only"] is True
    r = run(paper, Arm.FUSION, settings)
    assert r.outcome is Outcome.REACHED
    assert r.collisions == 0


@pytest.mark.parametrize("config", ["sitl.yaml", "rover-emulator.yaml"])
def test_the_car_configs_follow_their_plan_on_the_sitl_cars_lag(
    paper: Scenario, config: str
) -> None:
    """The car configs' robot and planners, the sim's robot answering as the SITL car does
    (its dead times and time constants, SITL_RESPONSE): the paper's goal with no collision,
    the robot within 1 m of the planned route all the way (the route: the car's arcs)."""
    settings = default_settings(REPO / "configs" / config)
    assert settings.robot.kinematics == "car"
    lag = dataclasses.asdict(SITL_RESPONSE["car"])
    lagging = dataclasses.replace(settings, world_sim={**settings.world_sim, "response": lag})
    r = run(paper, Arm.FUSION, lagging)
    assert r.outcome is Outcome.REACHED
    assert r.collisions == 0
    assert r.replans == 0
    cross_track = polyline_distance(r.trajectory[:, :2], r.global_paths[0])
    assert cross_track.max() < 1.0
    # The same car planned for as if it answered at once swings wide of its route (or worse).
    plain = dataclasses.replace(
        lagging,
        local_planner=dataclasses.replace(
            lagging.local_planner,
            lookahead=0.0,
            dwa=dataclasses.replace(lagging.local_planner.dwa, speed_tau=0.0, yaw_tau=0.0),
        ),
    )
    naive = run(paper, Arm.FUSION, plain)
    worse = naive.outcome is not Outcome.REACHED or naive.collisions or naive.replans
    assert worse or polyline_distance(naive.trajectory[:, :2], naive.global_paths[0]).max() > 1.0


@pytest.mark.parametrize("arm", [Arm.FUSION, Arm.FUSION_ASTAR])
def test_goal_walled_off_ends_stuck_at_once(arm: Arm) -> None:
    sc = tiny(WALLED, (1.5, 5.5), (8.5, 5.5), 0.0)
    r = run(sc, arm, SETTINGS)
    assert r.outcome is Outcome.STUCK
    assert r.path_length == 0.0  # the global planner found no path: nothing was driven
    assert r.time_s <= sc.spec.dt  # the first plan decides it (see the xfail below)
    assert r.collisions == 0
    assert r.global_paths == []


def test_the_first_frame_reaches_every_node() -> None:
    sc = tiny(WALLED, (1.5, 5.5), (8.5, 5.5), 0.0)
    r = run(sc, Arm.FUSION, SETTINGS)
    assert r.outcome is Outcome.STUCK
    assert r.time_s == 0.0  # planned (and failed) on the start frame: no world step taken


@pytest.mark.parametrize("map_class", ["rooms", "warehouse"])
def test_indoor_scenarios_are_deterministic_per_seed(map_class: str) -> None:
    a = random_scenario(12, map_class)  # type: ignore[arg-type]
    b = random_scenario(12, map_class)  # type: ignore[arg-type]
    assert a.name == f"{map_class}_0012"
    assert a.grid.resolution in (0.25, 0.5)
    assert np.array_equal(a.grid.blocked, b.grid.blocked)
    assert a.unknown == b.unknown
    assert [m.radius for m in a.moving] == [m.radius for m in b.moving]
    assert (a.start, a.goal) == (b.start, b.goal)
    assert a.spec.resolution == a.grid.resolution
    assert len(a.unknown) >= 1
    assert len(a.moving) >= 1


def test_the_paper_class_is_the_scenario_it_always_was() -> None:
    sc = random_scenario(5)
    assert sc.name == "random_0005"
    assert sc.grid.resolution == 1.0
    assert random_scenario(5, "paper").grid.blocked.tolist() == sc.grid.blocked.tolist()


def test_a_random_scenario_budgets_its_time_by_the_route_on_the_true_map(tmp_path: Path) -> None:
    """Behind a door an unknown box closes the way round can be twice the straight line:
    the timeout is 30 s plus 4 x the true route at full speed, and the file keeps it."""
    sc = random_scenario(22, "rooms")
    length = sc.spec.route_length
    assert length is not None
    truth = true_grid(sc.grid, list(sc.unknown))
    plan = GridPlanner(truth).plan(
        truth.world_to_cell(*sc.start),
        truth.world_to_cell(*sc.goal),
        for_costmap(IMPROVED, "inflated", RobotParams().radius),
    )
    pts = np.array([truth.cell_to_world(float(x), float(y)) for x, y in plan.key_points])
    assert length == pytest.approx(float(np.hypot(*np.diff(pts, axis=0).T).sum()), abs=1e-3)
    assert length > 1.5 * math.dist(sc.start, sc.goal)  # this one goes a long way round
    assert sc.timeout(RobotParams()) == pytest.approx(30.0 + 4.0 * length / 1.0)
    again = load_scenario(save_scenario(sc, tmp_path / "rooms_0022.yaml"))
    assert again.spec.route_length == length
    assert again.timeout(RobotParams()) == sc.timeout(RobotParams())


def _crossings(lane: tuple[tuple[float, float], ...], route: np.ndarray) -> list[np.ndarray]:
    """Where a mover's lane (a segment) crosses a polyline."""
    (ax, ay), (bx, by) = lane
    a, d = np.array([ax, ay]), np.array([bx - ax, by - ay])
    out = []
    for p, q in itertools.pairwise(route):
        e = q - p
        den = d[0] * e[1] - d[1] * e[0]
        if abs(den) < 1e-12:
            continue
        w = p - a
        s = (w[0] * e[1] - w[1] * e[0]) / den
        u = (w[0] * d[1] - w[1] * d[0]) / den
        if -1e-9 <= s <= 1 + 1e-9 and -1e-9 <= u <= 1 + 1e-9:
            out.append(a + s * d)
    return out


@pytest.mark.parametrize("map_class", ["paper", "rooms", "warehouse"])
def test_movers_cross_the_path_at_least_mover_spacing_apart(map_class: str) -> None:
    """One gap to time at once: two movers' lanes cross the planned path MOVER_SPACING apart."""
    robot = RobotParams()
    for seed in range(12):
        sc = random_scenario(seed, map_class)  # type: ignore[arg-type]
        options = (
            IMPROVED if map_class == "paper" else for_costmap(IMPROVED, "inflated", robot.radius)
        )
        g = sc.grid
        plan = GridPlanner(g).plan(g.world_to_cell(*sc.start), g.world_to_cell(*sc.goal), options)
        route = np.array([g.cell_to_world(float(x), float(y)) for x, y in plan.key_points])
        lanes = [tuple(m.motion.waypoints) for m in sc.moving]  # type: ignore[attr-defined]
        crossings = [_crossings(lane, route) for lane in lanes]
        assert all(crossings), sc.name  # every lane crosses the path
        for i, j in itertools.combinations(range(len(lanes)), 2):
            apart = max(math.dist(p, q) for p in crossings[i] for q in crossings[j])
            assert apart >= MOVER_SPACING - 1e-9, (sc.name, i, j)


def test_mover_spacing_changes_only_the_movers() -> None:
    """0 m lets movers cross together (the grouped sets); the map and the unknown obstacles
    are the same draw. warehouse_0048's two movers share one lane without the spacing."""
    spaced = random_scenario(48, "warehouse")
    grouped = random_scenario(48, "warehouse", mover_spacing=0.0)
    assert grouped.grid.blocked.tolist() == spaced.grid.blocked.tolist()
    assert grouped.unknown == spaced.unknown
    lanes = [tuple(m.motion.waypoints) for m in grouped.moving]  # type: ignore[attr-defined]
    assert lanes != [tuple(m.motion.waypoints) for m in spaced.moving]  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="mover_spacing"):
        random_scenario(48, "warehouse", mover_spacing=-1.0)
