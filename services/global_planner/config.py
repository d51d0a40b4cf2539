"""global_planner's config section."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from services.global_planner.car_path import CarPathConfig
from services.global_planner.inflation import Inflation
from services.global_planner.planner import CostmapKind
from services.global_planner.routes import CommitmentConfig


@dataclass(frozen=True)
class GlobalPlannerConfig:
    """These defaults are the only defaults."""

    algorithm: Literal["improved", "astar"] = "improved"  # [-] the paper's improved or plain A*
    costmap: CostmapKind = "inflated"  # [-] inflated: robot-sized; paper: a point robot (D_st)
    inflation: Inflation = field(default_factory=Inflation)  # used by costmap: inflated
    commit: bool = True  # [-] keep the current route unless blocked or clearly beaten (routes.py)
    commitment: CommitmentConfig = field(default_factory=CommitmentConfig)
    car: CarPathConfig = field(default_factory=CarPathConfig)  # robot.kinematics car: arcs
    replan_interval: float = 1.0  # [s] between replans at most
    map_timeout: float = 0.5  # [s] wall, for the newest grid from the map server
    pose_max_age: float = 0.5  # [s] plans start only from a pose this fresh

    def __post_init__(self) -> None:
        if not (self.replan_interval >= 0 and self.map_timeout > 0 and self.pose_max_age > 0):
            raise ValueError("replan_interval must be >= 0, map_timeout and pose_max_age > 0")
