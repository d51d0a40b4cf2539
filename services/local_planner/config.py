"""local_planner's config section: the DWA's and the controller's, plus the node's. Every
threshold the local planner uses is here, with its unit; these defaults are the only defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from common.config import require_positive


class Evaluation(StrEnum):
    TRADITIONAL = "traditional"  # eq. 9: heading to the final goal, no moving-obstacle term
    IMPROVED = "improved"  # eq. 10: heading to the key point, plus dist_m


@dataclass(frozen=True)
class DwaConfig:
    """The local planner's parameters. These defaults are the only defaults."""

    v_samples: int = 21  # [-] linear speeds sampled across the window
    w_samples: int = 21  # [-] yaw rates sampled across the window
    horizon: float = 3.0  # [s] rollout length
    dt: float = 0.1  # [s] rollout step
    control_period: float = 0.1  # [s] the dynamic window's Δt of eq. 6
    heading_weight: float = 0.05  # [-] α
    velocity_weight: float = 0.1  # [-] β
    clearance_weight: float = 0.2  # [-] γ
    moving_weight: float = 0.4  # [-] ε (improved only)
    target_radius: float = 0.3  # [m] a rollout passing this near the target has reached it
    reach: float = 0.6  # [m] clearances beyond this score the same
    safety_margin: float = 0.05  # [m] added to the robot's radius in rollouts
    # dist is divided by its sum over the candidates, but never by less than their number x
    # this: where every candidate is tight, a few centimetres between them must not outweigh
    # moving at all (0: the plain sum, under which a robot stood at a pallet corner for good).
    clearance_scale: float = 0.1  # [m] floor of dist's mean in its normalisation
    # A rollout that comes nearer a mover is out while another is not (their future is a guess,
    # and people expect space); given up only when every rollout does (a passage too narrow:
    # evasion then keeps farthest out of the movers' way).
    comfort_distance: float = 0.5  # [m] kept from movers beyond the safety margin, given room
    moving_lookahead: float = 3.0  # [s] dist_m also holds the rollout's end pose this long
    evade_v_samples: int = 9  # [-] target speeds over the whole speed range, for evasion
    evade_w_samples: int = 13  # [-] target yaw rates over the whole yaw-rate range
    evade_headings: int = 16  # [-] headings to turn to on the spot and drive off along
    evade_facing: float = 0.1  # [rad] an evasion drives off once within this of its heading
    # Evasions are ranked by their predicted overlap with the movers, then their smallest gap
    # to one, then their time inside the margin; the manoeuvre under way goes on while it is
    # within evade_keep_tolerance of the least time inside the margin.
    evade_berth_tolerance: float = 0.05  # [m] smallest gaps this close rank as a tie
    evade_violation_tolerance: float = 0.01  # [m s] times inside the margin this close tie
    evade_keep_tolerance: float = 0.05  # [m s] the manoeuvre under way is kept within this
    # The vehicle's answer to a command, as rollouts model it: speed and yaw rate close on
    # the command with these time constants from the measured velocity (0: at once, the
    # paper's exact arcs). `zennav experiment vehicle` measures them; its dead time is
    # local_planner.latency.
    speed_tau: float = 0.0  # [s]
    yaw_tau: float = 0.0  # [s]

    def __post_init__(self) -> None:
        for name in (
            "v_samples",
            "w_samples",
            "evade_v_samples",
            "evade_w_samples",
            "evade_headings",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"dwa.{name} must be at least 1, got {getattr(self, name)!r}")
        for name in ("horizon", "dt", "control_period", "reach"):
            if not getattr(self, name) > 0:
                raise ValueError(f"dwa.{name} must be positive, got {getattr(self, name)!r}")
        for name in ("speed_tau", "yaw_tau"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"dwa.{name} must be >= 0 s, got {value!r}")
        for name in (
            "evade_facing",
            "evade_berth_tolerance",
            "evade_violation_tolerance",
            "evade_keep_tolerance",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"dwa.{name} must be >= 0, got {value!r}")
        if not self.moving_lookahead >= 0:
            raise ValueError(f"dwa.moving_lookahead must be >= 0, got {self.moving_lookahead!r}")
        if not (math.isfinite(self.clearance_scale) and self.clearance_scale >= 0):
            raise ValueError(f"dwa.clearance_scale must be >= 0 m, got {self.clearance_scale!r}")
        if self.dt > self.horizon:
            raise ValueError("dwa.dt must not exceed dwa.horizon")

    @property
    def steps(self) -> int:
        return max(1, round(self.horizon / self.dt))

    def decays(self) -> tuple[float, float]:
        """Per rollout step, the share of the gap to the command left in speed and yaw rate."""

        def decay(tau: float) -> float:
            return math.exp(-self.dt / tau) if tau > 0 else 0.0

        return decay(self.speed_tau), decay(self.yaw_tau)

    @property
    def held_steps(self) -> int:
        """Steps past the horizon for which dist_m holds the end pose."""
        return round(self.moving_lookahead / self.dt)


@dataclass(frozen=True)
class ControllerConfig:
    """Turning on the spot, stuck detection and recovery. These defaults are the only defaults."""

    rotate_above: float = 1.2  # [rad] bearing error to the target above which the robot first
    # turns on the spot (as Nav2's rotation shim does) instead of looping round at speed ...
    rotate_below: float = 0.3  # [rad] ... until the error is this small (hysteresis)

    stuck_time: float = 4.0  # [s] window over which progress is judged
    min_progress: float = 0.3  # [m] the target must come this much closer per window
    rotate_time: float = 1.5  # [s] one in-place rotation
    rotate_rate: float = 1.0  # [rad/s] its yaw rate
    max_recoveries: int = 3  # [-] in a row without progress, then STUCK
    reverse_speed: float = 0.2  # [m/s] a car's recovery: backing along its tightest arc
    evade_hold: float = 1.0  # [s] an evasion goes on this long after the last threatened cycle
    at_rest: float = 0.05  # [m/s] slower counts as stopped: a turn on the spot or recovery starts
    # A mover predicted, at constant velocity, to come within threat_distance of the robot's
    # disc within threat_horizon leaves no time to turn on the spot blind: no turning to face
    # the target, and a recovery under way ends.
    threat_horizon: float = 2.0  # [s] how far ahead a mover's threat is predicted
    threat_step: float = 0.1  # [s] the prediction's step
    threat_distance: float = 1.0  # [m] a mover this near the robot's disc threatens it

    @property
    def threat_steps(self) -> int:
        """[-] the steps of threat_step over threat_horizon (the horizon's end included)."""
        return round(self.threat_horizon / self.threat_step)

    def __post_init__(self) -> None:
        for name in ("at_rest", "threat_horizon", "threat_distance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"controller.{name} must be >= 0, got {value!r}")
        if not (math.isfinite(self.threat_step) and self.threat_step > 0):
            raise ValueError(f"threat_step must be > 0 s, got {self.threat_step!r}")
        if not (math.isfinite(self.reverse_speed) and self.reverse_speed > 0):
            raise ValueError(f"reverse_speed must be > 0 m/s, got {self.reverse_speed!r}")
        if not (math.isfinite(self.evade_hold) and self.evade_hold >= 0):
            raise ValueError(f"evade_hold must be >= 0 s, got {self.evade_hold!r}")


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
    # It comes with every pose (the sim's step, a vehicle's telemetry), maybe from another
    # host: older means that link is down, and the robot must stop within 0.5 s of it.
    keypoint_max_age: float = 0.3  # [s] an older key point stops the robot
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
