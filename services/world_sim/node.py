"""world_sim: the kinematic world of the scenario as a service; it owns sim time.

It is the only service that reads a scenario. The robot driving in it is the stack's robot
profile. Each step of ``dt`` sim seconds it applies the newest velocity command (none within
``stale_after`` sim seconds of its arrival means stop), then publishes the clock, the tracked
obstacles, the scan, odometry and the pose (all stamped with the step's sim time) and its
verdict (SimOutcome). It runs ``speedup`` sim seconds per wall second.

With ``start_on_goal`` the clock stands at 0 until the first Goal arrives (the frame is
republished every ``paused_period`` wall seconds), so a run starts when the stack is ready and
the moving obstacles meet the robot as in the lockstep run. The sim decides ``reached``
(within the scenario's goal tolerance of the goal) and ``collision``; both freeze the world.

The world outlives its process. With a ``checkpoint`` file (`zennav up` gives each run one)
the world's state and the run's are saved every step, and a restarted world_sim resumes from
it: the same time, robot, goal and verdict, so the clock goes on and nobody sends the goal
again. With none, a restart while the goal holder reports an open goal is a lost run
(``lost``, with the reason), never a silent start over nor a wait for a goal already sent.

With ``sensors_only`` (:class:`SensorsOnlyNode`) the robot is a vehicle: its pose comes from
the bus (the MAVLink bridge publishes it) instead of from integrating cmd_vel, and the sim
supplies only the virtual world around it: the scan of the map and the unknown obstacles, the
tracked moving obstacles, and its verdict. Time is the wall clock (a vehicle has no sim
clock, so it publishes no ``clock``, no pose and no odometry): the movers start when the first
goal arrives (with ``start_on_goal``) and move in wall seconds. Every ``dt`` of the scenario it
senses around the newest fresh pose it has not sensed yet, and stamps the scan, the movers and
the verdict with that pose's own stamp, so a planner places the scan at exactly that pose
(both on the vehicle's clock). The verdict is judged as in the sim: ``reached``, ``collision``
(the vehicle's disc overlaps an obstacle of the world: latched, a new goal does not undo it)
and ``timeout`` (the scenario's, in wall seconds since the run started); after a verdict the
movers stand still, and the sensing goes on around the vehicle. Its world runs on wall time
and keeps no checkpoint: a restart during a goal is a lost run.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from common.config import ConfigError
from common.kinematics import RobotState
from common.maps.errors import MapFormatError
from common.messages import (
    Goal,
    GoalStatus,
    Pose2D,
    PoseStamped,
    Scan,
    SimOutcome,
    SimState,
    TrackedObstacle,
    TrackedObstacles,
    Twist,
)
from common.node import Node, NodeContext
from common.topics import Topics
from services.world_sim import checkpoint
from services.world_sim.config import WorldSimConfig
from sim.scenario import Scenario, build_world, load_scenario
from sim.sensors import RangeScanner
from sim.world import FloatArray, Peer, World, WorldError

PEER_ID = 10_000  # [-] the tracker id of the fleet's first other robot (the movers' are below)
REST_SPEED = 0.02  # [m/s] and [rad/s]: a robot of the fleet slower than this is at rest


def load(ctx: NodeContext[WorldSimConfig]) -> Scenario:
    cfg: WorldSimConfig = ctx.config
    try:
        return load_scenario(ctx.resolve(cfg.scenario))
    except MapFormatError as exc:
        raise ConfigError(f"world_sim: {exc}") from None


class _World(Node):
    """What the sim's robot and the world around a vehicle share: the scenario and its world,
    the goal, the run's state and its verdict."""

    def __init__(self, ctx: NodeContext[WorldSimConfig], scenario: Scenario | None) -> None:
        super().__init__(ctx)
        self.cfg: WorldSimConfig = ctx.config
        self.cfg.check_time_base(ctx.time_base, "world_sim")
        sc = scenario if scenario is not None else load(ctx)
        c = self.cfg
        if c.start is not None or c.goal is not None:  # a fleet's robot: its own start, goal
            start = c.start if c.start is not None else (*sc.start, sc.start_yaw)
            goal = c.goal if c.goal is not None else sc.goal
            sc = dataclasses.replace(sc, start=start[:2], start_yaw=start[2], goal=goal)
        self.scenario = sc
        try:
            self.world = build_world(sc, ctx.robot, self.cfg.response)
        except WorldError as exc:
            raise ConfigError(f"world_sim: {exc}") from None
        self.timeout = sc.timeout(ctx.robot)
        self.goal_tol = sc.spec.goal_tolerance
        self.goal = sc.goal
        self.d0 = max(math.dist(sc.start, sc.goal), 1e-9)
        self.state = SimState.PAUSED if self.cfg.start_on_goal else SimState.RUNNING
        self.hit = ""
        self.lost = ""  # why the run is lost ("" unless it is)
        self.held: GoalStatus | None = None  # the goal holder's newest word
        self.peer_poses: dict[str, PoseStamped] = {}  # the fleet's other robots, by namespace
        self.peer_odom: dict[str, Twist] = {}
        self.peer_still: dict[str, float] = {}  # [s] its stamp since when it has been at rest

    def watch_fleet(self) -> None:
        """Hear the fleet's other robots: the pose and odometry their worlds publish."""
        for name in self.cfg.fleet:
            tp = Topics(name)
            self.subscribe(
                tp.pose, PoseStamped, functools.partial(self._on_peer, self.peer_poses, name)
            )
            self.subscribe(tp.odom, Twist, functools.partial(self._on_peer_odom, name))

    def _on_peer(self, into: dict[str, Any], name: str, msg: Any) -> None:
        with self.lock:
            into[name] = msg

    def _on_peer_odom(self, name: str, msg: Twist) -> None:
        at_rest = abs(msg.v) < REST_SPEED and abs(msg.w) < REST_SPEED
        with self.lock:
            self.peer_odom[name] = msg
            if not at_rest:
                self.peer_still.pop(name, None)
            else:
                self.peer_still.setdefault(name, msg.header.stamp)

    def place_peers(self) -> None:
        """The other robots into the world where they last were (a robot heard of once stays
        there: a robot whose world went quiet has stopped, it has not vanished)."""
        if not self.cfg.fleet:
            return
        peers = []
        with self.lock:
            for i, name in enumerate(self.cfg.fleet):
                pose = self.peer_poses.get(name)
                if pose is None:
                    continue
                odom = self.peer_odom.get(name)
                v = odom.v if odom is not None else 0.0
                still = self.peer_still.get(name)
                parked = (
                    odom is not None
                    and still is not None
                    and odom.header.stamp - still >= self.cfg.parked_after
                )
                p = pose.pose
                vx, vy = v * math.cos(p.yaw), v * math.sin(p.yaw)
                r = self.ctx.robot.radius
                peers.append(Peer(PEER_ID + i, name, p.x, p.y, vx, vy, r, parked))
        self.world.set_peers(peers)

    def follow_holder(self) -> None:
        """Hear the goal holder's goal status (asked for at once: a late joiner's answer)."""
        key = self.topics.goal_status
        self.follow(key, GoalStatus, self._on_goal_status, timeout=self.cfg.goal_timeout)

    def _on_goal_status(self, msg: GoalStatus) -> None:
        with self.lock:
            self.held = msg

    def check_goal(self) -> None:
        """At start with no world to resume: a goal the holder says is still open was being
        driven to in a world this process no longer has, so the run is lost (said, not
        started over, and not waited on)."""
        with self.lock:
            gs = self.held
        if gs is not None and gs.open:
            self.state = SimState.LOST
            self.lost = (
                f"world_sim restarted with no checkpoint while goal {gs.id} was {gs.state}: "
                "the world it was driving in is gone"
            )
            self.log.error("the run is lost: %s", self.lost)

    @property
    def running(self) -> bool:
        """Whether the world's clock runs (a goal is being driven to, no verdict yet)."""
        return self.state is SimState.RUNNING

    def _on_goal(self, msg: Goal) -> None:
        with self.lock:
            self.goal = (msg.x, msg.y)
            st = self.world.state
            self.d0 = max(math.dist((st.x, st.y), self.goal), 1e-9)
            if self.state in (SimState.PAUSED, SimState.REACHED, SimState.LOST):
                self.resume(msg)
                self.state, self.lost = SimState.RUNNING, ""
        self.wake.set()

    def resume(self, msg: Goal) -> None:
        """The world's clock starts again (from a pause, or after the last goal was reached)."""
        raise NotImplementedError

    def judge(self, hit: str | None, t: float) -> None:
        """The verdict on the robot where the world has it at ``t`` [s]: ``hit``, what it
        collided with (None: nothing)."""
        st = self.world.state
        if hit is not None:
            self.state, self.hit = SimState.COLLISION, hit
            self.log.warning("collision with %s at t=%.2f s", hit, t)
        elif math.dist((st.x, st.y), self.goal) <= self.goal_tol:
            self.state = SimState.REACHED
            self.log.info("reached the goal at t=%.2f s", t)
        elif t >= self.timeout - 1e-9:
            self.state = SimState.TIMEOUT
            self.log.warning("scenario timeout at t=%.2f s", t)


class WorldSimNode(_World):
    def __init__(
        self,
        ctx: NodeContext[WorldSimConfig],
        clock: Callable[[], float] = time.monotonic,
        scenario: Scenario | None = None,
    ) -> None:
        """``scenario``: one already in memory (the lockstep runner's), instead of the file."""
        super().__init__(ctx, scenario)
        self.speedup = self.cfg.speedup
        self.tick_period = min(0.01, self.scenario.spec.dt / self.speedup / 2)
        self.wall = clock
        self.wall0 = clock()
        self.steps0 = 0
        self.last_pub = -math.inf
        cp = self.cfg.checkpoint
        self.checkpoint = ctx.resolve(cp) if cp is not None else None
        self.world_of = (
            checkpoint.fingerprint(
                ctx.resolve(self.cfg.scenario), ctx.robot, f"{self.cfg.start}{self.cfg.goal}"
            )
            if self.checkpoint is not None
            else ""
        )

    def start(self) -> None:
        self.cmd = self.latest("cmd_vel", self.topics.cmd_vel, Twist, self.cfg.stale_after)
        self.subscribe(self.topics.goal, Goal, self._on_goal)
        self.follow_holder()
        self.watch_fleet()
        if not self.resume_checkpoint():
            self.check_goal()
        self.publish_frame()

    def resume_checkpoint(self) -> bool:
        """Put the world back where the checkpoint has it; False when there is none.
        ConfigError (exit 2, nothing started) for one that cannot be resumed."""
        if self.checkpoint is None:
            return False
        try:
            cp = checkpoint.load(self.checkpoint, self.world_of)
        except checkpoint.CheckpointError as exc:
            raise ConfigError(f"world_sim: checkpoint: {exc}") from None
        if cp is None:
            return False
        self.world.restore(cp.world)
        self.state, self.hit, self.goal, self.d0 = cp.state, cp.hit, cp.goal, cp.d0
        self.wall0, self.steps0 = self.wall(), self.world.steps
        st = cp.world.state
        self.log.info(
            "resumed from %s at t=%.2f s: %s, robot at (%.2f, %.2f)",
            self.checkpoint,
            self.world.time,
            self.state,
            st.x,
            st.y,
        )
        return True

    def save_checkpoint(self) -> None:
        if self.checkpoint is not None:
            cp = checkpoint.Checkpoint(
                self.world.snapshot(), self.state, self.hit, self.goal, self.d0
            )
            checkpoint.save(self.checkpoint, cp, self.world_of)

    def resume(self, msg: Goal) -> None:
        self.log.info("goal %.2f,%.2f: running at %.1fx", msg.x, msg.y, self.speedup)
        self.wall0, self.steps0 = self.wall(), self.world.steps

    def command(self) -> tuple[float, float]:
        """The newest command, or stop when there is none or it is stale (sim time)."""
        cmd = self.cmd.fresh()
        return (0.0, 0.0) if cmd is None else (cmd.v, cmd.w)

    def step_once(self) -> None:
        v, w = self.command()
        self.place_peers()  # where the others are now, for this step's collision and senses
        res = self.world.step(v, w)
        self.judge(str(res.hit or "") if res.collided else None, res.time)
        self.publish_frame()
        self.save_checkpoint()

    def tick(self) -> None:
        now = self.wall()
        if not self.running:
            if now - self.last_pub >= self.cfg.paused_period:
                self.place_peers()
                self.publish_frame()
            return
        due = self.steps0 + int((now - self.wall0) * self.speedup / self.world.dt)
        behind = due - self.world.steps
        if behind > self.cfg.max_catch_up:  # too slow for the wall clock: drop the debt
            behind = self.cfg.max_catch_up  # beyond what this tick catches up
            self.wall0 = (
                now - (self.world.steps + behind - self.steps0) * self.world.dt / self.speedup
            )
        for _ in range(max(0, behind)):
            self.step_once()
            if not self.running:
                break

    def publish_frame(self) -> None:
        t = self.world.time
        st = self.world.state
        ranges, tracked = self.world.sense()
        b = self.bus
        tp = self.topics
        # The clock first: what follows arrives at this step's time on every node's clock.
        b.publish(tp.clock, self.header(tp.clock, t))
        publish_senses(self, t, self.world.scanner, ranges, tracked)
        b.publish(tp.odom, Twist(self.header(tp.odom, t), st.v, st.w))
        b.publish(tp.pose, PoseStamped(self.header(tp.pose, t), Pose2D(st.x, st.y, st.yaw)))
        publish_outcome(self, t, self.world, self.state, self.hit, self.goal, self.d0, self.lost)
        self.last_pub = self.wall()


class SensorsOnlyNode(_World):
    """world_sim around a vehicle: the pose from the bus, the world's senses and verdict back
    (see the module docstring)."""

    def __init__(self, ctx: NodeContext[WorldSimConfig], scenario: Scenario | None = None) -> None:
        super().__init__(ctx, scenario)
        self.period = self.scenario.spec.dt  # [s] wall, between senses
        self.tick_period = min(0.01, self.period / 2)
        self.wall0 = self.clock.now()  # [s] wall when the world's time last resumed ...
        self.time0 = 0.0  # [s] ... from this world time
        self.last_sense = -math.inf  # [s] wall
        self.sensed: tuple[float, int] | None = None  # the stamp and seq sensed last

    def start(self) -> None:
        self.pose = self.latest("pose", self.topics.pose, PoseStamped, self.cfg.pose_max_age)
        self.subscribe(self.topics.goal, Goal, self._on_goal)
        self.follow_holder()
        self.watch_fleet()
        self.check_goal()

    def waiting_for(self) -> list[str]:
        return ["pose"] if self.pose.last() is None else []

    def world_time(self, now: float) -> float:
        """[s] the movers' time: wall seconds while running, frozen otherwise."""
        return self.time0 + (now - self.wall0) if self.running else self.world.time

    def resume(self, msg: Goal) -> None:
        self.log.info("goal %.2f,%.2f: the world runs on wall time", msg.x, msg.y)
        self.time0, self.wall0 = self.world.time, self.clock.now()

    def tick(self) -> None:
        now = self.clock.now()
        if now - self.last_sense < self.period - 1e-9:
            return
        msg = self.pose.fresh()
        if msg is None:
            self.detail = f"not sensing: {self.pose.why_not()}"
            return
        if self.sensed == (msg.header.stamp, msg.header.seq):
            return  # nothing new to sense around
        p = msg.pose  # finite: the codec drops a message that is not
        self.detail = ""
        self.place_peers()
        self.last_sense, self.sensed = now, (msg.header.stamp, msg.header.seq)
        with self.lock:
            t = max(self.world_time(now), self.world.time)
            hit = self.world.place(RobotState(p.x, p.y, p.yaw), t)
            if self.running:
                self.judge(hit, t)
        self.publish_frame(msg.header.stamp)

    def publish_frame(self, stamp: float) -> None:
        ranges, tracked = self.world.sense()
        publish_senses(self, stamp, self.world.scanner, ranges, tracked)
        publish_outcome(
            self, stamp, self.world, self.state, self.hit, self.goal, self.d0, self.lost
        )


def publish_senses(
    node: Node,
    stamp: float,
    scanner: RangeScanner,
    ranges: FloatArray,
    tracked: list[TrackedObstacle],
) -> None:
    """The tracked movers and the scan of ``ranges`` [m] by ``scanner``, stamped ``stamp`` [s]."""
    b, tp = node.bus, node.topics
    b.publish(tp.obstacles, TrackedObstacles(node.header(tp.obstacles, stamp), tuple(tracked)))
    b.publish(
        tp.scan,
        Scan(
            node.header(tp.scan, stamp),
            scanner.angle_min,
            scanner.angle_increment,
            scanner.max_range,
            ranges.astype(np.float32),
        ),
    )


def publish_outcome(
    node: Node,
    stamp: float,
    world: World,
    state: SimState,
    hit: str,
    goal: tuple[float, float],
    d0: float,
    lost: str = "",
) -> None:
    """The verdict (SimOutcome) on the robot where ``world`` has it, stamped ``stamp`` [s]
    (``lost``: why the run is lost)."""
    st = world.state
    d = math.dist((st.x, st.y), goal)
    progress = min(1.0, max(0.0, 1.0 - d / d0))
    key = node.topics.sim_outcome
    out = SimOutcome(node.header(key, stamp), state, hit, st.x, st.y, d, progress, lost)
    node.bus.publish(key, out)


def make_node(ctx: NodeContext[WorldSimConfig]) -> Node:
    """The sim's own robot, or with ``sensors_only`` the world around a vehicle."""
    cfg: WorldSimConfig = ctx.config
    return SensorsOnlyNode(ctx) if cfg.sensors_only else WorldSimNode(ctx)
