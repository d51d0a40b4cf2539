"""world_sim's config section."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class WorldSimConfig:
    """These defaults are the only defaults; ``scenario`` is required."""

    scenario: str  # [-] the scenario file (map, start, obstacles, sensors), relative
    speedup: float = 1.0  # [-] sim seconds per wall second
    stale_after: float = 0.5  # [s] sim, a command older than this stops the robot
    start_on_goal: bool = True  # [-] the clock waits at 0 for the first goal
    paused_period: float = 0.1  # [s] wall, between frames while paused or over
    max_catch_up: int = 5  # [-] steps per tick at most when behind the wall clock

    def __post_init__(self) -> None:
        if not self.speedup > 0:
            raise ValueError(f"speedup must be > 0, got {self.speedup!r}")
        if not (self.stale_after > 0 and self.paused_period > 0 and self.max_catch_up >= 1):
            raise ValueError("stale_after, paused_period must be > 0, max_catch_up >= 1")
