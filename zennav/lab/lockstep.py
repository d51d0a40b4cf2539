"""The lockstep runner: the real service nodes, ticked in a fixed order on the in-memory bus
with a stepped sim clock, deterministically. The experiments and `zennav simulate` use it, so
their figures are of the nodes users run, map server included.

Each cycle: world_sim steps the world by one ``dt`` with the newest command and publishes the
clock, the tracked obstacles, the scan, odometry and the pose; then the other nodes tick in
the order the stack's graph gives (zennav/registry.py, common/graph.py): map_server marks and
clears, keypoint_manager follows (and may ask for a replan), global_planner plans,
keypoint_manager adopts a new path, local_planner commands. Every message goes through the
codec, as over Zenoh; nothing is shared between the nodes but the bus.

Three arms:

* ``fusion``: improved A* key points guide the improved DWA (eq. 10), the whole stack;
* ``fusion_astar``: the same over the traditional A*'s turning points;
* ``dwa_goal``: the paper's traditional DWA (eq. 9) guided by the final goal alone: no global
  planner and no key-point manager; the runner gives the local planner the goal as its key
  point, and a run ends ``stuck`` when the local planner gives up and asks for a replan.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from common.bus import MemoryBus, MemoryNetwork
from common.config import build
from common.kinematics import RobotParams
from common.messages import (
    FollowState,
    Goal,
    GoalStatus,
    Header,
    KeyPoint,
    LocalPlannerStatus,
    LocalState,
    PathMsg,
    ReplanRequest,
    SimOutcome,
    SimState,
)
from common.node import Node, NodeContext, make_clock
from common.stack import LoadedStack, load_stack
from common.topics import Topics
from services.global_planner.config import GlobalPlannerConfig
from services.global_planner.node import GlobalPlannerNode
from services.global_planner.routes import count_flips
from services.keypoint_manager.config import KeypointManagerConfig
from services.keypoint_manager.node import KeypointManagerNode
from services.local_planner.config import Evaluation, LocalPlannerConfig
from services.local_planner.node import LocalPlannerNode
from services.map_server.config import MapServerConfig
from services.map_server.node import MapServerNode
from services.world_sim.config import WorldSimConfig
from services.world_sim.node import WorldSimNode
from sim.scenario import Scenario
from zennav.registry import lockstep_order

GOAL_ID = 1
C = TypeVar("C")


class Arm(StrEnum):
    FUSION = "fusion"
    FUSION_ASTAR = "fusion_astar"
    DWA_GOAL = "dwa_goal"


class Outcome(StrEnum):
    """How a run ended: the sim's verdict (the same value), or stuck when the stack gave up."""

    REACHED = SimState.REACHED.value
    COLLISION = SimState.COLLISION.value
    TIMEOUT = SimState.TIMEOUT.value
    STUCK = "stuck"  # the goal was aborted (or, without the fusion, a replan was asked for)


@dataclass(frozen=True)
class StackSettings:
    """The sections of a stack config that the lockstep runner needs (the scenario aside)."""

    robot: RobotParams
    map_server: dict[str, Any]
    global_planner: GlobalPlannerConfig
    keypoint_manager: KeypointManagerConfig
    local_planner: LocalPlannerConfig
    world_sim: dict[str, Any]

    @classmethod
    def from_stack(cls, loaded: LoadedStack) -> StackSettings:
        def section(name: str, kind: type[Any]) -> Any:
            return build(kind, loaded.sections.get(name, {}), where=loaded.where(name))

        ws = {k: v for k, v in loaded.sections.get("world_sim", {}).items() if k != "scenario"}
        ms = {k: v for k, v in loaded.sections.get("map_server", {}).items() if k != "map"}
        return cls(
            loaded.config.robot,
            ms,
            section("global_planner", GlobalPlannerConfig),
            section("keypoint_manager", KeypointManagerConfig),
            section("local_planner", LocalPlannerConfig),
            ws,
        )


def default_settings(path: Path | None = None) -> StackSettings:
    """The settings of a stack config file, or with ``path`` None every section's defaults
    (what configs/stack.yaml holds too: it overrides nothing)."""
    if path is not None:
        return StackSettings.from_stack(load_stack(path))
    return StackSettings(
        RobotParams(), {}, GlobalPlannerConfig(), KeypointManagerConfig(), LocalPlannerConfig(), {}
    )


@dataclass
class RunResult:
    outcome: Outcome
    time_s: float  # [s] simulated time at the end
    path_length: float  # [m] driven
    min_clearance: float  # [m] closest approach of the robot's disc to any obstacle
    min_clearance_static: float  # [m] ... to walls and static obstacles (known or not)
    min_clearance_movers: float  # [m] ... to moving obstacles (inf without any)
    collisions: int  # 0 or 1: a collision ends the run
    hit: str | None  # what was hit
    replans: int  # paths after the first
    route_flips: int  # replans that returned to a route abandoned earlier (routes.py)
    recoveries: int  # control cycles spent rotating in recovery
    refused: int  # commands the local planner's final clearance check replaced by braking
    trajectory: npt.NDArray[np.float64]  # (n, 3) x [m], y [m], t [s]
    global_paths: list[npt.NDArray[np.float64]] = field(default_factory=list)  # key points [m]
    obstacle_trails: dict[int, npt.NDArray[np.float64]] = field(default_factory=dict)


class Recorder:
    """What the runner hears on the bus (it is a participant like any other)."""

    def __init__(self, bus: MemoryBus, topics: Topics) -> None:
        self.paths: list[npt.NDArray[np.float64]] = []
        self.outcome: SimOutcome | None = None
        self.goal: GoalStatus | None = None
        self.replan_asked = False
        self.local: LocalPlannerStatus | None = None  # the local planner's newest status
        bus.subscribe(topics.path, PathMsg, lambda m: self.paths.append(np.array(m.key_points)))
        bus.subscribe(topics.sim_outcome, SimOutcome, self._outcome)
        bus.subscribe(topics.goal_status, GoalStatus, self._goal)
        bus.subscribe(topics.replan, ReplanRequest, self._replan)
        bus.subscribe(topics.local_status, LocalPlannerStatus, self._local)

    def _outcome(self, m: SimOutcome) -> None:
        self.outcome = m

    def _goal(self, m: GoalStatus) -> None:
        self.goal = m

    def _replan(self, _m: ReplanRequest) -> None:
        self.replan_asked = True

    def _local(self, m: LocalPlannerStatus) -> None:
        self.local = m


def run(
    sc: Scenario,
    arm: Arm,
    settings: StackSettings | None = None,
    tap: Callable[[MemoryBus, Topics, Callable[[], float]], None] | None = None,
    max_time: float = math.inf,
) -> RunResult:
    """Drive one scenario with the real nodes to the goal, a collision, stuck or the timeout
    (or ``max_time`` [s] of sim time: a timeout). ``tap(bus, topics, sim_now)`` may subscribe
    a participant of its own before the nodes start (to record the run)."""
    s = settings if settings is not None else default_settings()
    fusion = arm is not Arm.DWA_GOAL
    topics = Topics("lockstep")
    network = MemoryNetwork()
    log = logging.getLogger("zennav.lab.lockstep")
    log.setLevel(logging.ERROR)  # a run's collision is a result here, not news
    label = f"<scenario {sc.name}>"

    def ctx(name: str, config: C) -> NodeContext[C]:
        bus = MemoryBus(network, logger=log)
        clock, _ = make_clock("sim", bus, topics)
        return NodeContext(name, bus, topics, clock, config, s.robot, "sim", Path.cwd(), log)

    lp_cfg = s.local_planner
    gp_cfg = s.global_planner
    if arm is Arm.DWA_GOAL:
        lp_cfg = dataclasses.replace(lp_cfg, mode=Evaluation.TRADITIONAL)
    elif arm is Arm.FUSION_ASTAR:
        gp_cfg = dataclasses.replace(gp_cfg, algorithm="astar")
    # the sim's own robot, whatever the config's world_sim drives (sensors_only: a vehicle)
    ws = {**s.world_sim, "scenario": label, "start_on_goal": True, "sensors_only": False}
    ws_cfg = build(WorldSimConfig, ws)
    ms_cfg = build(MapServerConfig, {**s.map_server, "map": label})  # the grid in memory

    world = WorldSimNode(ctx("world_sim", ws_cfg), scenario=sc)
    local = LocalPlannerNode(ctx("local_planner", lp_cfg))
    built: dict[str, Node] = {
        "world_sim": world,
        "map_server": MapServerNode(ctx("map_server", ms_cfg), grid=sc.grid),
        "local_planner": local,
    }
    if fusion:
        built["keypoint_manager"] = KeypointManagerNode(ctx("keypoint_manager", s.keypoint_manager))
        built["global_planner"] = GlobalPlannerNode(ctx("global_planner", gp_cfg))
    ticks = lockstep_order(list(built))  # world_sim last: it steps after the others' ticks
    assert ticks[-1] == "world_sim"
    order = [built[n] for n in ticks[:-1]]
    starts = [built[n] for n in dict.fromkeys(ticks)]
    runner = MemoryBus(network, logger=log)
    rec = Recorder(runner, topics)
    if tap is not None:
        tap(runner, topics, lambda: world.world.time)
    # in tick order, world_sim last: its first frame (t = 0) must reach nodes already listening
    for n in starts:
        n.start()
    goal_seq = 0

    def guide() -> None:
        """The goal-only arm: the goal itself is the key point (no global layer)."""
        nonlocal goal_seq
        goal_seq += 1
        t = world.world.time
        gx, gy = sc.goal
        d = math.dist((world.world.state.x, world.world.state.y), sc.goal)
        runner.publish(
            topics.keypoint, KeyPoint(Header(t, goal_seq), 0, gx, gy, 0.0, d, FollowState.FOLLOWING)
        )

    runner.publish(topics.goal, Goal(Header(0.0, 1), sc.goal[0], sc.goal[1], None, GOAL_ID))
    if not fusion:
        runner.publish(
            topics.goal_status,
            GoalStatus(Header(0.0, 1), GOAL_ID, sc.goal[0], sc.goal[1], None, "active", ""),
        )
    w = world.world
    trail: list[tuple[float, float, float]] = [(w.state.x, w.state.y, 0.0)]
    min_static = w.static_clearance(w.state)
    min_movers = w.mover_clearance(w.state, 0.0)
    recoveries = 0
    outcome = Outcome.TIMEOUT
    while True:
        if not fusion:
            guide()
        for n in order:
            n.tick()
        recoveries += rec.local is not None and rec.local.state is LocalState.RECOVERING
        if rec.goal is not None and rec.goal.state == "aborted":
            outcome = Outcome.STUCK
            break
        if not fusion and rec.replan_asked:
            outcome = Outcome.STUCK
            break
        if rec.goal is not None and rec.goal.state == "succeeded":
            outcome = Outcome.REACHED
            break
        world.step_once()
        trail.append((w.state.x, w.state.y, w.time))
        min_static = min(min_static, w.static_clearance(w.state))
        min_movers = min(min_movers, w.mover_clearance(w.state, w.time))
        if world.state.ended:
            outcome = Outcome(world.state.value)
            break
        if w.time >= max_time:
            break
    for n in [world, *starts[:-1]]:
        n.close()
    flips = count_flips(rec.paths, gp_cfg.commitment.same_route)
    refused = rec.local.refused if rec.local is not None else 0
    return _result(
        world, outcome, trail, rec, (recoveries, refused), (min_static, min_movers), flips
    )


def _result(
    world: WorldSimNode,
    outcome: Outcome,
    trail: list[tuple[float, float, float]],
    rec: Recorder,
    counts: tuple[int, int],
    clearances: tuple[float, float],
    flips: int,
) -> RunResult:
    w = world.world
    traj = np.array(trail) if trail else np.zeros((0, 3))
    length = float(np.hypot(*np.diff(traj[:, :2], axis=0).T).sum()) if len(traj) > 1 else 0.0
    times = traj[:, 2] if len(traj) else np.zeros(1)
    trails = {
        ob.id: np.array([ob.position_velocity(float(t))[0] for t in times[::5]]) for ob in w.moving
    }
    return RunResult(
        outcome=outcome,
        time_s=w.time,
        path_length=length,
        min_clearance=float(min(clearances)),
        min_clearance_static=float(clearances[0]),
        min_clearance_movers=float(clearances[1]),
        collisions=int(outcome is Outcome.COLLISION),
        hit=w.hit,
        replans=max(0, len(rec.paths) - 1),
        route_flips=flips,
        recoveries=counts[0],
        refused=counts[1],
        trajectory=traj,
        global_paths=rec.paths,
        obstacle_trails=trails,
    )
