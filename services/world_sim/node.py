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
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from common.config import ConfigError
from common.maps.errors import MapFormatError
from common.messages import (
    Goal,
    Pose2D,
    PoseStamped,
    Scan,
    SimOutcome,
    SimState,
    TrackedObstacle,
    TrackedObstacles,
    Twist,
)
from common.node import Node, NodeContext, run_service
from services.world_sim.config import WorldSimConfig
from sim.scenario import Scenario, build_world, load_scenario


def load(ctx: NodeContext) -> Scenario:
    cfg: WorldSimConfig = ctx.config
    try:
        return load_scenario(ctx.resolve(cfg.scenario))
    except MapFormatError as exc:
        raise ConfigError(f"world_sim: {exc}") from None


class WorldSimNode(Node):
    def __init__(
        self,
        ctx: NodeContext,
        clock: Callable[[], float] = time.monotonic,
        scenario: Scenario | None = None,
    ) -> None:
        """``scenario``: one already in memory (the lockstep runner's), instead of the file."""
        super().__init__(ctx)
        self.cfg: WorldSimConfig = ctx.config
        sc = scenario if scenario is not None else load(ctx)
        self.scenario = sc
        self.world = build_world(sc, ctx.robot)
        self.speedup = self.cfg.speedup
        self.tick_period = min(0.01, sc.spec.dt / self.speedup / 2)
        self.timeout = sc.timeout(ctx.robot)
        self.goal_tol = sc.spec.goal_tolerance
        self.goal = sc.goal
        self.d0 = max(math.dist(sc.start, sc.goal), 1e-9)
        self.wall = clock
        self.running = not self.cfg.start_on_goal
        self.state: SimState = "running" if self.running else "paused"
        self.hit = ""
        self.wall0 = clock()
        self.steps0 = 0
        self.last_pub = -math.inf

    def start(self) -> None:
        self.cmd = self.latest("cmd_vel", self.topics.cmd_vel, Twist, self.cfg.stale_after)
        self.subscribe(self.topics.goal, Goal, self._on_goal)
        self.publish_frame()

    def _on_goal(self, msg: Goal) -> None:
        with self.lock:
            self.goal = (msg.x, msg.y)
            st = self.world.state
            self.d0 = max(math.dist((st.x, st.y), self.goal), 1e-9)
            if self.state in ("paused", "reached"):
                self.log.info("goal %.2f,%.2f: running at %.1fx", msg.x, msg.y, self.speedup)
                self.state = "running"
                self.running = True
                self.wall0, self.steps0 = self.wall(), self.world.steps
        self.wake.set()

    def command(self) -> tuple[float, float]:
        """The newest command, or stop when there is none or it is stale (sim time)."""
        cmd = self.cmd.fresh()
        return (0.0, 0.0) if cmd is None else (cmd.v, cmd.w)

    def step_once(self) -> None:
        v, w = self.command()
        res = self.world.step(v, w)
        if res.collided:
            self.state, self.hit = "collision", str(res.hit or "")
            self.log.warning("collision with %s at t=%.2f s", res.hit, res.time)
        elif math.dist((res.state.x, res.state.y), self.goal) <= self.goal_tol:
            self.state = "reached"
            self.log.info("reached the goal at t=%.2f s", res.time)
        elif res.time >= self.timeout - 1e-9:
            self.state = "timeout"
            self.log.warning("scenario timeout at t=%.2f s", res.time)
        self.running = self.state == "running"
        self.publish_frame()

    def tick(self) -> None:
        now = self.wall()
        if not self.running:
            if now - self.last_pub >= self.cfg.paused_period:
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
        scan, tracked = self.world.sense()
        b = self.bus
        tp = self.topics
        # The clock first: what follows arrives at this step's time on every node's clock.
        b.publish(tp.clock, self.header(tp.clock, t))
        b.publish(
            tp.obstacles,
            TrackedObstacles(
                self.header(tp.obstacles, t),
                tuple(TrackedObstacle(o.id, o.x, o.y, o.vx, o.vy, o.radius) for o in tracked),
            ),
        )
        inc = float(scan.angles[1] - scan.angles[0]) if len(scan.angles) > 1 else 0.0
        b.publish(
            tp.scan,
            Scan(
                self.header(tp.scan, t),
                float(scan.angles[0]),
                inc,
                scan.max_range,
                scan.ranges.astype(np.float32),
            ),
        )
        b.publish(tp.odom, Twist(self.header(tp.odom, t), st.v, st.w))
        b.publish(tp.pose, PoseStamped(self.header(tp.pose, t), Pose2D(st.x, st.y, st.yaw)))
        d = math.dist((st.x, st.y), self.goal)
        progress = min(1.0, max(0.0, 1.0 - d / self.d0))
        b.publish(
            tp.sim_outcome,
            SimOutcome(
                self.header(tp.sim_outcome, t), self.state, self.hit, st.x, st.y, d, progress
            ),
        )
        self.last_pub = self.wall()


def main() -> int:
    return run_service("world_sim", WorldSimConfig, WorldSimNode)
