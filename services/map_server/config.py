"""map_server's config section."""

from __future__ import annotations

from dataclasses import dataclass

from common.config import require_positive


@dataclass(frozen=True)
class MapServerConfig:
    """These defaults are the only defaults; ``map`` is required."""

    # A scenario's known map is written as a map file by sim.scenario.save_known_map
    # (maps/paper_fusion.yaml is the demo's).
    map: str  # [-] the map file it serves (.yaml ROS, .map, .txt: as `zennav plan`), relative
    publish_period: float = 1.0  # [s] at most this often an updated grid
    mark_range: float = 5.0  # [m] only hits this near the robot mark cells
    republish_period: float = 5.0  # [s] the grid again even when unchanged
    pose_max_age: float = 0.5  # [s] a scan is used only with a pose this fresh
    scan_pose_gap: float = 0.25  # [s] widest gap between the poses a scan is placed between
    obstacles_max_age: float = 0.5  # [s] tracked movers older than this are not used

    def __post_init__(self) -> None:
        require_positive(
            self,
            "publish_period",
            "mark_range",
            "republish_period",
            "pose_max_age",
            "scan_pose_gap",
            "obstacles_max_age",
        )
