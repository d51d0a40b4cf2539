"""Unicycle and car-like kinematics shared by the world sim and the local planner's rollouts.

``unicycle`` (differential drive, skid steer) turns on the spot; ``car`` (Ackermann steering)
cannot: its turning radius is at least ``min_turn_radius``, so |w| <= |v| / min_turn_radius,
and at v = 0 it has w = 0. The yaw rate then follows the speed (the steering angle, not the
yaw rate, is what the car holds), so :func:`limit_command` applies the curvature bound last.

Frames follow REP-103/105: positions in the ENU world frame [m], yaw counter-clockwise from +x
(east) [rad], body velocities in FLU (v forward [m/s], w counter-clockwise [rad/s]).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields
from typing import Literal

import numba

# unicycle: differential drive or skid steer (ArduPilot's skid steering), turns on the spot;
# car: Ackermann steering (ArduPilot's separate steering and throttle), |w| <= |v| / r
Kinematics = Literal["unicycle", "car"]


PROFILE_LIMIT = 1000.0  # [m, m/s, rad/s, ...] beyond it a ground robot's figure is a typo


@dataclass(frozen=True)
class RobotParams:
    """A robot's size, limits and kinematics. These defaults are the only defaults; each is
    at most PROFILE_LIMIT in its unit."""

    radius: float = 0.25  # [m] footprint disc
    max_speed: float = 1.0  # [m/s] forward
    min_speed: float = -0.2  # [m/s] slowest commanded speed; < 0 allows reversing (backing off)
    max_yaw_rate: float = 1.5  # [rad/s] |w| limit
    max_accel: float = 1.0  # [m/s^2] |dv/dt| limit, speeding up
    max_brake: float = 1.0  # [m/s^2] |dv/dt| limit, slowing down (the paper's v'_b)
    max_yaw_accel: float = 3.0  # [rad/s^2] |dw/dt| limit
    kinematics: Kinematics = "unicycle"  # [-] unicycle, or car (|w| <= |v|/r)
    min_turn_radius: float = 1.0  # [m] r: a car's tightest turn (unused by a unicycle)

    @property
    def is_car(self) -> bool:
        return self.kinematics == "car"

    def max_yaw_rate_at(self, v: float) -> float:
        """[rad/s] the largest |w| allowed at forward speed ``v`` [m/s]."""
        if self.is_car:
            return min(self.max_yaw_rate, abs(v) / self.min_turn_radius)
        return self.max_yaw_rate

    def __post_init__(self) -> None:
        for name in (
            "radius",
            "max_speed",
            "max_yaw_rate",
            "max_accel",
            "max_brake",
            "max_yaw_accel",
            "min_turn_radius",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"robot.{name} must be a positive number, got {value!r}")
            if value > PROFILE_LIMIT:
                raise ValueError(f"robot.{name} must be <= {PROFILE_LIMIT:g}, got {value!r}")
        if not (-PROFILE_LIMIT <= self.min_speed <= self.max_speed):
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


@dataclass(frozen=True)
class Response:
    """A vehicle's answer to a command: its speed follows the command of ``speed_delay`` ago
    with time constant ``speed_tau`` (first order), and its yaw rate likewise; all 0: at once,
    within the acceleration limits. `zennav experiment vehicle` measures them on a vehicle.
    These defaults are the only defaults."""

    speed_delay: float = 0.0  # [s] dead time
    speed_tau: float = 0.0  # [s] time constant
    yaw_delay: float = 0.0  # [s]
    yaw_tau: float = 0.0  # [s]

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"response.{f.name} must be >= 0 s, got {value!r}")

    @property
    def instant(self) -> bool:
        return not (self.speed_delay or self.speed_tau or self.yaw_delay or self.yaw_tau)


class Lag:
    """The (v, w) a vehicle with a :class:`Response` tries for now: it keeps the commands it
    was given for as long as its dead times."""

    def __init__(self, response: Response) -> None:
        self.response = response
        self._commands: deque[tuple[float, float, float]] = deque()  # (t [s], v, w)
        self._before = (0.0, 0.0, 0.0)  # in force before the kept ones: at first, rest

    def held(self) -> tuple[tuple[tuple[float, float, float], ...], tuple[float, float, float]]:
        """What it holds: the kept commands (t [s], v [m/s], w [rad/s]) and the one in force
        before them; :meth:`hold` puts them back (a world resumed from its checkpoint)."""
        return tuple(self._commands), self._before

    def hold(
        self,
        commands: tuple[tuple[float, float, float], ...],
        before: tuple[float, float, float],
    ) -> None:
        self._commands = deque(commands)
        self._before = before

    def answer(
        self, now: float, v_cmd: float, w_cmd: float, state: RobotState, dt: float
    ) -> tuple[float, float]:
        """The (v [m/s], w [rad/s]) to try over the step of ``dt`` [s] ending at ``now``."""
        r = self.response
        self._commands.append((now, v_cmd, w_cmd))
        keep = max(r.speed_delay, r.yaw_delay) + 2.0 * dt  # older ones live on in _before
        while self._commands and self._commands[0][0] < now - keep:
            self._before = self._commands.popleft()

        def as_of(delay: float, i: int) -> float:
            value = self._before[i]
            for cmd in self._commands:
                if cmd[0] > now - delay + 1e-9:
                    break
                value = cmd[i]
            return value

        v_want, w_want = as_of(r.speed_delay, 1), as_of(r.yaw_delay, 2)
        if r.speed_tau > 0.0:
            v_want = state.v + (v_want - state.v) * (1.0 - math.exp(-dt / r.speed_tau))
        if r.yaw_tau > 0.0:
            w_want = state.w + (w_want - state.w) * (1.0 - math.exp(-dt / r.yaw_tau))
        return v_want, w_want


def wrap_angle(a: float) -> float:
    """The same angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


# The motion model, compiled once and used both here and inside the DWA's compiled rollouts
# (services/local_planner): one model, whichever side steps it. Only +, -, *, /, abs, min,
# max and libm's sin and cos, so the compiled steps give the same floats as Python would.


@numba.njit(cache=True, nogil=True)
def arc_pose(
    x: float, y: float, yaw: float, v: float, w: float, t: float
) -> tuple[float, float, float]:
    """Exact pose after driving (v, w) for t seconds from (x, y, yaw): a circular arc or a line."""
    if abs(w) < 1e-9:
        return x + v * t * math.cos(yaw), y + v * t * math.sin(yaw), yaw
    r = v / w
    yaw1 = yaw + w * t
    return x + r * (math.sin(yaw1) - math.sin(yaw)), y - r * (math.cos(yaw1) - math.cos(yaw)), yaw1


@numba.njit(cache=True, nogil=True)
def toward(v: float, sign: float, dt: float, accel: float, brake: float) -> float:
    """The speed [m/s] reached from ``v`` after ``dt`` [s] pushing in direction ``sign`` (+1
    faster forward, -1 back): rising |v| at ``accel``, falling |v| at ``brake`` [m/s^2], and a
    change through zero brakes to rest first."""
    if v * sign >= 0:  # speeding up in that direction
        return v + sign * accel * dt
    t_stop = abs(v) / brake
    if t_stop >= dt:
        return v + sign * brake * dt
    return sign * accel * (dt - t_stop)


@numba.njit(cache=True, nogil=True)
def speed_bounds(
    v: float, dt: float, v_min: float, v_max: float, accel: float, brake: float
) -> tuple[float, float]:
    """:func:`speed_range` on plain numbers (limits in [m/s] and [m/s^2])."""
    lo = max(v_min, toward(v, -1.0, dt, accel, brake))
    hi = min(v_max, toward(v, 1.0, dt, accel, brake))
    if lo > hi:  # outside the limits already (e.g. they were lowered): slow as fast as allowed
        lo = hi = min(max(v, v_min), v_max)
    return lo, hi


@numba.njit(cache=True, nogil=True)
def speed_toward(
    v: float, goal: float, dt: float, v_min: float, v_max: float, accel: float, brake: float
) -> float:
    """The speed [m/s] reached from ``v`` after ``dt`` [s] toward ``goal`` under the limits."""
    lo, hi = speed_bounds(v, dt, v_min, v_max, accel, brake)
    return min(max(goal, lo), hi)


@numba.njit(cache=True, nogil=True)
def yaw_rate_toward(w: float, goal: float, dt: float, w_max: float, w_accel: float) -> float:
    """The yaw rate [rad/s] reached from ``w`` after ``dt`` [s] toward ``goal`` within
    |w| <= ``w_max`` [rad/s] at ``w_accel`` [rad/s^2] (a car's curvature bound comes after)."""
    target = min(max(goal, -w_max), w_max)
    dw_max = w_accel * dt
    return w + min(max(target - w, -dw_max), dw_max)


def speed_range(v: float, dt: float, params: RobotParams) -> tuple[float, float]:
    """The forward speeds [m/s] reachable from v within dt: falling |v| is braking (max_brake),
    rising |v| is accelerating (max_accel), and a change through zero brakes to rest first."""
    p = params
    lo, hi = speed_bounds(float(v), float(dt), p.min_speed, p.max_speed, p.max_accel, p.max_brake)
    return lo, hi


def limit_command(
    state: RobotState, v_cmd: float, w_cmd: float, dt: float, params: RobotParams
) -> tuple[float, float]:
    """The velocity the robot reaches in dt toward (v_cmd, w_cmd) under its limits."""
    p = params
    v = speed_toward(
        float(state.v), float(v_cmd), float(dt), p.min_speed, p.max_speed, p.max_accel, p.max_brake
    )
    w = yaw_rate_toward(float(state.w), float(w_cmd), float(dt), p.max_yaw_rate, p.max_yaw_accel)
    if p.is_car:
        bound = p.max_yaw_rate_at(v)
        w = min(max(w, -bound), bound)
    return v, w


def step(
    state: RobotState, v_cmd: float, w_cmd: float, dt: float, params: RobotParams
) -> RobotState:
    """Advance one fixed step: the velocity changes at the step's start (within limits), then
    the robot drives that (v, w) exactly along its arc for dt."""
    v, w = limit_command(state, v_cmd, w_cmd, dt, params)
    x, y, yaw = arc_pose(state.x, state.y, state.yaw, v, w, dt)
    return RobotState(x, y, wrap_angle(yaw), v, w)
