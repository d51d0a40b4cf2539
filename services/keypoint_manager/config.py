"""keypoint_manager's config section: the manager's own parameters plus the node's."""

from __future__ import annotations

from dataclasses import dataclass

from common.config import require_positive
from services.keypoint_manager.manager import KeypointConfig


@dataclass(frozen=True)
class KeypointManagerConfig(KeypointConfig):
    """These defaults are the only defaults (KeypointConfig's fields come first)."""

    request_period: float = 0.2  # [s] between replan requests while blocked
    path_wait: float = 2.0  # [s] an open goal without a path this long asks for one again
    pose_max_age: float = 0.5  # [s] the robot's pose older than this is not used
    scan_pose_gap: float = 0.25  # [s] widest gap between the poses a scan is placed between
    obstacles_max_age: float = 0.5  # [s] tracked movers older than this are not used
    status_period: float = 1.0  # [s] the goal status again, unchanged
    vehicle_wait: float = 0.0  # [s] an open goal whose vehicle cannot drive this long (the
    # bridge's VehicleStatus: not GUIDED and armed, rebooting, the pilot's) is aborted with
    # the bridge's reason; 0: it waits. Without a bridge nothing is aborted.

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.vehicle_wait >= 0:
            raise ValueError(f"vehicle_wait must be >= 0 s, got {self.vehicle_wait!r}")
        if not self.request_period >= 0:
            raise ValueError(f"request_period must be >= 0, got {self.request_period!r}")
        require_positive(
            self,
            "pose_max_age",
            "scan_pose_gap",
            "obstacles_max_age",
            "status_period",
            "path_wait",
        )
