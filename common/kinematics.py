"""Unicycle kinematics shared by the world sim and the local planner's rollouts.

Frames follow REP-103/105: positions in the ENU world frame [m], yaw counter-clockwise from +x
(east) [rad], body velocities in FLU (v forward [m/s], w counter-clockwise [rad/s]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class RobotParams:
    """A differential-drive robot's size and limits. These defaults are the only defaults."""

    radius: float = 0.25  # [m] footprint disc
    max_speed: float = 1.0  # [m/s] forward
    min_speed: float = 0.0  # [m/s] slowest commanded speed; < 0 allows reversing
    max_yaw_rate: float = 1.5  # [rad/s] |w| limit
    max_accel: float = 1.0  # [m/s^2] |dv/dt| limit, speeding up
    max_brake: float = 1.0  # [m/s^2] |dv/dt| limit, slowing down (the paper's v'_b)
    max_yaw_accel: float = 3.0  # [rad/s^2] |dw/dt| limit

    def __post_init__(self) -> None:
        for name in (
            "radius",
            "max_speed",
            "max_yaw_rate",
            "max_accel",
            "max_brake",
            "max_yaw_accel",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"robot.{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.min_speed) and self.min_speed <= self.max_speed):
            raise ValueError(
                f"robot.min_speed must be <= max_speed ({self.max_speed}), got {self.min_speed!r}"
            )


@dataclass(frozen=True)
class RobotState:
    """Pose in the world and body velocity."""

    x: float = 0.0  # [m] ENU
    y: float = 0.0  # [m] ENU
    yaw: float = 0.0  # [rad] CCW from east, wrapped to (-pi, pi]
    v: float = 0.0  # [m/s] forward
    w: float = 0.0  # [rad/s] CCW


def wrap_angle(a: float) -> float:
    """The same angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def arc_pose(
    x: float, y: float, yaw: float, v: float, w: float, t: float
) -> tuple[float, float, float]:
    """Exact pose after driving (v, w) for t seconds from (x, y, yaw): a circular arc or a line."""
    if abs(w) < 1e-9:
        return x + v * t * math.cos(yaw), y + v * t * math.sin(yaw), yaw
    r = v / w
    yaw1 = yaw + w * t
    return x + r * (math.sin(yaw1) - math.sin(yaw)), y - r * (math.cos(yaw1) - math.cos(yaw)), yaw1


def limit_command(
    state: RobotState, v_cmd: float, w_cmd: float, dt: float, params: RobotParams
) -> tuple[float, float]:
    """The velocity the robot reaches in dt toward (v_cmd, w_cmd) under its limits."""
    v_target = min(max(v_cmd, params.min_speed), params.max_speed)
    w_target = min(max(w_cmd, -params.max_yaw_rate), params.max_yaw_rate)
    # Braking is a fall in |v|; anything else is accelerating.
    slowing = abs(v_target) < abs(state.v) and v_target * state.v >= 0.0
    dv_max = (params.max_brake if slowing else params.max_accel) * dt
    v = state.v + min(max(v_target - state.v, -dv_max), dv_max)
    dw_max = params.max_yaw_accel * dt
    w = state.w + min(max(w_target - state.w, -dw_max), dw_max)
    return v, w


def step(
    state: RobotState, v_cmd: float, w_cmd: float, dt: float, params: RobotParams
) -> RobotState:
    """Advance one fixed step: the velocity changes at the step's start (within limits), then
    the robot drives that (v, w) exactly along its arc for dt."""
    v, w = limit_command(state, v_cmd, w_cmd, dt, params)
    x, y, yaw = arc_pose(state.x, state.y, state.yaw, v, w, dt)
    return RobotState(x, y, wrap_angle(yaw), v, w)
