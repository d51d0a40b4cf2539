"""local_planner's config section: the DWA's and the controller's, plus the node's."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from common.config import require_positive
from services.local_planner.controller import ControllerConfig
from services.local_planner.dwa import DwaConfig, Evaluation


@dataclass(frozen=True)
class LocalPlannerConfig:
    """These defaults are the only defaults."""

    mode: Evaluation = Evaluation.IMPROVED  # [-] improved (eq. 10) or traditional (eq. 9)
    dwa: DwaConfig = field(default_factory=DwaConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    request_period: float = 0.2  # [s] between replan requests while stuck
    candidates_period: float = 0.5  # [s] between rollout sets published for viewers
    pose_max_age: float = 0.25  # [s] an older pose stops the robot
    scan_max_age: float = 0.5  # [s] an older scan stops the robot
    keypoint_max_age: float = 1.0  # [s] an older key point stops the robot
    obstacles_max_age: float = 0.5  # [s] tracked movers older than this are not used
    odom_max_age: float = 0.5  # [s] older odometry: the last command stands in for it
    scan_pose_gap: float = 0.25  # [s] widest gap between the poses a scan is placed between
    use_scan: bool = True  # [-] false: no range sensor; avoid the map server's map alone
    latency: float = 0.0  # [s] the vehicle's dead time: each cycle plans from the pose it will
    # have by then at its measured velocity (0: from the pose as heard)
    # 0: the DWA heads for the current key point (the paper's). > 0: for the point this far
    # along the newest path ahead of the robot (carrot.py): a car's, at least two turning
    # radii, so the point is never inside its turning circles.
    lookahead: float = 0.0  # [m]

    def __post_init__(self) -> None:
        if not (self.request_period >= 0 and self.candidates_period > 0):
            raise ValueError("request_period must be >= 0 and candidates_period > 0")
        require_positive(
            self,
            "pose_max_age",
            "scan_max_age",
            "keypoint_max_age",
            "obstacles_max_age",
            "odom_max_age",
            "scan_pose_gap",
        )
        if not (math.isfinite(self.lookahead) and self.lookahead >= 0):
            raise ValueError(f"lookahead must be >= 0 m, got {self.lookahead!r}")
        if not (0.0 <= self.latency <= 1.0):
            raise ValueError(f"latency must be 0..1 s, got {self.latency!r}")
