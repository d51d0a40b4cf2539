"""world_sim's config section."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from common.clock import TimeBase
from common.config import ConfigError
from common.kinematics import Response
from common.topics import check_name


@dataclass(frozen=True)
class WorldSimConfig:
    """These defaults are the only defaults; ``scenario`` is required."""

    scenario: str  # [-] the scenario file (map, start, obstacles, sensors), relative
    speedup: float = 1.0  # [-] sim seconds per wall second (sensors_only: 1, unused)
    stale_after: float = 0.5  # [s] sim, a command older than this stops the robot
    start_on_goal: bool = True  # [-] the clock waits at 0 for the first goal
    paused_period: float = 0.1  # [s] wall, between frames while paused or over
    max_catch_up: int = 5  # [-] steps per tick at most when behind the wall clock
    sensors_only: bool = False  # [-] true: the robot is a vehicle whose pose comes from the bus;
    # the sim supplies the world around it (scan, movers, verdict) on wall time
    pose_max_age: float = 0.5  # [s] wall, sensors_only: no sensing around an older pose
    # The world survives its process: its state is saved to this file every step and a restart
    # resumes from it (`zennav up` gives each run its own). null: none, and a restart while a
    # goal is active reports the run lost (it never starts the world over silently).
    checkpoint: str | None = None  # [-] file, relative to the config
    goal_timeout: float = 1.0  # [s] wall, at start: the holder's answer of the active goal
    # A fleet on one bus (`zennav up --robots N`): this robot's own start and goal instead of
    # the scenario's, and the other robots' namespaces. Each of them is a disc in this world
    # where its own world_sim last put it (its pose and odometry on the bus): scanned, tracked
    # as a mover, and a collision with ``robot:<name>`` when this robot overlaps it.
    start: tuple[float, float, float] | None = None  # [m, m, rad] ENU x, y, yaw; None: scenario's
    goal: tuple[float, float] | None = None  # [m] ENU; None: the scenario's
    fleet: tuple[str, ...] = ()  # [-] the other robots' namespaces
    # A robot of the fleet at rest this long (by its own odometry's stamps) is parked: no
    # longer tracked as a mover, so the map marks it and the global planner goes round it.
    parked_after: float = 2.0  # [s]
    # The sim's robot answering its commands late, as a vehicle does (a measured one's:
    # `zennav experiment vehicle`); all 0: at once, within the acceleration limits.
    response: Response = field(default_factory=Response)

    def __post_init__(self) -> None:
        if not self.speedup > 0:
            raise ValueError(f"speedup must be > 0, got {self.speedup!r}")
        if not (self.stale_after > 0 and self.paused_period > 0 and self.max_catch_up >= 1):
            raise ValueError("stale_after, paused_period must be > 0, max_catch_up >= 1")
        if not self.goal_timeout > 0:
            raise ValueError(f"goal_timeout must be > 0 s, got {self.goal_timeout!r}")
        for v in (*(self.start or ()), *(self.goal or ())):
            if not math.isfinite(v):
                raise ValueError(f"start and goal must be finite, got {self.start}, {self.goal}")
        for name in self.fleet:
            check_name("fleet robot", name)  # TopicError is a ValueError
        if not self.parked_after > 0:
            raise ValueError(f"parked_after must be > 0 s, got {self.parked_after!r}")
        if len(set(self.fleet)) != len(self.fleet):
            raise ValueError(f"fleet must name each robot once, got {list(self.fleet)}")
        if not self.pose_max_age > 0:
            raise ValueError(f"pose_max_age must be > 0 s, got {self.pose_max_age!r}")

    def check_time_base(self, time_base: TimeBase, where: str) -> None:
        """The stack's time base must fit the mode: a vehicle has no sim clock, so
        sensors_only needs ``time_base: wall``; the sim's own robot needs ``sim``."""
        want = "wall" if self.sensors_only else "sim"
        if time_base != want:
            mode = "sensors_only: true" if self.sensors_only else "the sim's own robot"
            raise ConfigError(f"{where}: {mode} needs time_base: {want}, got {time_base!r}")
