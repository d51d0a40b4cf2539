"""The DWA's windows: V_m ∩ V_d (eq. 5-6) sampled as the candidates, and V_a (eq. 7), which of
their rollouts the robot could still stop short of a collision on (see dwa.py)."""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from common.kinematics import RobotParams, RobotState, speed_range
from services.local_planner.config import DwaConfig

FloatArray = npt.NDArray[np.float64]


def dynamic_window(
    state: RobotState, robot: RobotParams, cfg: DwaConfig, period: float | None = None
) -> tuple[float, float, float, float]:
    """V_m ∩ V_d (eq. 5-6) as (v_lo, v_hi, w_lo, w_hi), over ``period`` [s] (default: the
    control period, eq. 6's Δt)."""
    dt = cfg.control_period if period is None else period
    v_lo, v_hi = speed_range(state.v, dt, robot)
    w_lo = max(-robot.max_yaw_rate, state.w - robot.max_yaw_accel * dt)
    w_hi = min(robot.max_yaw_rate, state.w + robot.max_yaw_accel * dt)
    if w_lo > w_hi:
        w_lo = w_hi = min(max(state.w, -robot.max_yaw_rate), robot.max_yaw_rate)
    return v_lo, v_hi, w_lo, w_hi


def sample_window(
    state: RobotState, robot: RobotParams, cfg: DwaConfig, period: float | None = None
) -> FloatArray:
    """The (n, 2) grid of (v, w) over the dynamic window, ends included; w = 0 kept if inside.

    A car's window is not a rectangle: at each sampled v its yaw rates are the window's
    [w_lo, w_hi] clamped into |w| <= |v| / min_turn_radius (where common.kinematics'
    limit_command takes a command), so at v = 0 every candidate has w = 0; the grid keeps its
    shape (nv x nw rows) and such a row repeats one pair."""
    v_lo, v_hi, w_lo, w_hi = dynamic_window(state, robot, cfg, period)
    if robot.is_car:
        return _car_window_grid(
            v_lo,
            v_hi,
            cfg.v_samples,
            w_lo,
            w_hi,
            cfg.w_samples,
            1.0 / robot.min_turn_radius,
            robot.max_yaw_rate,
        )
    return _window_grid(v_lo, v_hi, cfg.v_samples, w_lo, w_hi, cfg.w_samples)


@numba.njit(cache=True, nogil=True, inline="always")
def _speeds(v_lo: float, v_hi: float, nv: int) -> FloatArray:
    vs = np.empty(nv)
    if nv > 1:
        for i in range(nv):
            vs[i] = v_lo + (v_hi - v_lo) * i / (nv - 1)
        vs[nv - 1] = v_hi
    else:
        vs[0] = v_hi
    return vs


@numba.njit(cache=True, nogil=True)
def _car_window_grid(
    v_lo: float,
    v_hi: float,
    nv: int,
    w_lo: float,
    w_hi: float,
    nw: int,
    curvature: float,
    max_yaw_rate: float,
) -> FloatArray:
    """_window_grid with each speed's yaw rates clamped into |w| <= min(|v| curvature,
    max_yaw_rate) (curvature [1/m] = 1 / min_turn_radius)."""
    vs = _speeds(v_lo, v_hi, nv)
    out = np.empty((nv * nw, 2))
    for i in range(nv):
        b = min(abs(vs[i]) * curvature, max_yaw_rate)
        lo = min(max(w_lo, -b), b)
        hi = min(max(w_hi, -b), b)
        row = _yaw_rates(lo, hi, nw)
        for j in range(nw):
            out[i * nw + j, 0] = vs[i]
            out[i * nw + j, 1] = row[j]
    return out


@numba.njit(cache=True, nogil=True)
def _window_grid(
    v_lo: float, v_hi: float, nv: int, w_lo: float, w_hi: float, nw: int
) -> FloatArray:
    # Compiled: numpy's linspace and meshgrid cost more than the rollouts' own bookkeeping.
    vs = _speeds(v_lo, v_hi, nv)
    ws = _yaw_rates(w_lo, w_hi, nw)
    out = np.empty((nv * nw, 2))
    for i in range(nv):
        for j in range(nw):
            out[i * nw + j, 0] = vs[i]
            out[i * nw + j, 1] = ws[j]
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _yaw_rates(w_lo: float, w_hi: float, nw: int) -> FloatArray:
    ws = np.empty(nw)
    if nw > 1:
        for j in range(nw):
            ws[j] = w_lo + (w_hi - w_lo) * j / (nw - 1)
        ws[nw - 1] = w_hi
    else:  # one yaw rate: straight ahead if the window allows it, else the nearest to it
        ws[0] = min(max(0.0, w_lo), w_hi)
    if w_lo <= 0.0 <= w_hi:
        nearest = 0
        for j in range(nw):
            if abs(ws[j]) < abs(ws[nearest]):
                nearest = j
        ws[nearest] = 0.0  # driving straight must be a candidate
    return ws


@numba.njit(cache=True, nogil=True)
def admit(
    cand: FloatArray,
    coll: FloatArray,
    hit: FloatArray,
    raw_moving: FloatArray,
    control_period: float,
    max_brake: float,
    max_yaw_accel: float,
) -> tuple[npt.NDArray[np.bool_], bool]:
    """Which candidates may be chosen, and whether a mover leaves none clear of it."""
    n = cand.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    for i in range(n):
        v = abs(cand[i, 0])
        # V_a (eq. 7): able to stop, in speed and in turn rate, before the first collision.
        # We take the distance left after one control period at (v, w), since the next
        # command can only start braking then: v <= sqrt(2 (dist - |v| Δt) v'_b).
        room = max(coll[i] - v * control_period, 0.0)
        ok[i] = v <= math.sqrt(2.0 * room * max_brake) and abs(cand[i, 1]) <= math.sqrt(
            2.0 * coll[i] * max_yaw_accel
        )
    # Braking does not help against an obstacle that moves into the robot, so a rollout that
    # meets a predicted mover is out; if every one does (the robot is already too near one),
    # keep those that get out of its way soonest: the least depth x time too near it.
    any_hit = False
    clear = False  # some admissible rollout meets no mover
    least = np.inf
    for i in range(n):
        meets = math.isfinite(hit[i])
        any_hit = any_hit or meets
        if ok[i]:
            if meets:
                least = min(least, raw_moving[i])
            else:
                clear = True
    threatened = any_hit and not clear
    any_ok = least < np.inf or clear
    for i in range(n):
        if not clear and any_ok:
            ok[i] = ok[i] and raw_moving[i] <= least + 1e-9
        else:
            ok[i] = ok[i] and not math.isfinite(hit[i])
    return ok, threatened
