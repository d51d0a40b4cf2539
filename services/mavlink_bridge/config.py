"""mavlink_bridge's config section."""

from __future__ import annotations

import math
from dataclasses import dataclass

from common.config import require_positive
from services.mavlink_bridge.core import BridgeSettings
from services.mavlink_bridge.frames import MapPlacement
from services.mavlink_bridge.link import check_connection


@dataclass(frozen=True)
class MavlinkBridgeConfig:
    """These defaults are the only defaults."""

    connection: str = "tcp:127.0.0.1:5760"  # [-] tcp:, udpin:, udpout:HOST:PORT or a serial device
    baud: int = 115200  # [bit/s] serial devices only
    source_system: int = 1  # [-] the bridge's MAVLink system id
    source_component: int = 191  # [-] MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: int = 1  # [-] the vehicle's system id
    target_component: int = 1  # [-] the autopilot's component id
    command_rate: float = 10.0  # [Hz] SET_POSITION_TARGET_LOCAL_NED, the newest command repeated
    command_timeout: float = 0.5  # [s] no fresh cmd_vel this long (bridge's clock): send zero
    telemetry_rate: float = 20.0  # [Hz] LOCAL_POSITION_NED and ATTITUDE asked of the vehicle
    status_rate: float = 2.0  # [Hz] GLOBAL_POSITION_INT, SYS_STATUS, GPS_RAW_INT asked
    heartbeat_rate: float = 10.0  # [Hz] vehicle HEARTBEAT asked for: mode changes seen sooner
    heartbeat_timeout: float = 3.0  # [s] no vehicle heartbeat this long: the link is down
    reconnect_period: float = 1.0  # [s] between attempts to open the link
    request_period: float = 2.0  # [s] between repeats of an unanswered request
    mode_period: float = 1.0  # [s] between GUIDED requests until the vehicle is in GUIDED
    set_guided: bool = True  # [-] ask for GUIDED (Rover mode 15) until the vehicle is in it
    arm: bool = False  # [-] arm the vehicle (retried with back-off while refused)
    resume_after_pilot: bool = False  # [-] the pilot gave GUIDED back: take the vehicle again
    arm_retry_first: float = 1.0  # [s] first wait after a refused arming, doubled each time
    arm_retry_max: float = 2.0  # [s] longest wait between arming attempts (a SITL arms ~40 s
    # after boot: a longer wait only delays the first motion)
    ekf_origin: tuple[float, float, float] | None = None  # [deg, deg, m] origin to set without GPS
    map_origin: tuple[float, float] = (0.0, 0.0)  # [m] map (ENU) position of the EKF origin
    map_heading: float = 0.0  # [rad] map yaw of the local frame's east axis, CCW
    ignored_after: float = 2.0  # [s] moving commanded, position still: ignored
    moving_speed: float = 0.05  # [m/s] a command at least this fast counts as commanding motion
    moved_distance: float = 0.02  # [m] a LOCAL_POSITION change of at least this counts as moving
    status_period: float = 0.5  # [s] between VehicleStatus messages
    signing_key: str | None = None  # [-] MAVLink 2 signing key file, or null (zennav vehicle sign)

    def __post_init__(self) -> None:
        check_connection(self.connection)
        require_positive(
            self,
            "baud",
            "command_rate",
            "command_timeout",
            "telemetry_rate",
            "status_rate",
            "heartbeat_rate",
            "heartbeat_timeout",
            "reconnect_period",
            "request_period",
            "mode_period",
            "arm_retry_first",
            "arm_retry_max",
            "ignored_after",
            "moving_speed",
            "moved_distance",
            "status_period",
        )
        if self.command_rate < 5.0:
            raise ValueError(f"command_rate must be >= 5 Hz, got {self.command_rate}")
        for name in ("source_system", "target_system"):
            if not 1 <= getattr(self, name) <= 255:
                raise ValueError(f"{name} must be 1..255, got {getattr(self, name)}")
        for name in ("source_component", "target_component"):
            if not 0 <= getattr(self, name) <= 255:
                raise ValueError(f"{name} must be 0..255, got {getattr(self, name)}")
        values = [*self.map_origin, self.map_heading, *(self.ekf_origin or ())]
        if not all(math.isfinite(v) for v in values):
            raise ValueError("map_origin, map_heading and ekf_origin must be finite")

    def settings(self) -> BridgeSettings:
        """The core's part."""
        return BridgeSettings(
            command_rate=self.command_rate,
            command_timeout=self.command_timeout,
            telemetry_rate=self.telemetry_rate,
            status_rate=self.status_rate,
            heartbeat_rate=self.heartbeat_rate,
            heartbeat_timeout=self.heartbeat_timeout,
            request_period=self.request_period,
            mode_period=self.mode_period,
            set_guided=self.set_guided,
            arm=self.arm,
            resume_after_pilot=self.resume_after_pilot,
            arm_retry_first=self.arm_retry_first,
            arm_retry_max=self.arm_retry_max,
            ekf_origin=self.ekf_origin,
            placement=MapPlacement(self.map_origin, self.map_heading),
            ignored_after=self.ignored_after,
            moving_speed=self.moving_speed,
            moved_distance=self.moved_distance,
            signing=self.signing_key is not None,
        )
