"""NED <-> ENU as MAVROS converts them, and the local frame placed on the map.

ArduPilot's LOCAL_POSITION_NED is x north, y east [m] from the EKF origin; ATTITUDE.yaw is
clockwise from north [rad] and yawspeed clockwise-positive [rad/s]. The stack's frames are
ENU/FLU (REP-103): x east, y north, yaw counter-clockwise from east. MAVROS's conversion is
x_enu = y_ned, y_enu = x_ned, yaw_enu = pi/2 - yaw_ned, w_enu = -yawspeed_ned.

The local ENU frame sits on the map at ``origin`` [m], its east axis at ``heading`` [rad]
(counter-clockwise) from the map's x axis: map = origin + R(heading) * enu.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from common.kinematics import wrap_angle


def ned_to_enu(x_ned: float, y_ned: float, yaw_ned: float) -> tuple[float, float, float]:
    """(x east [m], y north [m], yaw CCW from east [rad]) of a NED position and yaw."""
    return y_ned, x_ned, wrap_angle(math.pi / 2 - yaw_ned)


def enu_to_ned(x_enu: float, y_enu: float, yaw_enu: float) -> tuple[float, float, float]:
    """The inverse of :func:`ned_to_enu`: (x north, y east [m], yaw CW from north [rad])."""
    return y_enu, x_enu, wrap_angle(math.pi / 2 - yaw_enu)


def yaw_rate_enu(yawspeed_ned: float) -> float:
    """[rad/s] CCW yaw rate of a MAVLink (clockwise-positive) yaw rate."""
    return -yawspeed_ned


def body_forward_speed(vx_ned: float, vy_ned: float, yaw_ned: float) -> float:
    """[m/s] the velocity's component along the vehicle's heading (FLU forward)."""
    return vx_ned * math.cos(yaw_ned) + vy_ned * math.sin(yaw_ned)


@dataclass(frozen=True)
class MapPlacement:
    """Where the vehicle's local ENU frame sits on the map."""

    origin: tuple[float, float] = (0.0, 0.0)  # [m] map position of the EKF origin
    heading: float = 0.0  # [rad] map yaw of the local frame's east axis, CCW

    def to_map(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """The map pose of a local ENU pose ([m], [m], [rad])."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        return (
            self.origin[0] + c * x - s * y,
            self.origin[1] + s * x + c * y,
            wrap_angle(yaw + self.heading),
        )

    def from_map(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """The local ENU pose of a map pose (the inverse of :meth:`to_map`)."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        dx, dy = x - self.origin[0], y - self.origin[1]
        return c * dx + s * dy, -s * dx + c * dy, wrap_angle(yaw - self.heading)
