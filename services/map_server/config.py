"""map_server's config section."""

from __future__ import annotations

from dataclasses import dataclass

from common.config import require_positive


@dataclass(frozen=True)
class MapServerConfig:
    """These defaults are the only defaults. Exactly one of ``map`` and ``scenario``."""

    map: str | None = None  # [-] a map file `zennav plan` reads (ROS .yaml, .map, .txt), relative
    scenario: str | None = None  # [-] or a scenario file: its known map (simulations), relative
    publish_period: float = 1.0  # [s] at most this often an updated grid
    mark_range: float = 5.0  # [m] only hits this near the robot mark cells
    republish_period: float = 5.0  # [s] the grid again even when unchanged
    pose_max_age: float = 0.5  # [s] a scan is used only with a pose this fresh
    scan_pose_gap: float = 0.25  # [s] widest gap between the poses a scan is placed between
    obstacles_max_age: float = 0.5  # [s] tracked movers older than this are not used

    def __post_init__(self) -> None:
        if (self.map is None) == (self.scenario is None):
            raise ValueError("give exactly one of map (a map file) and scenario")
        require_positive(
            self,
            "publish_period",
            "mark_range",
            "republish_period",
            "pose_max_age",
            "scan_pose_gap",
            "obstacles_max_age",
        )
