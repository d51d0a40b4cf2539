"""The DWA's rollouts: each candidate (v, w) driven over the horizon against the static field
and the movers' predicted motion (the terms and the distances V_a needs), and the same arc
check for a single manoeuvre (:func:`arc_is_clear`, :func:`command_is_clear`)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
import numpy.typing as npt

from common.clearance import DistanceField, FloatGrid, lookup
from common.kinematics import RobotParams, RobotState
from common.messages import TrackedObstacle
from services.local_planner.config import DwaConfig

FloatArray = npt.NDArray[np.float64]


def predict_movers(
    movers: FloatArray, steps: int, dt: float, field: DistanceField | None = None
) -> FloatArray:
    """Where each mover (rows of x, y, vx, vy, radius) will be after each rollout step, at
    constant velocity (the paper's prediction): (m, steps, 2) [m].

    With ``field``, a mover stops where its disc would run into a static obstacle of the
    field (see :func:`_stop_at_walls`): a person or robot does not walk through a wall, and
    a prediction that does sweeps ground beyond it, often a narrow passage the robot needs,
    that the mover cannot reach (lanes end at walls, and movers turn back there)."""
    out = np.empty((movers.shape[0], steps, 2))
    _predict(movers, steps, dt, out)
    if field is not None:
        _stop_at_walls(
            movers, field.values, field.origin[0], field.origin[1], field.resolution, out
        )
    return out


@numba.njit(cache=True, nogil=True)
def _predict(movers: FloatArray, steps: int, dt: float, out: FloatArray) -> None:
    for j in range(movers.shape[0]):
        for k in range(steps):
            t = dt * (k + 1)
            out[j, k, 0] = movers[j, 0] + movers[j, 2] * t
            out[j, k, 1] = movers[j, 1] + movers[j, 3] * t


@numba.njit(cache=True, nogil=True, inline="always")
def _open_lookup(
    field: FloatGrid, fox: float, foy: float, fres: float, x: float, y: float
) -> float:
    """The field at a point, but unbounded outside the window (the window's edge is no wall)."""
    r = math.floor((y - foy) / fres)
    c = math.floor((x - fox) / fres)
    if r < 0 or c < 0 or r >= field.shape[0] or c >= field.shape[1]:
        return np.inf
    return float(field[r, c])


@numba.njit(cache=True, nogil=True)
def _stop_at_walls(
    movers: FloatArray, field: FloatGrid, fox: float, foy: float, fres: float, out: FloatArray
) -> None:
    """Hold each predicted mover where its disc would next run into a static obstacle.

    Contact is the centre's clearance falling below the mover's radius, less two field cells
    of slack (the field is a lower bound, off by up to sqrt(2) cells, and lanes graze walls);
    a mover already nearer than its radius (tracked in or by a wall) may not come closer than
    it is. The slack errs toward the plain constant-velocity prediction."""
    slack = 2.0 * fres
    for j in range(movers.shape[0]):
        f0 = _open_lookup(field, fox, foy, fres, movers[j, 0], movers[j, 1])
        limit = min(movers[j, 4], f0) - slack
        px = movers[j, 0]
        py = movers[j, 1]
        stopped = False
        for k in range(out.shape[1]):
            if not stopped:
                if _open_lookup(field, fox, foy, fres, out[j, k, 0], out[j, k, 1]) < limit:
                    stopped = True
                else:
                    px = out[j, k, 0]
                    py = out[j, k, 1]
            if stopped:
                out[j, k, 0] = px
                out[j, k, 1] = py


@numba.njit(cache=True, nogil=True, inline="always")
def soft_radius(
    field: FloatGrid,
    fox: float,
    foy: float,
    fres: float,
    x0: float,
    y0: float,
    radius: float,
    hard_radius: float,
) -> tuple[float, float]:
    """The radius to plan with from (x0, y0) and the clearance below which a pose collides.

    The safety margin is soft: a robot inside it or within one margin of it (a late-seen
    obstacle, a swerve round a mover, a gap that leaves no more) plans against its bare radius,
    so it can always move out again and through; the field is a lower bound, so that still
    never lets it touch. Why the band: with the switch exactly at the margin, a robot standing
    just outside it in a 0.75 m gap finds every way on "colliding" with the margin, and V_a lets
    it creep at 1 cm/s. Only a start pose inside even the bare radius falls back to "no pose
    closer than now"."""
    f0 = lookup(field, fox, foy, fres, x0, y0)
    if f0 - radius < radius - hard_radius:  # within one margin of the margin
        radius = hard_radius
    return radius, min(f0 - radius, 0.0)


def movers_array(moving: list[TrackedObstacle]) -> FloatArray:
    """(m, 5) rows of x, y, vx, vy, radius, as the kernels take them."""
    out = np.array([[o.x, o.y, o.vx, o.vy, o.radius] for o in moving], dtype=np.float64)
    return out.reshape(-1, 5)


@numba.njit(cache=True, nogil=True)
def roll_out(
    x0: float,
    y0: float,
    yaw0: float,
    cand: FloatArray,
    steps: int,
    dt: float,
    radius: float,
    field: FloatGrid,
    fox: float,
    foy: float,
    fres: float,
    movers: FloatArray,
    predicted: FloatArray,
    tx: float,
    ty: float,
    target_radius: float,
    reach: float,
    traj: FloatArray,
    terms: FloatArray,
    coll_dist: FloatArray,
    hit_time: FloatArray,
    comfort_distance: float,
    raw_moving: FloatArray,
    hard_radius: float,
    held_steps: int,
    v0: float,
    w0: float,
    speed_decay: float,
    yaw_decay: float,
    curvature: float,
) -> None:
    """Roll each candidate out. With decays 0 the robot takes the command at once, an exact
    arc; otherwise (a lagging vehicle) its speed and yaw rate start at (v0, w0) and close on
    the command by the factor 1 - decay each step, a first-order answer, the yaw rate held
    within |v| ``curvature`` (a car's steering; inf for a unicycle)."""
    n = cand.shape[0]
    m = movers.shape[0]
    radius, floor = soft_radius(field, fox, foy, fres, x0, y0, radius, hard_radius)
    lagging = speed_decay > 0.0 or yaw_decay > 0.0
    for i in range(n):
        v = cand[i, 0]
        w = cand[i, 1]
        c = math.cos(yaw0)
        s = math.sin(yaw0)
        cw = math.cos(w * dt)
        sw = math.sin(w * dt)
        straight = abs(w) < 1e-9
        r = v / w if not straight else 0.0
        # (vk, wk): what the robot does this step; the command itself unless it lags
        vk, wk = (v0, w0) if lagging else (v, w)
        travelled = 0.0  # [m] arc length before the current step
        x = x0
        y = y0
        min_static = reach
        min_moving = reach
        collided_at = -1
        moving_at = -1
        reached = False
        violation = 0.0  # [m s / dt] how deep and how long the rollout stays too near a mover
        for k in range(steps):
            if lagging:
                vk = v + (vk - v) * speed_decay
                wk = w + (wk - w) * yaw_decay
                bound = abs(vk) * curvature
                wk = min(max(wk, -bound), bound)
                if collided_at < 0:
                    travelled += abs(vk) * dt
                cw = math.cos(wk * dt)
                sw = math.sin(wk * dt)
                straight = abs(wk) < 1e-9
                r = vk / wk if not straight else 0.0
            # common.kinematics.arc_pose's arc, stepped by rotating the heading vector (no trig
            # in the loop unless the yaw rate changes from step to step; other floats than
            # arc_pose's, so the two stay apart).
            if straight:
                x += vk * dt * c
                y += vk * dt * s
            else:
                c1 = c * cw - s * sw
                s1 = s * cw + c * sw
                x += r * (s1 - s)
                y -= r * (c1 - c)
                c = c1
                s = s1
            traj[i, k, 0] = x
            traj[i, k, 1] = y
            if collided_at >= 0:
                continue
            if (x - tx) ** 2 + (y - ty) ** 2 <= target_radius * target_radius:
                reached = True
            cs = lookup(field, fox, foy, fres, x, y) - radius
            if cs < min_static:
                min_static = cs
            closest = reach
            for j in range(m):
                ox = predicted[j, k, 0]
                oy = predicted[j, k, 1]
                gap = math.sqrt((x - ox) ** 2 + (y - oy) ** 2)
                cm = gap - movers[j, 4] - radius - comfort_distance
                if cm < closest:
                    closest = cm
            if closest < min_moving:
                min_moving = closest
            if closest < 0.0:
                violation += -closest
            if min_moving <= 0.0 and moving_at < 0:
                moving_at = k
            if cs <= 0.0 and cs < floor:
                collided_at = k
                travelled -= abs(vk) * dt  # the arc before this pose, as for an exact arc
        # The end pose held: a robot that stops where the rollout ends must not be in a
        # mover's way then either.
        for j in range(m):
            # The held samples lie on one segment; a mover whose segment stays beyond reach
            # of the end pose changes nothing (most do), so skip it. Same result, less work.
            ex = predicted[j, steps - 1, 0]
            ey = predicted[j, steps - 1, 1]
            sx = predicted[j, steps - 1 + held_steps, 0] - ex
            sy = predicted[j, steps - 1 + held_steps, 1] - ey
            ss = sx * sx + sy * sy
            u = ((x - ex) * sx + (y - ey) * sy) / ss if ss > 0.0 else 0.0
            u = min(max(u, 0.0), 1.0)
            gap = math.sqrt((x - ex - u * sx) ** 2 + (y - ey - u * sy) ** 2)
            if gap - movers[j, 4] - radius - comfort_distance > reach + 1e-9:
                continue
            for q in range(1, held_steps + 1):
                ox = predicted[j, steps - 1 + q, 0]
                oy = predicted[j, steps - 1 + q, 1]
                cm = math.sqrt((x - ox) ** 2 + (y - oy) ** 2) - movers[j, 4] - radius
                cm -= comfort_distance
                if cm < min_moving:
                    min_moving = cm
                if cm + comfort_distance < 0.0:
                    violation += -cm
                    if moving_at < 0:
                        moving_at = steps - 1 + q
        # The heading term at the end pose: pi - |bearing error to the target|.
        bearing = math.atan2(ty - y, tx - x)
        err = math.atan2(math.sin(bearing - math.atan2(s, c)), math.cos(bearing - math.atan2(s, c)))
        terms[i, 0] = math.pi if reached else math.pi - abs(err)
        terms[i, 1] = max(v, 0.0)
        terms[i, 2] = max(min_static, 0.0)
        terms[i, 3] = max(min_moving, 0.0)
        # Arc length travelled before the first pose in collision (inf: none in the horizon).
        if collided_at < 0:
            coll_dist[i] = np.inf
        elif lagging:
            coll_dist[i] = travelled
        else:
            coll_dist[i] = abs(v) * collided_at * dt
        hit_time[i] = (moving_at + 1) * dt if moving_at >= 0 else np.inf
        raw_moving[i] = violation


def command_is_clear(
    state: RobotState,
    v: float,
    w: float,
    robot: RobotParams,
    cfg: DwaConfig,
    field: DistanceField,
) -> bool:
    """Whether the command (v [m/s], w [rad/s]) keeps the disc off ``field``'s obstacles
    until the robot could have stopped: one control period at it, then its braking distance
    v^2 / (2 max_brake) along the same arc (swept at v, which covers the same ground). This
    is V_a (eq. 7) for one command: what the DWA admits passes; a turn on the spot sweeps
    nothing a disc could touch."""
    duration = cfg.control_period + abs(v) / (2.0 * robot.max_brake)
    return arc_is_clear(state, v, w, duration, robot, cfg, field)


class Rolled(NamedTuple):
    """What :func:`roll` gives for n candidates of a horizon of ``steps``."""

    traj: FloatArray  # (n, steps, 2) [m] the poses
    terms: FloatArray  # (n, 4) heading [rad], velocity [m/s], static and mover clearance [m]
    coll: FloatArray  # (n,) [m] arc length before the first pose in collision (inf: none)
    hit: FloatArray  # (n,) [s] when a mover's disc is first hit (inf: never)
    raw_moving: FloatArray  # (n,) [m s / dt] how deep and long it stays too near a mover


def roll(
    state: RobotState,
    cand: FloatArray,
    steps: int,
    robot: RobotParams,
    cfg: DwaConfig,
    field: DistanceField,
    movers: FloatArray,
    predicted: FloatArray,
    target: tuple[float, float],
    held: int,
    start: tuple[float, float],
    decays: tuple[float, float],
    curvature: float,
) -> Rolled:
    """Every candidate (v, w) of ``cand`` rolled out from ``state`` (the kernel's arguments
    taken apart from the dataclasses, its outputs allocated): ``start`` (v, w) the velocity
    each rollout starts from, ``decays`` its per-step closing on the candidate, ``curvature``
    [1/m] a car's bound (inf: none)."""
    n = cand.shape[0]
    out = Rolled(np.empty((n, steps, 2)), np.empty((n, 4)), np.empty(n), np.empty(n), np.empty(n))
    roll_out(
        state.x,
        state.y,
        state.yaw,
        cand,
        steps,
        cfg.dt,
        robot.radius + cfg.safety_margin,
        field.values,
        field.origin[0],
        field.origin[1],
        field.resolution,
        movers,
        predicted,
        float(target[0]),
        float(target[1]),
        cfg.target_radius,
        cfg.reach,
        out.traj,
        out.terms,
        out.coll,
        out.hit,
        cfg.comfort_distance,
        out.raw_moving,
        robot.radius,
        held,
        start[0],
        start[1],
        decays[0],
        decays[1],
        curvature,
    )
    return out


def arc_is_clear(
    state: RobotState,
    v: float,
    w: float,
    duration: float,
    robot: RobotParams,
    cfg: DwaConfig,
    field: DistanceField,
) -> bool:
    """Whether driving (v [m/s], w [rad/s]) for ``duration`` [s] from ``state`` keeps the
    robot's disc (plus the safety margin, soft as in the rollouts) off the static obstacles
    of ``field``: the check of a manoeuvre outside the window, such as a car's recovery."""
    steps = max(1, math.ceil(duration / cfg.dt - 1e-9))
    cand = np.array([[v, w]], dtype=np.float64)
    # the manoeuvre's own arc (no decays): what it sweeps however the vehicle lags
    rolled = roll(
        state,
        cand,
        steps,
        robot,
        cfg,
        field,
        movers_array([]),
        np.empty((0, steps, 2)),
        (state.x, state.y),
        0,
        (v, w),
        (0.0, 0.0),
        np.inf,
    )
    return not math.isfinite(rolled.coll[0])
