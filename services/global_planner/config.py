"""global_planner's config section."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class GlobalPlannerConfig:
    """These defaults are the only defaults."""

    algorithm: Literal["improved", "astar"] = "improved"  # [-] the paper's improved or plain A*
    replan_interval: float = 1.0  # [s] between replans at most
    map_timeout: float = 0.5  # [s] wall, for the newest grid from the map server
    pose_max_age: float = 0.5  # [s] plans start only from a pose this fresh

    def __post_init__(self) -> None:
        if not (self.replan_interval >= 0 and self.map_timeout > 0 and self.pose_max_age > 0):
            raise ValueError("replan_interval must be >= 0, map_timeout and pose_max_age > 0")
