"""One navigation run in process: the world sim, and the planners wired as the services will be.

Three arms:

* ``fusion``: improved A* on the known map; its key points guide the improved DWA (eq. 10);
  new obstacles on the path ahead, or no progress, make the global planner replan on the map
  with the sensed cells added (the map server's obstacle layer, in process);
* ``fusion_astar``: the same over the traditional A*'s turning points;
* ``dwa_goal``: the paper's traditional DWA (eq. 9), guided by the final goal alone.

Every arm sees the world only through the scan and the tracker, and every arm gets the same
stuck handling (services.local_planner.controller).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from common.grid import OccupancyGrid
from services.global_planner.errors import PlanningError
from services.global_planner.planner import IMPROVED, TRADITIONAL, GridPlanner, PlannerOptions
from services.keypoint_manager.manager import KeypointManager, KeypointState
from services.local_planner.clearance import DistanceField, known_map_field, segment_clear
from services.local_planner.controller import LocalPlanner, LocalStatus, static_points
from services.local_planner.dwa import Evaluation, MovingObstacleEstimate
from services.map_server.obstacle_layer import unexplained_hits
from sim.sensors import Scan
from sim.world import World
from zennav.scenario import Scenario, build_world


class Arm(StrEnum):
    FUSION = "fusion"
    FUSION_ASTAR = "fusion_astar"
    DWA_GOAL = "dwa_goal"


class Outcome(StrEnum):
    REACHED = "reached"
    COLLISION = "collision"
    TIMEOUT = "timeout"
    STUCK = "stuck"


# How often the fusion may replan [s]: a blocked path is re-checked each cycle, and a new plan
# takes a few cycles to change what the scan sees.
REPLAN_INTERVAL = 1.0


@dataclass
class RunResult:
    outcome: Outcome
    time_s: float  # [s] simulated time at the end
    path_length: float  # [m] driven
    min_clearance: float  # [m] closest approach of the robot's disc to any obstacle
    collisions: int  # 0 or 1: a collision ends the run
    hit: str | None  # what was hit
    replans: int
    recoveries: int  # control cycles spent rotating in recovery
    trajectory: npt.NDArray[np.float64]  # (n, 3) x [m], y [m], t [s]
    global_paths: list[npt.NDArray[np.float64]] = field(default_factory=list)  # key points [m]
    obstacle_trails: dict[int, npt.NDArray[np.float64]] = field(default_factory=dict)


def _plan(
    grid: OccupancyGrid,
    start_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    options: PlannerOptions,
    robot_radius: float,
) -> list[tuple[float, float]]:
    _, pts = GridPlanner(grid).plan_from_pose(start_xy, goal_xy, options, robot_radius)
    return pts


def run(sc: Scenario, arm: Arm, known: DistanceField | None = None) -> RunResult:
    """Drive one scenario to the goal, a collision, the stuck limit or the timeout. ``known``:
    the known map's distance field, if already made (it depends on the map alone, and costs
    as much as a few hundred control cycles)."""
    spec = sc.spec
    robot = spec.robot
    world = build_world(sc)
    fusion = arm is not Arm.DWA_GOAL
    mode = Evaluation.IMPROVED if fusion else Evaluation.TRADITIONAL
    field = known if known is not None else known_map_field(sc.grid)
    local = LocalPlanner(robot, field, mode, spec.dwa, spec.controller)
    options = IMPROVED if arm is Arm.FUSION else TRADITIONAL

    sensed = np.array(sc.grid.blocked, copy=True)  # the planners' map plus sensed cells
    global_paths: list[npt.NDArray[np.float64]] = []
    manager: KeypointManager | None = None
    if fusion:
        try:
            path = _plan(sc.grid, sc.start, sc.goal, options, robot.radius)
        except PlanningError:
            return _result(world, Outcome.STUCK, [], 0, 0, global_paths, math.inf)
        global_paths.append(np.array(path))

        def visible(a: tuple[float, float], b: tuple[float, float]) -> bool:
            return segment_clear(field, a, b, robot.radius)

        manager = KeypointManager(path, spec.keypoints, visible)
    last_replan = -math.inf
    replans = 0
    recoveries = 0
    min_clear = world.clearance(world.state, 0.0)
    trail: list[tuple[float, float, float]] = [(sc.start[0], sc.start[1], 0.0)]
    outcome = Outcome.TIMEOUT
    goal_tol = spec.keypoints.goal_tolerance

    while world.time < sc.timeout - 1e-9:
        t = world.time
        st = world.state
        scan, tracked = world.sense()
        pts = scan.points_world()
        moving = [MovingObstacleEstimate(o.x, o.y, o.vx, o.vy, o.radius) for o in tracked]
        if manager is not None:
            static = static_points(pts, moving)
            new = _new_obstacle_points(static, scan, sensed, sc.grid)
            status = manager.update(t, (st.x, st.y), new)
            if status.state is KeypointState.ARRIVED:
                outcome = Outcome.REACHED
                break
            want_replan = status.state is KeypointState.BLOCKED
            target = status.target
            cmd = local.step(t, st, target, static, moving)
            if cmd.status is LocalStatus.STUCK:
                want_replan = True
            if want_replan and t - last_replan >= REPLAN_INTERVAL:
                _mark(static, scan, sensed, sc.grid)
                last_replan = t
                try:
                    path = _plan(
                        sc.grid.with_blocked(sensed), (st.x, st.y), sc.goal, options, robot.radius
                    )
                except PlanningError:
                    outcome = Outcome.STUCK
                    break
                replans += 1
                global_paths.append(np.array(path))
                manager.replace_path(path, t)
                local.reset()
                cmd = local.step(t, st, manager.update(t, (st.x, st.y)).target, static, moving)
        else:
            if math.dist((st.x, st.y), sc.goal) <= goal_tol:
                outcome = Outcome.REACHED
                break
            cmd = local.step(t, st, sc.goal, pts, [])
            if cmd.status is LocalStatus.STUCK:
                outcome = Outcome.STUCK
                break
        recoveries += cmd.status is LocalStatus.RECOVERING
        res = world.step(cmd.v, cmd.w)
        trail.append((res.state.x, res.state.y, res.time))
        if res.collided:
            outcome = Outcome.COLLISION
            min_clear = min(min_clear, world.clearance(res.state, res.time))
            break
        min_clear = min(min_clear, world.clearance(res.state, res.time))
    return _result(world, outcome, trail, replans, recoveries, global_paths, min_clear)


def _new_obstacle_points(
    points: npt.NDArray[np.float64], scan: Scan, sensed: npt.NDArray[np.bool_], grid: OccupancyGrid
) -> npt.NDArray[np.float64]:
    """The static hit points that the planners' map does not account for yet."""
    new, _ = unexplained_hits(points, (scan.x, scan.y), sensed, grid)
    return points[new]


def _mark(
    points: npt.NDArray[np.float64], scan: Scan, sensed: npt.NDArray[np.bool_], grid: OccupancyGrid
) -> None:
    """Block the cells of the unexplained hit points (the map server's obstacle layer)."""
    new, cells = unexplained_hits(points, (scan.x, scan.y), sensed, grid)
    c = cells[new]
    sensed[c[:, 1], c[:, 0]] = True


def _result(
    world: World,
    outcome: Outcome,
    trail: list[tuple[float, float, float]],
    replans: int,
    recoveries: int,
    global_paths: list[npt.NDArray[np.float64]],
    min_clear: float,
) -> RunResult:
    traj = np.array(trail) if trail else np.zeros((0, 3))
    length = float(np.hypot(*np.diff(traj[:, :2], axis=0).T).sum()) if len(traj) > 1 else 0.0
    times = traj[:, 2] if len(traj) else np.zeros(1)
    trails = {}
    for ob in world.moving:
        trails[ob.id] = np.array([ob.position_velocity(float(t))[0] for t in times[::5]])
    return RunResult(
        outcome=outcome,
        time_s=world.time,
        path_length=length,
        min_clearance=float(min_clear),
        collisions=int(outcome is Outcome.COLLISION),
        hit=world.hit,
        replans=replans,
        recoveries=recoveries,
        trajectory=traj,
        global_paths=global_paths,
        obstacle_trails=trails,
    )
