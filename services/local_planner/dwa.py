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
held end pose is overlapped by it, is out. When that leaves nothing, evasion.py looks beyond
the window for a way out.

This module scores; window.py samples the window and applies V_a, rollouts.py rolls the
candidates out (and predicts the movers, :func:`rollouts.predict_movers`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from common.clearance import DistanceField
from common.kinematics import RobotParams, RobotState
from common.messages import TrackedObstacle
from services.local_planner.config import DwaConfig, Evaluation
from services.local_planner.rollouts import movers_array, predict_movers, roll
from services.local_planner.window import admit, sample_window

FloatArray = npt.NDArray[np.float64]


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
    movers = movers_array(moving if mode is Evaluation.IMPROVED else [])
    held = cfg.held_steps
    traj, terms, coll, hit, raw_moving = roll(
        state,
        cand,
        steps,
        robot,
        cfg,
        field,
        movers,
        # past the horizon too: dist_m holds the end pose for moving_lookahead
        predict_movers(movers, steps + held, cfg.dt, field),
        target,
        held,
        (state.v, state.w),
        cfg.decays(),
        1.0 / robot.min_turn_radius if robot.is_car else np.inf,
    )
    admissible, threatened = admit(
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
