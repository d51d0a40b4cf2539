"""The key-point manager: walks the robot along the global path's key turning points.

It holds the key points in world metres, gives the local planner the current one, advances
when the robot is within ``switch_radius`` of it or has passed it, reports progress along the
path, and says BLOCKED when the path ahead runs into newly sensed obstacles or the robot makes
no progress for ``no_progress_time``, so that the global planner replans.

"Passed": the robot's projection on the segment into the key point lies beyond it and the
robot is nearer the outgoing segment than ``pass_tolerance``; this catches a key point the
local planner swung wide of (to dodge an obstacle) without skipping one it has not reached.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from common.geometry import segment_distance
from common.messages import FollowState

Point = tuple[float, float]
Visible = Callable[[Point, Point], bool]  # can the robot drive straight from a to b?


@dataclass(frozen=True)
class KeypointConfig:
    """These defaults are the only defaults."""

    switch_radius: float = 0.35  # [m] a key point this near counts as reached ...
    blind_radius: float = 0.1  # [m] ... this near only, when the next one is out of sight
    goal_tolerance: float = 0.3  # [m] the final key point (the goal) needs this
    pass_tolerance: float = 0.5  # [m] lateral distance within which a point counts as passed
    lookahead: int = 2  # [-] path segments ahead checked for new obstacles
    blocked_clearance: float = 0.3  # [m] a new obstacle this near a segment blocks it
    no_progress_time: float = 10.0  # [s] without getting closer along the path: blocked
    min_progress: float = 0.3  # [m] what counts as getting closer
    # 0: only the current key point can be passed. > 0: the robot on a segment up to this far
    # along the path ahead (within pass_tolerance of it, the nearest) has passed every key
    # point before it. A car steering for a carrot (local_planner.lookahead) cuts the small
    # bends of its route and misses their key points, which then held it back as unreached.
    skip_ahead: float = 0.0  # [m]

    def __post_init__(self) -> None:
        if not 0.0 <= self.blind_radius <= self.switch_radius:
            raise ValueError(
                f"blind_radius must be 0..switch_radius ({self.switch_radius!r} m),"
                f" got {self.blind_radius!r}"
            )


@dataclass(frozen=True)
class KeypointStatus:
    state: FollowState
    index: int  # current key point
    target: Point  # [m] the current key point
    progress: float  # [-] share of the path length covered, 0..1
    remaining: float  # [m] along the key points from the robot to the goal
    reason: str  # why BLOCKED, else ""


@dataclass
class KeypointManager:
    key_points: list[Point]  # [m] world ENU, start first, goal last
    config: KeypointConfig = field(default_factory=KeypointConfig)
    visible: Visible | None = None  # None: every next key point counts as in sight
    index: int = field(default=1, init=False)
    _best_remaining: float = field(default=math.inf, init=False)
    _best_time: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        if len(self.key_points) < 1:
            raise ValueError("a key-point path needs at least the goal")
        self.key_points = [(float(x), float(y)) for x, y in self.key_points]
        if len(self.key_points) == 1:
            self.index = 0
        seg = [math.dist(a, b) for a, b in zip(self.key_points, self.key_points[1:], strict=False)]
        self._suffix = [sum(seg[i:]) for i in range(len(seg) + 1)]  # [m] from key point i on

    @property
    def goal(self) -> Point:
        return self.key_points[-1]

    def remaining(self, pose: Point) -> float:
        """[m] from the robot via the current key point and the rest to the goal."""
        return math.dist(pose, self.key_points[self.index]) + self._suffix[self.index]

    def _skip(self, pose: Point) -> None:
        """Move on to the end of the segment ahead that the robot is on (see skip_ahead)."""
        kps = self.key_points
        first = max(self.index - 1, 0)
        best, best_d = -1, math.inf
        for j in range(first, len(kps) - 1):
            if self._suffix[first] - self._suffix[j] > self.config.skip_ahead:
                break
            d = float(segment_distance(np.array([pose]), kps[j], kps[j + 1])[0])
            if d <= best_d:  # ties: the later segment
                best, best_d = j, d
        if best >= self.index and best_d <= self.config.pass_tolerance:
            self.index = best + 1

    def _advance(self, pose: Point) -> None:
        if self.config.skip_ahead > 0:
            self._skip(pose)
        last = len(self.key_points) - 1
        while self.index < last:
            kp = self.key_points[self.index]
            nxt = self.key_points[self.index + 1]
            d = math.dist(pose, kp)
            # Cutting a corner early is what the switch radius is for, but not where the robot
            # cannot drive straight to the next key point (the mouth of a narrow corridor):
            # there it keeps heading for the key point itself until close to it.
            in_sight = self.visible is None or self.visible(pose, nxt)
            if d <= (self.config.switch_radius if in_sight else self.config.blind_radius):
                self.index += 1
                continue
            if not in_sight:
                break
            prev = self.key_points[self.index - 1] if self.index > 0 else kp
            dx, dy = kp[0] - prev[0], kp[1] - prev[1]
            beyond = (pose[0] - kp[0]) * dx + (pose[1] - kp[1]) * dy > 0
            near_next = segment_distance(np.array([pose]), kp, nxt)[0] <= self.config.pass_tolerance
            if beyond and near_next and (dx or dy):
                self.index += 1
                continue
            break

    def update(
        self, t: float, pose: Point, new_obstacles: npt.NDArray[np.float64] | None = None
    ) -> KeypointStatus:
        """Where the robot stands at time ``t`` [s]. ``new_obstacles``: sensed world points
        [m] that the global planner's map did not have (neither known walls nor movers)."""
        self._advance(pose)
        remaining = self.remaining(pose)
        total = max(self._suffix[0], 1e-9)
        progress = min(1.0, max(0.0, 1.0 - remaining / total)) if self._suffix[0] > 0 else 1.0
        target = self.key_points[self.index]
        last = self.index == len(self.key_points) - 1
        if last and math.dist(pose, target) <= self.config.goal_tolerance:
            return KeypointStatus(FollowState.ARRIVED, self.index, target, 1.0, 0.0, "")

        if remaining < self._best_remaining - self.config.min_progress:
            self._best_remaining, self._best_time = remaining, t
        reason = ""
        if t - self._best_time >= self.config.no_progress_time:
            reason = f"no progress for {t - self._best_time:.1f} s"
        elif new_obstacles is not None and len(new_obstacles):
            pts = np.asarray(new_obstacles, dtype=np.float64).reshape(-1, 2)
            path = [pose, *self.key_points[self.index : self.index + self.config.lookahead]]
            for a, b in itertools.pairwise(path):
                d = segment_distance(pts, a, b)
                if d.min() <= self.config.blocked_clearance:
                    reason = (
                        f"new obstacle {d.min():.2f} m from the path toward {b[0]:.1f},{b[1]:.1f}"
                    )
                    break
        state = FollowState.BLOCKED if reason else FollowState.FOLLOWING
        return KeypointStatus(state, self.index, target, progress, remaining, reason)

    def replace_path(self, key_points: list[Point], t: float) -> None:
        """A new global path (after a replan): start over along it."""
        self.key_points = [(float(x), float(y)) for x, y in key_points]
        self.index = 1 if len(self.key_points) > 1 else 0
        self.__post_init__()
        self._best_remaining, self._best_time = math.inf, t
