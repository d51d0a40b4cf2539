"""The Dynamic Window Approach of the paper's section 4, traditional (eq. 9) and improved (eq. 10).

One step: sample (v, w) over V_m ∩ V_d (eq. 5-6), roll each pair out as an exact arc over the
horizon, drop those that break the braking constraint V_a (eq. 7), score the rest and pick the
best. The terms, each divided by its sum over the admissible candidates (the normalisation the
DWA literature uses, so the weights compare like with like; the paper gives none). One
exception, ours: dist's sum is never taken below (candidates x ``clearance_scale``). When every
candidate passes close to an obstacle, the plain sum turns clearance differences of a few
centimetres into the deciding term, and a robot at the mouth of a passage slightly tighter
than where it stands scored standing still above every way in, for minutes:

* head: pi - |bearing error| at the rollout's end pose, toward the final goal (traditional)
  or the current key turning point (improved, the paper's Chead). A rollout that passes within
  ``target_radius`` of the target scores pi: its end pose lies beyond a target it has reached,
  and scoring that end's bearing would reward circling short of the key point;
* vel: forward speed v;
* dist: the static clearance along the rollout (known map and scan), capped at ``reach``;
* dist_m (improved only): the clearance to moving obstacles along their predicted
  constant-velocity motion (held where a mover would run into a static obstacle of the
  field, see :func:`predict_movers`), time-synchronised with the rollout, capped at
  ``reach``; and, for ``moving_lookahead`` seconds past the horizon, of the rollout's end
  pose held there. The paper scores the rollout alone; we add the held end pose because V_a
  lets the robot plan to stop where a rollout ends, and a robot that stops in a mover's lane
  is run over a moment after the horizon (our random scenarios' collisions before this were
  all of that kind).

V_a as eq. 7 writes it, after Fox et al. 1997: v <= sqrt(2 dist(v, w) v'_b) and
|w| <= sqrt(2 dist(v, w) w'_b), dist(v, w) the arc length the rollout travels before its
first collision (infinite when it has none within the horizon). A rollout that would collide
late in the horizon stays admissible while the robot could still stop short of it, as in Fox
et al.; its clearance term is then 0, and V_a slows the robot as the obstacle nears.

Braking does not help against a mover, so a rollout that meets one's predicted disc, or whose
held end pose is overlapped by it, is out. When that leaves nothing, :func:`evade` looks
beyond the window for a way out (see :class:`Evasion`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numba
import numpy as np
import numpy.typing as npt

from common.clearance import DistanceField, FloatGrid, lookup
from common.kinematics import RobotParams, RobotState, speed_range
from common.messages import TrackedObstacle

FloatArray = npt.NDArray[np.float64]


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
class DwaResult:
    """The chosen command and everything that led to it, for drawing and tests."""

    v: float  # [m/s] chosen
    w: float  # [rad/s] chosen
    best: int  # index of the chosen candidate, -1 when none was admissible
    candidates: FloatArray  # (n, 2) sampled (v, w)
    admissible: npt.NDArray[np.bool_]  # (n,) inside V_a and collision-free
    scores: FloatArray  # (n,) G or G_new; -inf where not admissible
    terms: FloatArray  # (n, 4) raw head, vel, dist, dist_m before normalisation
    trajectories: FloatArray  # (n, steps, 2) rollout positions [m]
    threatened: bool = False  # every rollout clear of static obstacles meets a predicted mover

    @property
    def found(self) -> bool:
        return self.best >= 0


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


@numba.njit(cache=True, nogil=True, inline="always")
def _soft_radius(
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
    just outside it in a 0.75 m gap found every way on "colliding" with the margin, and V_a let
    it creep at 1 cm/s until the time ran out (warehouse_0059). Only a start pose inside even
    the bare radius falls back to "no pose closer than now"."""
    f0 = lookup(field, fox, foy, fres, x0, y0)
    if f0 - radius < radius - hard_radius:  # within one margin of the margin
        radius = hard_radius
    return radius, min(f0 - radius, 0.0)


def _movers_array(moving: list[TrackedObstacle]) -> FloatArray:
    """(m, 5) rows of x, y, vx, vy, radius, as the kernels take them."""
    out = np.array([[o.x, o.y, o.vx, o.vy, o.radius] for o in moving], dtype=np.float64)
    return out.reshape(-1, 5)


@numba.njit(cache=True, nogil=True)
def _rollouts(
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
    radius, floor = _soft_radius(field, fox, foy, fres, x0, y0, radius, hard_radius)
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
            # Exact arc for one step, by rotating the heading vector (no trig in the loop
            # unless the yaw rate changes from step to step).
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
    traj = np.empty((1, steps, 2))
    terms = np.empty((1, 4))
    coll = np.empty(1)
    hit = np.empty(1)
    raw_moving = np.empty(1)
    movers = _movers_array([])
    _rollouts(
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
        np.empty((0, steps, 2)),
        state.x,
        state.y,
        cfg.target_radius,
        cfg.reach,
        traj,
        terms,
        coll,
        hit,
        cfg.comfort_distance,
        raw_moving,
        robot.radius,
        0,
        v,
        w,
        0.0,  # the manoeuvre's own arc: what it sweeps however the vehicle lags
        0.0,
        np.inf,
    )
    return not math.isfinite(coll[0])


def evaluate(
    state: RobotState,
    target: tuple[float, float],
    robot: RobotParams,
    cfg: DwaConfig,
    field: DistanceField,
    moving: list[TrackedObstacle],
    mode: Evaluation,
    commanded: tuple[float, float] | None = None,
    since: float | None = None,
) -> DwaResult:
    """One DWA step. ``field`` holds the static obstacles (see clearance.local_field);
    ``moving`` is used by the improved evaluation only (the traditional one sees moving
    obstacles as the scan points already stamped in ``field``).

    For a lagging vehicle (``cfg.speed_tau`` or ``yaw_tau`` > 0) the window is taken round
    the last command sent, ``commanded`` (v, w), not the measured velocity: the measurement
    trails the command, and a window round it lets each command lead the vehicle by one
    window's width only, so the commands chase the lag (a car held a right turn for seconds
    past its key point that way). The rollouts still start from the measured velocity. The
    window then spans what the command may change in ``since`` [s], the time since it was
    sent (at most the control period): a vehicle heard at 20 Hz is planned for at 20 Hz, and
    a window per cycle of the control period's width doubled its acceleration."""
    window, period = state, None
    if commanded is not None and (cfg.speed_tau > 0 or cfg.yaw_tau > 0):
        window = RobotState(state.x, state.y, state.yaw, commanded[0], commanded[1])
        if since is not None:
            period = min(max(since, 0.0), cfg.control_period)
    cand = sample_window(window, robot, cfg, period)
    n = cand.shape[0]
    steps = cfg.steps
    traj = np.empty((n, steps, 2))
    terms = np.empty((n, 4))
    coll = np.empty(n)
    hit = np.empty(n)
    raw_moving = np.empty(n)
    movers = _movers_array(moving if mode is Evaluation.IMPROVED else [])
    held = cfg.held_steps
    _rollouts(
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
        # past the horizon too: dist_m holds the end pose for moving_lookahead
        predict_movers(movers, steps + held, cfg.dt, field),
        float(target[0]),
        float(target[1]),
        cfg.target_radius,
        cfg.reach,
        traj,
        terms,
        coll,
        hit,
        cfg.comfort_distance,
        raw_moving,
        robot.radius,
        held,
        state.v,
        state.w,
        *cfg.decays(),
        1.0 / robot.min_turn_radius if robot.is_car else np.inf,
    )
    admissible, threatened = _admissible(
        cand, coll, hit, raw_moving, cfg.control_period, robot.max_brake, robot.max_yaw_accel
    )
    scores = np.full(n, -np.inf)
    best = -1
    if admissible.any():
        weights = [cfg.heading_weight, cfg.velocity_weight, cfg.clearance_weight]
        if mode is Evaluation.IMPROVED:
            weights.append(cfg.moving_weight)
        g = np.zeros(int(admissible.sum()))
        sub = terms[admissible]
        for j, wgt in enumerate(weights):
            total = sub[:, j].sum()
            if j == 2:
                total = max(total, len(sub) * cfg.clearance_scale)
            if total > 0:
                g += wgt * sub[:, j] / total
        scores[admissible] = g
        best = int(np.argmax(scores))
    v, w = (float(cand[best, 0]), float(cand[best, 1])) if best >= 0 else (0.0, 0.0)
    return DwaResult(v, w, best, cand, admissible, scores, terms, traj, threatened)


@numba.njit(cache=True, nogil=True)
def _admissible(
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


EVADE_BERTH_TOLERANCE = 0.05  # [m] evasions' smallest gaps to movers this near the widest tie
RAMP = 0  # an evasion goal (v, w) reached at the acceleration limits
TURN_THEN_DRIVE = 1  # an evasion goal: face a heading on the spot, then drive at a speed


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
def _toward(v: float, sign: float, dt: float, acc: float, brake: float) -> float:
    # common.kinematics.speed_range's toward(), compiled.
    if v * sign >= 0:
        return v + sign * acc * dt
    t_stop = abs(v) / brake
    if t_stop >= dt:
        return v + sign * brake * dt
    return sign * acc * (dt - t_stop)


@numba.njit(cache=True, nogil=True, inline="always")
def _speed_after(
    v: float, goal: float, dt: float, v_min: float, v_max: float, acc: float, brake: float
) -> float:
    """common.kinematics.limit_command's speed, compiled: toward ``goal`` for one step."""
    lo = max(v_min, _toward(v, -1.0, dt, acc, brake))
    hi = min(v_max, _toward(v, 1.0, dt, acc, brake))
    if lo > hi:
        lo = hi = min(max(v, v_min), v_max)
    return min(max(goal, lo), hi)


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
    v_min, v_max, w_max, acc, brake, w_acc, curvature = (
        limits[0],
        limits[1],
        limits[2],
        limits[3],
        limits[4],
        limits[5],
        limits[6],  # a car's 1 / min_turn_radius [1/m]; 0: a unicycle, no bound
    )
    radius, floor = _soft_radius(field, fox, foy, fres, x0, y0, radius, hard_radius)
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
                driving = driving or (abs(err) < 0.1 and abs(w) <= w_acc * dt)
                vg = goals[i, 2] if driving else 0.0
            v = _speed_after(v, vg, dt, v_min, v_max, acc, brake)
            wg = min(max(wg, -w_max), w_max)
            w = w + min(max(wg - w, -w_acc * dt), w_acc * dt)
            if curvature > 0.0:  # common.kinematics.limit_command's car bound
                b = min(abs(v) * curvature, w_max)
                w = min(max(w, -b), b)
            if k == 0:
                first[i, 0] = v
                first[i, 1] = w
            if abs(w) < 1e-9:
                x += v * dt * math.cos(yaw)
                y += v * dt * math.sin(yaw)
            else:
                r = v / w
                yaw1 = yaw + w * dt
                x += r * (math.sin(yaw1) - math.sin(yaw))
                y -= r * (math.cos(yaw1) - math.cos(yaw))
                yaw = yaw1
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
    a mover (within ``EVADE_BERTH_TOLERANCE``; gaps beyond the comfort distance count alike),
    then least time inside the margin, then the best heading toward ``target``. ``keep``, the
    manoeuvre followed the cycle before, goes on while it is still among the least overlapping
    and widest, and within 0.05 m s of the least time inside the margin: re-deciding every
    cycle between near-equal ways out (turn west, turn south) spent the time a turn takes on
    turning back. None when every ramp meets a static obstacle (then braking is all that is
    left)."""
    vs = np.linspace(robot.min_speed, robot.max_speed, cfg.evade_v_samples)
    ws = np.linspace(-robot.max_yaw_rate, robot.max_yaw_rate, cfg.evade_w_samples)
    ramps = np.stack(np.meshgrid(vs, ws, indexing="ij"), axis=-1).reshape(-1, 2)
    # Arcs alone cannot leave a tight corner (slow and sharp, they circle on the spot), so
    # the robot may also turn to face a heading first and then drive off along it; a car
    # cannot turn on the spot, so it has the arcs alone.
    headings = np.linspace(-math.pi, math.pi, cfg.evade_headings, endpoint=False)
    cruise = robot.max_speed * np.array([0.3, 0.6, 1.0])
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
    movers = _movers_array(moving)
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
    # prediction is a guess, and the least time inside the margin alone chose a tight loop
    # round a mover that had just turned back, with 3 mm predicted to spare, over a turn away
    # with 0.27 m (warehouse_7149, a collision).
    berth = np.minimum(gap[idx], comfort)
    idx = idx[berth >= berth.max() - EVADE_BERTH_TOLERANCE]
    least = violation[idx].min()
    kept = [
        k
        for k in idx
        if keep is not None
        and violation[k] <= least + 0.05
        and (int(goals[k, 0]), float(goals[k, 1]), float(goals[k, 2])) == keep
    ]
    idx = idx[violation[idx] <= least + 0.01]
    i = int(kept[0]) if kept else int(idx[np.argmax(heading[idx])])
    return Evasion(
        float(first[i, 0]),
        float(first[i, 1]),
        (int(goals[i, 0]), float(goals[i, 1]), float(goals[i, 2])),
        float(violation[i]),
        traj[i],
    )
