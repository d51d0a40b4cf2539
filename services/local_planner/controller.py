"""The local planner a robot runs each control cycle: DWA plus the stuck handling users expect.

Progress is judged against the current target: if the robot has not come ``min_progress``
closer within ``stuck_time``, or no command is admissible, it recovers by rotating in place
(the disc footprint makes that safe from static obstacles), alternating sides, like Nav2's
spin behaviour; a robot crowded inside its safety margin backs straight off instead where that
is clear and leaves it more room, like Nav2's back-up behaviour. After ``max_recoveries`` in a
row without progress it reports STUCK, which the key-point manager turns into a replan request.
A recovery, like any turn on the spot, starts only once the robot is at rest, and a threatening
mover ends it.

A car (``RobotParams.kinematics == "car"``) cannot turn on the spot: it never commands w != 0
at v = 0. It does not first turn to face a target behind it (the DWA's arcs take it round),
and its recovery backs along its tightest arc at ``reverse_speed`` (forward if the profile
cannot reverse), the first leg of a three-point turn, toward the same alternating sides. That
arc sweeps ground, so it is checked against the clearance before it starts (the other side is
tried if that one is blocked) and at every cycle while it runs; a blocked arc ends it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from common.clearance import DistanceField, local_field
from common.kinematics import RobotParams, RobotState, wrap_angle
from common.movers import MovingObstacleEstimate
from services.local_planner.carrot import Aim
from services.local_planner.config import ControllerConfig, DwaConfig, Evaluation
from services.local_planner.dwa import DwaResult, evaluate
from services.local_planner.evasion import Evasion, evade
from services.local_planner.rollouts import arc_is_clear, command_is_clear

AT_REST = 0.05  # [m/s] slower than this, a robot counts as stopped (it stops within a few mm)


class LocalStatus(StrEnum):
    OK = "ok"
    NO_COMMAND = "no_command"  # nothing admissible: braking
    ROTATING = "rotating"  # turning on the spot toward a target behind the robot
    EVADING = "evading"  # getting out of a mover's way (dwa.evade)
    RECOVERING = "recovering"
    STUCK = "stuck"


@dataclass(frozen=True)
class LocalCommand:
    v: float  # [m/s]
    w: float  # [rad/s]
    status: LocalStatus
    dwa: DwaResult | None  # None while rotating in recovery
    evasion: Evasion | None = None  # the ramp followed while EVADING


@dataclass
class LocalPlanner:
    """Stateful wrapper of :func:`evaluate`; one per robot."""

    robot: RobotParams
    known: DistanceField  # the known map's field (clearance.known_map_field)
    mode: Evaluation = Evaluation.IMPROVED
    dwa: DwaConfig = field(default_factory=DwaConfig)
    control: ControllerConfig = field(default_factory=ControllerConfig)
    _target: tuple[float, float] | None = field(default=None, init=False)
    _window_start: float = field(default=0.0, init=False)
    _window_best: float = field(default=math.inf, init=False)
    _recoveries: int = field(default=0, init=False)
    _rotate_until: float = field(default=-math.inf, init=False)
    _evade_until: float = field(default=-math.inf, init=False)  # [s] evasion held until
    _evading: tuple[int, float, float] | None = field(default=None, init=False)  # its goal
    _recovery_cmd: tuple[float, float] = field(default=(0.0, 0.0), init=False)  # [m/s, rad/s]
    _turning: bool = field(default=False, init=False)
    _last_t: float | None = field(default=None, init=False)  # [s] last cycle spent turning
    refused: int = field(default=0, init=False)  # [-] commands the final check replaced
    _commanded: tuple[float, float] | None = field(default=None, init=False)  # last sent
    _commanded_at: float = field(default=-math.inf, init=False)  # [s] when

    def reset(self) -> None:
        self._target = None
        self._commanded = None
        self._turning = False
        self._recoveries = 0
        self._rotate_until = -math.inf
        self._evade_until = -math.inf
        self._evading = None

    def _recovery(self, sign: float) -> tuple[float, float]:
        """The recovery's command turning toward ``sign`` (+1 counter-clockwise): a unicycle
        rotates in place; a car backs (or, unable to reverse, drives) along its tightest arc."""
        if not self.robot.is_car:
            return 0.0, sign * self.control.rotate_rate
        speed = self.control.reverse_speed
        v = max(self.robot.min_speed, -speed) if self.robot.min_speed < 0 else speed
        v = min(v, self.robot.max_speed)
        return v, sign * self.robot.max_yaw_rate_at(v)

    def _back_off(self, state: RobotState, fld: DistanceField) -> tuple[float, float] | None:
        """A unicycle crowded inside its safety margin backs straight off, as Nav2's BackUp
        behaviour does, when that is clear and leaves it more room: turning on the spot
        there keeps the obstacle where it is, and the DWA (which may not come nearer once
        inside the margin) finds standing still best. None otherwise."""
        if self.robot.is_car or self.robot.min_speed >= 0.0:
            return None
        here = fld.at(state.x, state.y)
        if here >= self.robot.radius + self.dwa.safety_margin:
            return None
        v = max(self.robot.min_speed, -self.control.reverse_speed)
        d = v * self.control.rotate_time
        there = fld.at(state.x + d * math.cos(state.yaw), state.y + d * math.sin(state.yaw))
        if there <= here or not arc_is_clear(
            state, v, 0.0, self.control.rotate_time, self.robot, self.dwa, fld
        ):
            return None
        return v, 0.0

    def _threatened(self, state: RobotState, moving: list[MovingObstacleEstimate]) -> bool:
        """A mover predicted to come within a metre of the robot's disc in the next 2 s: no time
        to turn on the spot blind."""
        for o in moving:
            for k in range(0, 21):
                t = 0.1 * k
                d = math.hypot(o.x + o.vx * t - state.x, o.y + o.vy * t - state.y)
                if d < o.radius + self.robot.radius + 1.0:
                    return True
        return False

    def step(
        self,
        t: float,
        state: RobotState,
        target: tuple[float, float],
        scan_points: npt.NDArray[np.float64],
        moving: list[MovingObstacleEstimate],
        steer: Aim | None = None,
    ) -> LocalCommand:
        """The command for time ``t`` [s] toward ``target`` [m]. ``scan_points`` are the world
        points the scan hit; for the improved mode, leave out those on tracked movers (see
        :func:`static_points`) since ``moving`` accounts for them with their motion.
        ``steer``, when given, is the point the DWA heads for instead (a carrot along the
        route, carrot.py), and progress is then judged by the route left (the carrot's
        distance to the robot stays the same however well it goes).

        Whatever produced it (the DWA, evasion, turning, recovery), a command that moves the
        robot passes one last check before it goes out: its sweep until the robot could have
        stopped (one control period at the command, then braking at ``max_brake``) must keep
        the disc off the known map and the scan (:func:`command_is_clear`). One that does not
        is replaced by braking and counted in ``refused``."""
        half = self.robot.max_speed * self.dwa.horizon + self.dwa.reach + self.robot.radius
        fields: list[DistanceField] = []

        def local() -> DistanceField:  # built once per cycle, only when needed
            if not fields:
                fld, _ = local_field(
                    self.known, (state.x, state.y), half, scan_points, self.dwa.reach
                )
                fields.append(fld)
            return fields[0]

        cmd = self._command(t, state, target, steer, moving, local)
        if cmd.v == 0.0 and cmd.w != 0.0 and abs(state.v) > AT_REST:
            # A turn on the spot starts from rest: commanded while still moving, it brakes
            # along a curve nothing has checked (warehouse_1085: a recovery resumed at 0.9 m/s
            # swept into a rack). Brake straight first, along the arc V_a admitted.
            cmd = LocalCommand(0.0, 0.0, cmd.status, cmd.dwa, cmd.evasion)
        # A turn on the spot sweeps nothing a disc could touch: no field needed for it.
        if cmd.v != 0.0 and not command_is_clear(
            state, cmd.v, cmd.w, self.robot, self.dwa, local()
        ):
            self.refused += 1
            cmd = LocalCommand(0.0, 0.0, LocalStatus.NO_COMMAND, cmd.dwa)
        self._commanded, self._commanded_at = (cmd.v, cmd.w), t
        return cmd

    def _command(
        self,
        t: float,
        state: RobotState,
        target: tuple[float, float],
        steer: Aim | None,
        moving: list[MovingObstacleEstimate],
        local: Callable[[], DistanceField],
    ) -> LocalCommand:
        aim = (steer.x, steer.y) if steer is not None else target
        dist = steer.remaining if steer is not None else math.dist(target, (state.x, state.y))
        if self._target != target:
            self._target = target
            self._window_start, self._window_best = t, dist
            self._recoveries = 0
        if t < self._rotate_until and self._threatened(state, moving):
            self._rotate_until = -math.inf  # a threat ends the recovery; it is not resumed
        if t < self._rotate_until:
            v, w = self._recovery_cmd
            if v == 0.0 or arc_is_clear(
                state, v, w, self._rotate_until - t, self.robot, self.dwa, local()
            ):
                return LocalCommand(v, w, LocalStatus.RECOVERING, None)
            self._rotate_until = -math.inf  # the arc is blocked now: stop backing

        bearing = wrap_angle(math.atan2(aim[1] - state.y, aim[0] - state.x) - state.yaw)
        if self.robot.is_car:
            keep = False  # no turning on the spot: the DWA's arcs take a car round
        elif self._turning:
            # Turn until facing the target and nearly at rest: the DWA's window reaches only
            # max_yaw_accel x control_period from the current yaw rate, so a hand-over at the
            # full turn rate leaves it nothing but sharp turns, which overshoot the heading.
            settling = abs(state.w) > self.robot.max_yaw_accel * self.dwa.control_period
            keep = abs(bearing) > self.control.rotate_below or settling
        else:
            keep = abs(bearing) > self.control.rotate_above
        self._turning = keep and not self._threatened(state, moving)
        if self._turning:
            # Time spent turning to face the target does not count toward being stuck (the
            # progress clock pauses), but time driving without progress still adds up across
            # turns, so a robot that keeps turning back and forth is still caught.
            if self._last_t is not None:
                self._window_start += t - self._last_t
            self._last_t = t
            # The fastest rate that still stops on the heading at the yaw acceleration limit.
            stop = math.sqrt(2.0 * self.robot.max_yaw_accel * abs(bearing))
            rate = math.copysign(min(self.control.rotate_rate, stop), bearing)
            return LocalCommand(0.0, rate, LocalStatus.ROTATING, None)

        self._last_t = None
        fld = local()
        since = t - self._commanded_at
        result = evaluate(
            state, aim, self.robot, self.dwa, fld, moving, self.mode, self._commanded, since
        )

        progressed = dist < self._window_best - self.control.min_progress
        if progressed:
            self._window_start, self._window_best = t, dist
            self._recoveries = 0
        if result.threatened or (t < self._evade_until and moving):
            # Braking or turning on the spot would wait for the mover to arrive. Once begun,
            # an evasion goes on for evade_hold: handing back to the DWA the moment one cycle
            # looks clear made the two alternate, each undoing the other, while the mover came.
            ev = evade(state, aim, self.robot, self.dwa, fld, moving, self._evading)
            if ev is not None:
                self._evading = ev.goal
                if result.threatened:
                    self._evade_until = t + self.control.evade_hold
                return LocalCommand(ev.v, ev.w, LocalStatus.EVADING, result, ev)
        self._evading = None
        stuck = not result.found or t - self._window_start >= self.control.stuck_time
        if not progressed and stuck and abs(state.v) > AT_REST:
            # Nothing admissible, or no progress, while moving: brake first (straight, as
            # little sweep as possible); a recovery waits until the robot has stopped.
            return LocalCommand(0.0, 0.0, LocalStatus.NO_COMMAND, result)
        if not progressed and stuck:
            if self._recoveries >= self.control.max_recoveries:
                return LocalCommand(0.0, 0.0, LocalStatus.STUCK, result)
            self._recoveries += 1
            # First toward the target's side, then alternate.
            side = 1.0 if bearing >= 0 else -1.0
            sign = side if self._recoveries % 2 == 1 else -side
            if self.robot.is_car:
                # A car's arc sweeps ground: the first side whose arc is clear, else none.
                duration = self.control.rotate_time
                clear = [
                    s
                    for s in (sign, -sign)
                    if arc_is_clear(state, *self._recovery(s), duration, self.robot, self.dwa, fld)
                ]
                if not clear:
                    return LocalCommand(0.0, 0.0, LocalStatus.STUCK, result)
                sign = clear[0]
            self._rotate_until = t + self.control.rotate_time
            self._window_start, self._window_best = t + self.control.rotate_time, dist
            self._recovery_cmd = self._back_off(state, fld) or self._recovery(sign)
            v, w = self._recovery_cmd
            return LocalCommand(v, w, LocalStatus.RECOVERING, result)
        if not result.found:
            return LocalCommand(0.0, 0.0, LocalStatus.NO_COMMAND, result)
        return LocalCommand(result.v, result.w, LocalStatus.OK, result)
