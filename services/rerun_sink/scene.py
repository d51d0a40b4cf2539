"""What the viewer draws, from our messages: plain shapes on entity paths, no rerun here.

:class:`Scene` takes one message at a time (with the topic it came on and when it arrived)
and returns the shapes to log at the message's stamp; services/rerun_sink/rr_log.py turns
them into Rerun calls. The live sink and `zennav view` share both, so a recording and a live
run look the same. All positions are ENU world metres (entities under ``world/``).

Entities: ``world/map`` (the occupancy grid), ``world/path`` and ``world/path/key_points``
(red), ``world/robot`` (its disc at the robot's radius) and ``world/robot/heading``,
``world/scan`` (the beams' hits, at the pose nearest before the scan), ``world/obstacles``
and ``world/obstacles/trails``, ``world/candidates`` (the DWA's admissible rollouts coloured
by score) and ``world/candidates/best``, ``world/keypoint``, ``world/goal``; scalars under
``plots/``: ``v`` and ``w`` (commanded), ``distance_to_goal`` (``along_path`` from the key
point, ``straight`` from the sim's verdict), ``plan_ms`` and
``loop_latency_ms`` (a command's arrival after the pose before it, as the observer sees it).
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from typing import TypeAlias

import numpy as np
import numpy.typing as npt

from common.messages import (
    Candidates,
    Goal,
    KeyPoint,
    MapMsg,
    Message,
    PathMsg,
    PlanResult,
    PoseStamped,
    Scan,
    SimOutcome,
    TrackedObstacles,
    Twist,
)
from common.scan import beam_ends

F64 = npt.NDArray[np.float64]
U8 = npt.NDArray[np.uint8]
RGBA: TypeAlias = tuple[int, int, int, int]

RED: RGBA = (230, 30, 30, 255)
PATH_BLUE: RGBA = (40, 90, 220, 255)
ROBOT: RGBA = (20, 160, 60, 200)
SCAN: RGBA = (250, 160, 0, 255)
MOVER: RGBA = (160, 40, 200, 200)
BEST: RGBA = (0, 200, 80, 255)
GOAL: RGBA = (250, 200, 0, 255)


@dataclass(frozen=True)
class Points:
    path: str
    positions: F64  # (n, 2) [m]
    radii: F64  # (n,) [m]
    colors: tuple[RGBA, ...] | U8  # one colour, or (n, 4)


@dataclass(frozen=True)
class Strips:
    path: str
    strips: tuple[F64, ...]  # each (k, 2) [m]
    width: float  # [m]
    colors: tuple[RGBA, ...] | U8  # one colour, or (n, 4)


@dataclass(frozen=True)
class Arrows:
    path: str
    origins: F64  # (n, 2) [m]
    vectors: F64  # (n, 2) [m]
    color: RGBA


@dataclass(frozen=True)
class Grid:
    path: str
    blocked: npt.NDArray[np.bool_]  # (height, width), row 0 at the top (north)
    resolution: float  # [m/cell]
    origin: tuple[float, float]  # [m] ENU corner of the bottom-left cell


@dataclass(frozen=True)
class Scalar:
    path: str
    value: float


Shape: TypeAlias = Points | Strips | Arrows | Grid | Scalar


@dataclass
class Frame:
    """What one message adds to the view, at its stamp."""

    stamp: float  # [s]
    shapes: list[Shape] = field(default_factory=list)


def score_colors(scores: npt.NDArray[np.floating]) -> U8:
    """(n, 4) colours from blue (the lowest score) through to yellow (the highest)."""
    s = np.asarray(scores, dtype=np.float64)
    if s.size == 0:
        return np.zeros((0, 4), dtype=np.uint8)
    lo, hi = float(s.min()), float(s.max())
    t = (s - lo) / (hi - lo) if hi > lo else np.ones_like(s)
    rgba = np.column_stack(
        (40 + 210 * t, 40 + 180 * t, 200 - 170 * t, np.full_like(t, 160))
    ).astype(np.uint8)
    return rgba


class Scene:
    """Messages in, shapes out; holds what later messages need (the poses, the trails)."""

    def __init__(self, robot_radius: float, trail: int = 50, max_trails: int = 32) -> None:
        self.radius = robot_radius  # [m]
        self.trail = trail  # [points] per mover
        self.max_trails = max_trails  # movers followed at once (the oldest is forgotten)
        self._pose: PoseStamped | None = None
        self._pose_received = math.nan  # [s] observer's clock
        self._trails: OrderedDict[int, deque[tuple[float, float]]] = OrderedDict()

    def frame(self, topic: str, msg: Message, received: float) -> Frame | None:
        """The shapes of one message that arrived on ``topic`` at ``received`` [s]; None for a
        message the view does not show."""
        stamp = float(getattr(getattr(msg, "header", None), "stamp", received))
        out = Frame(stamp)
        if isinstance(msg, MapMsg):
            g = msg.to_grid()
            out.shapes.append(Grid("world/map", g.blocked, g.resolution, g.origin))
        elif isinstance(msg, PathMsg):
            out.shapes.append(Strips("world/path", (np.asarray(msg.poses),), 0.03, (PATH_BLUE,)))
            kp = np.asarray(msg.key_points)
            out.shapes.append(Points("world/path/key_points", kp, np.full(len(kp), 0.12), (RED,)))
        elif isinstance(msg, PoseStamped):
            self._pose, self._pose_received = msg, received
            p = msg.pose
            xy = np.array([[p.x, p.y]])
            out.shapes.append(Points("world/robot", xy, np.array([self.radius]), (ROBOT,)))
            heading = np.array([[math.cos(p.yaw), math.sin(p.yaw)]]) * 2 * self.radius
            out.shapes.append(Arrows("world/robot/heading", xy, heading, ROBOT))
        elif isinstance(msg, Scan):
            if self._pose is None:
                return None  # nowhere to put it yet
            p = self._pose.pose
            ends, hit = beam_ends(
                p.x, p.y, p.yaw, msg.angle_min, msg.angle_increment, msg.ranges, msg.range_max
            )
            pts = ends[hit]
            out.shapes.append(Points("world/scan", pts, np.full(len(pts), 0.04), (SCAN,)))
        elif isinstance(msg, TrackedObstacles):
            out.shapes.extend(self._obstacles(msg))
        elif isinstance(msg, Candidates):
            out.shapes.extend(self._candidates(msg))
        elif isinstance(msg, KeyPoint):
            xy = np.array([[msg.x, msg.y]])
            out.shapes.append(Points("world/keypoint", xy, np.array([0.18]), (RED,)))
            out.shapes.append(Scalar("plots/distance_to_goal/along_path", msg.remaining))
        elif isinstance(msg, Goal):
            xy = np.array([[msg.x, msg.y]])
            out.shapes.append(Points("world/goal", xy, np.array([0.25]), (GOAL,)))
        elif isinstance(msg, Twist) and topic == "cmd_vel":
            out.shapes.append(Scalar("plots/v", msg.v))
            out.shapes.append(Scalar("plots/w", msg.w))
            if math.isfinite(self._pose_received) and received >= self._pose_received:
                latency = (received - self._pose_received) * 1000.0
                out.shapes.append(Scalar("plots/loop_latency_ms", latency))
        elif isinstance(msg, PlanResult):
            out.shapes.append(Scalar("plots/plan_ms", msg.plan_ms))
        elif isinstance(msg, SimOutcome):
            out.shapes.append(Scalar("plots/distance_to_goal/straight", msg.distance_to_goal))
        else:
            return None
        return out

    def _obstacles(self, msg: TrackedObstacles) -> list[Shape]:
        obs = msg.obstacles
        xy = np.array([[o.x, o.y] for o in obs], dtype=np.float64).reshape(-1, 2)
        radii = np.array([o.radius for o in obs], dtype=np.float64)
        for o in obs:
            t = self._trails.pop(o.id, None) or deque(maxlen=self.trail)
            t.append((o.x, o.y))
            self._trails[o.id] = t  # most recently seen last
            while len(self._trails) > self.max_trails:
                self._trails.popitem(last=False)
        seen = {o.id for o in obs}
        strips = tuple(
            np.array(t, dtype=np.float64) for i, t in self._trails.items() if i in seen and t
        )
        return [
            Points("world/obstacles", xy, radii, (MOVER,)),
            Strips("world/obstacles/trails", strips, 0.02, (MOVER,)),
        ]

    def _candidates(self, msg: Candidates) -> list[Shape]:
        traj = np.asarray(msg.trajectories, dtype=np.float64)
        ok = np.asarray(msg.admissible).astype(bool)
        strips = tuple(traj[ok])
        shapes: list[Shape] = [
            Strips("world/candidates", strips, 0.01, score_colors(np.asarray(msg.scores)[ok]))
        ]
        best = (traj[msg.best],) if msg.best >= 0 else ()
        shapes.append(Strips("world/candidates/best", best, 0.04, (BEST,)))
        return shapes
