"""world_sim: the kinematic world of the scenario as a service; it owns time.

Each step of ``dt`` sim seconds it applies the newest velocity command (a command stamped more
than ``stale_after`` sim seconds ago means stop), then publishes obstacles, scan, odom and pose
(one header: stamp = sim time, seq = frame), the clock (a Header) and the outcome (KeyPoint on
``sim/outcome``, see services.common_node). It runs ``speedup`` sim seconds per wall second.

With ``start_on_goal`` the clock stands at 0 until the first Goal arrives (the frame is
republished every ``paused_period`` wall seconds), so a run starts when the stack is ready and
the moving obstacles meet the robot as in the in-process run. The sim decides ``reached``
(within the key-point goal tolerance of the goal) and ``collision``; both freeze the world.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from common.messages import (
    Goal,
    Header,
    KeyPoint,
    Pose2D,
    PoseStamped,
    Scan,
    TrackedObstacle,
    TrackedObstacles,
    Twist,
)
from services.common_node import Node, NodeContext, run_service
from zennav.scenario import build_world


@dataclass(frozen=True)
class WorldSimConfig:
    """These defaults are the only defaults."""

    stale_after: float = 0.5  # [s] sim, commands older than this stop the robot
    start_on_goal: bool = True  # the clock waits at 0 for the first goal
    paused_period: float = 0.1  # [s] wall, between frames while paused or over
    max_catch_up: int = 5  # [-] steps per tick at most when behind the wall clock

    def __post_init__(self) -> None:
        if not (self.stale_after > 0 and self.paused_period > 0 and self.max_catch_up >= 1):
            raise ValueError("stale_after, paused_period must be > 0, max_catch_up >= 1")


class WorldSimNode(Node):
    def __init__(self, ctx: NodeContext, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(ctx)
        self.cfg = ctx.config.world_sim
        sc = ctx.scenario
        spec = sc.spec
        self.world = build_world(sc)
        self.speedup = ctx.config.speedup
        self.tick_period = min(0.01, spec.dt / self.speedup / 2)
        self.timeout = sc.timeout
        self.goal_tol = spec.keypoints.goal_tolerance
        self.goal = sc.goal
        self.d0 = max(math.dist(sc.start, sc.goal), 1e-9)
        self.clock = clock
        self.running = not self.cfg.start_on_goal
        self.state = "running" if self.running else "paused"
        self.wall0 = clock()
        self.steps0 = 0
        self.last_pub = -math.inf
        self.cmd: Twist | None = None
        self.frame = 0

    def start(self) -> None:
        self.subscribe(self.topics.cmd_vel, Twist, self._on_cmd)
        self.subscribe(self.topics.goal, Goal, self._on_goal)
        self.publish_frame()

    def _on_cmd(self, msg: Twist) -> None:
        with self.lock:
            if self.cmd is None or msg.header.stamp >= self.cmd.header.stamp:
                self.cmd = msg

    def _on_goal(self, msg: Goal) -> None:
        with self.lock:
            self.goal = (msg.x, msg.y)
            st = self.world.state
            self.d0 = max(math.dist((st.x, st.y), self.goal), 1e-9)
            if self.state in ("paused", "reached"):
                self.log.info("goal %.2f,%.2f: running at %.1fx", msg.x, msg.y, self.speedup)
                self.state = "running"
                self.running = True
                self.wall0, self.steps0 = self.clock(), self.world.steps
        self.wake.set()

    def command(self) -> tuple[float, float]:
        """The newest command, or stop when there is none or it is stale (sim time)."""
        with self.lock:
            cmd = self.cmd
        if cmd is None or self.world.time - cmd.header.stamp > self.cfg.stale_after:
            return 0.0, 0.0
        return cmd.v, cmd.w

    def step_once(self) -> None:
        v, w = self.command()
        res = self.world.step(v, w)
        if res.collided:
            self.state = f"collision:{res.hit}"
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
        now = self.clock()
        if not self.running:
            if now - self.last_pub >= self.cfg.paused_period:
                self.publish_frame()
            return
        due = self.steps0 + int((now - self.wall0) * self.speedup / self.world.dt)
        behind = due - self.world.steps
        if behind > self.cfg.max_catch_up:  # too slow for the wall clock: drop the debt
            self.wall0 = now - (self.world.steps - self.steps0) * self.world.dt / self.speedup
            behind = self.cfg.max_catch_up
        for _ in range(max(0, behind)):
            self.step_once()
            if not self.running:
                break

    def publish_frame(self) -> None:
        self.frame += 1
        t = self.world.time
        h = Header(t, self.frame)
        st = self.world.state
        scan, tracked = self.world.sense()
        b = self.bus
        tp = self.topics
        b.publish(tp.obstacles, TrackedObstacles(h, tuple(_tracked(o) for o in tracked)))
        inc = float(scan.angles[1] - scan.angles[0]) if len(scan.angles) > 1 else 0.0
        b.publish(
            tp.scan,
            Scan(h, float(scan.angles[0]), inc, scan.max_range, scan.ranges.astype(np.float32)),
        )
        b.publish(tp.odom, Twist(h, st.v, st.w))
        b.publish(tp.pose, PoseStamped(h, Pose2D(st.x, st.y, st.yaw)))
        b.publish(tp.clock, h)
        d = math.dist((st.x, st.y), self.goal)
        progress = min(1.0, max(0.0, 1.0 - d / self.d0))
        b.publish(tp.sim_outcome, KeyPoint(h, 0, st.x, st.y, progress, d, self.state))
        self.last_pub = self.clock()


def _tracked(o: object) -> TrackedObstacle:
    from sim.sensors import TrackedObstacle as SimTracked

    assert isinstance(o, SimTracked)
    return TrackedObstacle(o.id, o.x, o.y, o.vx, o.vy, o.radius)


def main() -> int:
    return run_service("world_sim", WorldSimNode)
