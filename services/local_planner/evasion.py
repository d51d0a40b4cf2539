"""Evasion: a way out, beyond the dynamic window, from a mover that every rollout of the window
meets (see :class:`Evasion`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from common.clearance import DistanceField, FloatGrid, lookup
from common.kinematics import RobotParams, RobotState, arc_pose, speed_toward, yaw_rate_toward
from common.messages import TrackedObstacle
from services.local_planner.config import DwaConfig
from services.local_planner.rollouts import (
    command_is_clear,
    movers_array,
    predict_movers,
    soft_radius,
)

FloatArray = npt.NDArray[np.float64]

RAMP = 0  # an evasion goal (v, w) reached at the acceleration limits
TURN_THEN_DRIVE = 1  # an evasion goal: face a heading on the spot, then drive at a speed
CRUISE_SHARES = (0.3, 0.6, 1.0)  # [-] of max_speed: the speeds it drives off at


@dataclass(frozen=True)
class Evasion:
    """A way out from a mover that every rollout of the dynamic window meets.

    The window's rollouts hold one (v, w) for the whole horizon, so from a standstill they
    reach only a few centimetres a second: a robot can see a mover coming and find nothing
    in the window that gets it out of the way, although it could drive off at full speed a
    second later. Evasion rolls out ramps instead: from the current velocity toward each
    target (v, w) of the whole velocity space, at the acceleration limits, step by step as
    the robot's kinematics do. The command now is the ramp's first step, which lies inside
    the dynamic window by construction.
    """

    v: float  # [m/s] the command now
    w: float  # [rad/s]
    goal: tuple[int, float, float]  # (RAMP, v [m/s], w [rad/s]) or (TURN_THEN_DRIVE,
    # heading [rad], speed [m/s])
    violation: float  # [m s] depth x time inside the robot's margin round the movers
    trajectory: FloatArray  # (steps, 2) the ramp's positions [m]


@numba.njit(cache=True, nogil=True, inline="always")
def _meeting(
    viol: float,
    deep: float,
    near: float,
    x: float,
    y: float,
    predicted: FloatArray,
    k: int,
    movers: FloatArray,
    hard_radius: float,
    comfort_distance: float,
    dt: float,
) -> tuple[float, float, float]:
    """``viol`` and ``deep`` [m s] with the pose (x, y) against every mover's predicted disc at
    step ``k``: time inside the comfort distance, and time overlapping; ``near`` [m], the
    smallest gap between the discs so far."""
    for j in range(movers.shape[0]):
        d = (
            math.sqrt((x - predicted[j, k, 0]) ** 2 + (y - predicted[j, k, 1]) ** 2)
            - movers[j, 4]
            - hard_radius
        )
        if d < comfort_distance:
            viol += (comfort_distance - d) * dt
        if d < 0.0:
            deep += -d * dt
        near = min(near, d)
    return viol, deep, near


@numba.njit(cache=True, nogil=True)
def _ramps(
    x0: float,
    y0: float,
    yaw0: float,
    v0: float,
    w0: float,
    goals: FloatArray,
    steps: int,
    dt: float,
    limits: FloatArray,
    radius: float,
    hard_radius: float,
    field: FloatGrid,
    fox: float,
    foy: float,
    fres: float,
    movers: FloatArray,
    predicted: FloatArray,
    comfort_distance: float,
    held_steps: int,
    tx: float,
    ty: float,
    traj: FloatArray,
    first: FloatArray,
    static_ok: npt.NDArray[np.bool_],
    violation: FloatArray,
    bare: FloatArray,
    heading: FloatArray,
    gap: FloatArray,
) -> None:
    v_min, v_max, w_max, acc, brake, w_acc, curvature, facing = (
        limits[0],
        limits[1],
        limits[2],
        limits[3],
        limits[4],
        limits[5],
        limits[6],  # a car's 1 / min_turn_radius [1/m]; 0: a unicycle, no bound
        limits[7],  # [rad] DwaConfig.evade_facing
    )
    radius, floor = soft_radius(field, fox, foy, fres, x0, y0, radius, hard_radius)
    for i in range(goals.shape[0]):
        x, y, yaw, v, w = x0, y0, yaw0, v0, w0
        ok = True
        viol = 0.0
        deep = 0.0
        near = np.inf
        driving = False
        for k in range(steps):
            if goals[i, 0] == RAMP:
                vg = goals[i, 1]
                wg = goals[i, 2]
            else:
                # Turn on the spot toward the heading, then drive along it; the yaw rate
                # follows the fastest profile that can still stop on the heading.
                err = math.atan2(math.sin(goals[i, 1] - yaw), math.cos(goals[i, 1] - yaw))
                wg = math.copysign(min(w_max, math.sqrt(2.0 * w_acc * abs(err))), err)
                driving = driving or (abs(err) < facing and abs(w) <= w_acc * dt)
                vg = goals[i, 2] if driving else 0.0
            v = speed_toward(v, vg, dt, v_min, v_max, acc, brake)
            w = yaw_rate_toward(w, wg, dt, w_max, w_acc)
            # limit_command's car bound, as |v| x 1 / r where it divides |v| by r (the same
            # floats only for r a power of two, so each keeps its own)
            if curvature > 0.0:
                b = min(abs(v) * curvature, w_max)
                w = min(max(w, -b), b)
            if k == 0:
                first[i, 0] = v
                first[i, 1] = w
            x, y, yaw = arc_pose(x, y, yaw, v, w, dt)
            traj[i, k, 0] = x
            traj[i, k, 1] = y
            cs = lookup(field, fox, foy, fres, x, y) - radius
            if cs <= 0.0 and cs < floor:
                ok = False
            viol, deep, near = _meeting(
                viol, deep, near, x, y, predicted, k, movers, hard_radius, comfort_distance, dt
            )
        # The end pose held, as dist_m holds it: a manoeuvre that stops where a mover is still
        # coming only puts the meeting off (backing slowly down a mover's lane to a dead end).
        for k in range(steps, steps + held_steps):
            viol, deep, near = _meeting(
                viol, deep, near, x, y, predicted, k, movers, hard_radius, comfort_distance, dt
            )
        bearing = math.atan2(ty - y, tx - x)
        err = math.atan2(math.sin(bearing - yaw), math.cos(bearing - yaw))
        static_ok[i] = ok
        violation[i] = viol
        bare[i] = deep
        heading[i] = math.pi - abs(err)
        gap[i] = near


def evade(
    state: RobotState,
    target: tuple[float, float],
    robot: RobotParams,
    cfg: DwaConfig,
    field: DistanceField,
    moving: list[TrackedObstacle],
    keep: tuple[int, float, float] | None = None,
) -> Evasion | None:
    """The ramp that keeps farthest out of the movers' predicted way without touching a static
    obstacle over the horizon: least predicted overlap first, then the widest smallest gap to
    a mover (within ``evade_berth_tolerance``; gaps beyond the comfort distance count alike),
    then least time inside the margin (within ``evade_violation_tolerance``), then the best
    heading toward ``target``. ``keep``, the manoeuvre followed the cycle before, goes on while
    it is still among the least overlapping and widest, and within ``evade_keep_tolerance`` of
    the least time inside the margin: re-deciding every cycle between near-equal ways out (turn
    west, turn south) spent the time a turn takes on turning back. None when every ramp meets
    a static obstacle (then braking is all that is left)."""
    vs = np.linspace(robot.min_speed, robot.max_speed, cfg.evade_v_samples)
    ws = np.linspace(-robot.max_yaw_rate, robot.max_yaw_rate, cfg.evade_w_samples)
    ramps = np.stack(np.meshgrid(vs, ws, indexing="ij"), axis=-1).reshape(-1, 2)
    # Arcs alone cannot leave a tight corner (slow and sharp, they circle on the spot), so
    # the robot may also turn to face a heading first and then drive off along it; a car
    # cannot turn on the spot, so it has the arcs alone.
    headings = np.linspace(-math.pi, math.pi, cfg.evade_headings, endpoint=False)
    cruise = robot.max_speed * np.array(CRUISE_SHARES)
    turns = np.stack(np.meshgrid(headings, cruise, indexing="ij"), axis=-1).reshape(-1, 2)
    if robot.is_car:
        turns = turns[:0]
    goals = np.concatenate(
        [
            np.column_stack([np.full(len(ramps), RAMP), ramps]),
            np.column_stack([np.full(len(turns), TURN_THEN_DRIVE), turns]),
        ]
    )
    n = goals.shape[0]
    steps = cfg.steps
    traj = np.empty((n, steps, 2))
    first = np.empty((n, 2))
    static_ok = np.empty(n, dtype=np.bool_)
    violation = np.empty(n)
    bare = np.empty(n)
    heading = np.empty(n)
    gap = np.empty(n)
    movers = movers_array(moving)
    held = cfg.held_steps
    comfort = cfg.safety_margin + cfg.comfort_distance  # [m] beyond the bare discs
    limits = np.array(
        [
            robot.min_speed,
            robot.max_speed,
            robot.max_yaw_rate,
            robot.max_accel,
            robot.max_brake,
            robot.max_yaw_accel,
            1.0 / robot.min_turn_radius if robot.is_car else 0.0,
            cfg.evade_facing,
        ]
    )
    _ramps(
        state.x,
        state.y,
        state.yaw,
        state.v,
        state.w,
        goals,
        steps,
        cfg.dt,
        limits,
        robot.radius + cfg.safety_margin,
        robot.radius,
        field.values,
        field.origin[0],
        field.origin[1],
        field.resolution,
        movers,
        predict_movers(movers, steps + held, cfg.dt, field),
        comfort,
        held,
        float(target[0]),
        float(target[1]),
        traj,
        first,
        static_ok,
        violation,
        bare,
        heading,
        gap,
    )
    # The first step must also pass the controller's last check (command_is_clear: could the
    # robot stop on this arc?), or the manoeuvre chosen would be vetoed and the robot brake in
    # the mover's way; the ramp's later steps may curve away, the check assumes they do not.
    for k in np.flatnonzero(static_ok):
        if not command_is_clear(state, float(first[k, 0]), float(first[k, 1]), robot, cfg, field):
            static_ok[k] = False
    if not static_ok.any():
        return None
    # Lexicographic, with a small tolerance so that near-ties go to the better heading.
    idx = np.flatnonzero(static_ok)
    idx = idx[bare[idx] <= bare[idx].min() + 1e-6]
    # Then the widest berth, up to the comfort distance (all beyond it are alike): the
    # prediction is a guess, and the least time inside the margin alone can choose a tight
    # loop round a mover that just turned back, with millimetres predicted to spare, over a
    # turn away with a berth.
    berth = np.minimum(gap[idx], comfort)
    idx = idx[berth >= berth.max() - cfg.evade_berth_tolerance]
    least = violation[idx].min()
    kept = [
        k
        for k in idx
        if keep is not None
        and violation[k] <= least + cfg.evade_keep_tolerance
        and (int(goals[k, 0]), float(goals[k, 1]), float(goals[k, 2])) == keep
    ]
    idx = idx[violation[idx] <= least + cfg.evade_violation_tolerance]
    i = int(kept[0]) if kept else int(idx[np.argmax(heading[idx])])
    return Evasion(
        float(first[i, 0]),
        float(first[i, 1]),
        (int(goals[i, 0]), float(goals[i, 1]), float(goals[i, 2])),
        float(violation[i]),
        traj[i],
    )
