"""The local planner a robot runs each control cycle: DWA plus the stuck handling users expect,
as a state machine whose transitions are one table, :data:`TRANSITIONS`.

Progress is judged against the current target: if the robot has not come ``min_progress``
closer within ``stuck_time``, or no command is admissible, it recovers by rotating in place
(the disc footprint makes that safe from static obstacles), alternating sides, like Nav2's
spin behaviour; a robot crowded inside its safety margin backs straight off instead where that
is clear and leaves it more room, like Nav2's back-up behaviour. After ``max_recoveries`` in a
row without progress it reports STUCK, which the key-point manager turns into a replan request.
Time the node holds the robot instead (:meth:`LocalPlanner.hold`: an input it needs is stale)
pauses that window, so a robot that drives on after a link cut does not recover first.
A recovery, like any turn on the spot, starts only once the robot is at rest, and a threatening
mover ends it.

A car (``RobotParams.kinematics == "car"``) cannot turn on the spot: it never commands w != 0
at v = 0. It does not first turn to face a target behind it (the DWA's arcs take it round),
and its recovery backs along its tightest arc at ``reverse_speed`` (forward if the profile
cannot reverse), the first leg of a three-point turn, toward the same alternating sides. That
arc sweeps ground, so it is checked against the clearance before it starts (the other side is
tried if that one is blocked) and at every cycle while it runs; a blocked arc ends it.

The machine's state is :class:`LocalState`; beside it, it keeps the progress window (toward
which target, since when, the best distance, the recoveries in a row), the recovery under way
and the evasion held. Each cycle takes the first row of :data:`TRANSITIONS` whose source
states include the current one and whose condition holds. The rows before the first that
needs the DWA's evaluation run without it (a manoeuvre under way, turning to face the target).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from common.clearance import DistanceField, local_field
from common.kinematics import RobotParams, RobotState, wrap_angle
from common.messages import LocalState, TrackedObstacle
from services.local_planner.carrot import Aim
from services.local_planner.config import ControllerConfig, DwaConfig, Evaluation
from services.local_planner.dwa import DwaResult, evaluate
from services.local_planner.evasion import Evasion, evade
from services.local_planner.rollouts import arc_is_clear, command_is_clear

ALL_STATES = frozenset(LocalState)


@dataclass(frozen=True)
class LocalCommand:
    v: float  # [m/s]
    w: float  # [rad/s]
    state: LocalState  # what the robot does with it (BRAKING when the final check refused it)
    dwa: DwaResult | None  # None when the DWA did not run this cycle (a manoeuvre under way)
    evasion: Evasion | None = None  # the ramp followed while EVADING


@dataclass
class _Progress:
    """Whether the robot gets closer to its target: the window over which that is judged."""

    target: tuple[float, float] | None = None  # [m] the target judged against
    start: float = 0.0  # [s] the window's start
    best: float = math.inf  # [m] the nearest the target has been since
    recoveries: int = 0  # [-] recoveries in a row without progress
    turned_at: float | None = None  # [s] the last cycle, if it was spent turning to face
    # the target: turning pauses the window's clock

    def restart(self, t: float, dist: float) -> None:
        self.start, self.best = t, dist


@dataclass(frozen=True)
class _Recovery:
    """The recovery manoeuvre under way."""

    until: float  # [s]
    v: float  # [m/s]
    w: float  # [rad/s]


@dataclass
class _Cycle:
    """One cycle's inputs, and what it finds out about them (each at most once)."""

    t: float  # [s]
    state: RobotState
    aim: tuple[float, float]  # [m] the point the DWA heads for (the target or the carrot)
    dist: float  # [m] how far the target is (the route left, with a carrot)
    moving: list[TrackedObstacle]
    local: Callable[[], DistanceField]
    bearing: float  # [rad] of ``aim``, from the robot's heading
    threat: bool | None = None  # a mover near in the next seconds (LocalPlanner._threatened)
    result: DwaResult | None = None  # the DWA's evaluation, once run
    progressed: bool = False  # the target came min_progress closer (judged with the DWA)
    recovery_sides: list[float] | None = None  # a car's recovery sides whose arc is clear

    def dwa(self) -> DwaResult:
        assert self.result is not None, "a row that needs the DWA ran before it"
        return self.result


@dataclass(frozen=True)
class Transition:
    """One row of the machine: from any of ``sources``, when ``fire`` gives a command (None:
    the condition does not hold), the machine goes to ``target``."""

    name: str  # the row's name (on the wire in LocalPlannerStatus.transition)
    when: str  # its condition, in words
    sources: frozenset[LocalState]
    target: LocalState
    fire: Callable[[LocalPlanner, _Cycle], LocalCommand | None]
    needs_dwa: bool  # the condition reads the DWA's evaluation (and the progress judged by it)


@dataclass
class LocalPlanner:
    """The state machine round :func:`evaluate`; one per robot."""

    robot: RobotParams
    known: DistanceField  # the known map's field (clearance.known_map_field)
    mode: Evaluation = Evaluation.IMPROVED
    dwa: DwaConfig = field(default_factory=DwaConfig)
    control: ControllerConfig = field(default_factory=ControllerConfig)
    state: LocalState = field(default=LocalState.DRIVING, init=False)  # after the last cycle
    transition: str = field(default="", init=False)  # the name of the row it took
    refused: int = field(default=0, init=False)  # [-] commands the final check replaced
    _progress: _Progress = field(default_factory=_Progress, init=False)
    _recovery: _Recovery | None = field(default=None, init=False)
    _evade_until: float = field(default=-math.inf, init=False)  # [s] evasion held until
    _evading: tuple[int, float, float] | None = field(default=None, init=False)  # its goal,
    # kept for the next evasion until a cycle's DWA finds no need to evade
    _commanded: tuple[float, float] | None = field(default=None, init=False)  # last sent
    _commanded_at: float = field(default=-math.inf, init=False)  # [s] when
    _held_since: float | None = field(default=None, init=False)  # [s] held by its node since

    @property
    def recoveries(self) -> int:
        """[-] recoveries in a row without progress toward the current target."""
        return self._progress.recoveries

    def reset(self) -> None:
        """Forget the target, the manoeuvres under way and the last command (a new path).
        The progress window's turning pause stays: the clock it pauses restarts anyway."""
        self.state = LocalState.DRIVING
        self._progress.target = None
        self._progress.recoveries = 0
        self._commanded = None
        self._recovery = None
        self._evade_until = -math.inf
        self._evading = None

    def hold(self, t: float) -> None:
        """Its node holds the robot at ``t`` [s] instead of stepping (an input it needs is
        stale): the time until the next step pauses the progress window, since a robot held
        (its link to the key points cut, say) is not a robot that fails to get closer."""
        if self._held_since is None:
            self._held_since = t

    def _recovery_command(self, sign: float) -> tuple[float, float]:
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

    def _threatened(self, state: RobotState, moving: list[TrackedObstacle]) -> bool:
        """A mover predicted to come within ``threat_distance`` of the robot's disc in the next
        ``threat_horizon``: no time to turn on the spot blind."""
        c = self.control
        for o in moving:
            for k in range(0, c.threat_steps + 1):
                t = c.threat_step * k
                d = math.hypot(o.x + o.vx * t - state.x, o.y + o.vy * t - state.y)
                if d < o.radius + self.robot.radius + c.threat_distance:
                    return True
        return False

    def step(
        self,
        t: float,
        state: RobotState,
        target: tuple[float, float],
        scan_points: npt.NDArray[np.float64],
        moving: list[TrackedObstacle],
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
        if cmd.v == 0.0 and cmd.w != 0.0 and abs(state.v) > self.control.at_rest:
            # A turn on the spot starts from rest: commanded while still moving, it brakes
            # along a curve nothing has checked (a recovery resumed at speed sweeps into what
            # is beside it). Brake straight first, along the arc V_a admitted.
            cmd = LocalCommand(0.0, 0.0, cmd.state, cmd.dwa, cmd.evasion)
        # A turn on the spot sweeps nothing a disc could touch: no field needed for it.
        if cmd.v != 0.0 and not command_is_clear(
            state, cmd.v, cmd.w, self.robot, self.dwa, local()
        ):
            self.refused += 1
            cmd = LocalCommand(0.0, 0.0, LocalState.BRAKING, cmd.dwa)
        self._commanded, self._commanded_at = (cmd.v, cmd.w), t
        return cmd

    def _command(
        self,
        t: float,
        state: RobotState,
        target: tuple[float, float],
        steer: Aim | None,
        moving: list[TrackedObstacle],
        local: Callable[[], DistanceField],
    ) -> LocalCommand:
        """One step of the machine: the first row of TRANSITIONS that fires."""
        aim = (steer.x, steer.y) if steer is not None else target
        dist = steer.remaining if steer is not None else math.dist(target, (state.x, state.y))
        p = self._progress
        if self._held_since is not None:
            p.start += max(0.0, t - self._held_since)
            self._held_since = None
        if p.target != target:
            p.target = target
            p.restart(t, dist)
            p.recoveries = 0
        bearing = wrap_angle(math.atan2(aim[1] - state.y, aim[0] - state.x) - state.yaw)
        cycle = _Cycle(t, state, aim, dist, moving, local, bearing)
        for row in TRANSITIONS:
            if self.state not in row.sources:
                continue
            if row.needs_dwa and cycle.result is None:
                self._evaluate(cycle)
            cmd = row.fire(self, cycle)
            if cmd is not None:
                assert cmd.state is row.target, (row.name, cmd.state)
                break
        else:  # the last row always fires
            raise AssertionError("no transition fired")
        if row.target is not LocalState.RECOVERING:
            self._recovery = None
        if cycle.result is not None and row.target is not LocalState.EVADING:
            self._evading = None
        p.turned_at = t if row.target is LocalState.ROTATING else None
        self.state, self.transition = row.target, row.name
        return cmd

    # --- what a cycle finds out ------------------------------------------------------------

    def _threat(self, c: _Cycle) -> bool:
        if c.threat is None:
            c.threat = self._threatened(c.state, c.moving)
        return c.threat

    def _evaluate(self, c: _Cycle) -> None:
        """Run the DWA, and judge the progress by it (a window restarts on progress)."""
        since = c.t - self._commanded_at
        c.result = evaluate(
            c.state,
            c.aim,
            self.robot,
            self.dwa,
            c.local(),
            c.moving,
            self.mode,
            self._commanded,
            since,
        )
        p = self._progress
        c.progressed = c.dist < p.best - self.control.min_progress
        if c.progressed:
            p.restart(c.t, c.dist)
            p.recoveries = 0

    def _stalled(self, c: _Cycle) -> bool:
        """No progress, and nothing admissible or a whole window without progress."""
        stuck = not c.dwa().found or c.t - self._progress.start >= self.control.stuck_time
        return not c.progressed and stuck

    def _next_sign(self, c: _Cycle) -> float:
        """The next recovery's side: first toward the target's side, then alternating."""
        side = 1.0 if c.bearing >= 0 else -1.0
        return side if (self._progress.recoveries + 1) % 2 == 1 else -side

    def _clear_sides(self, c: _Cycle) -> list[float]:
        """A car's arc sweeps ground: the sides, the next one first, whose arc is clear."""
        if c.recovery_sides is None:
            sign = self._next_sign(c)
            c.recovery_sides = [
                s
                for s in (sign, -sign)
                if arc_is_clear(
                    c.state,
                    *self._recovery_command(s),
                    self.control.rotate_time,
                    self.robot,
                    self.dwa,
                    c.local(),
                )
            ]
        return c.recovery_sides

    # --- the rows' conditions and commands ------------------------------------------------

    def _recovery_goes_on(self, c: _Cycle) -> LocalCommand | None:
        r = self._recovery
        if r is None or c.t >= r.until or self._threat(c):
            return None  # a threat ends the recovery; it is not resumed
        if r.v == 0.0 or arc_is_clear(
            c.state, r.v, r.w, r.until - c.t, self.robot, self.dwa, c.local()
        ):
            return LocalCommand(r.v, r.w, LocalState.RECOVERING, None)
        return None  # the arc is blocked now: stop backing

    def _turn(self, c: _Cycle) -> LocalCommand:
        # Time spent turning to face the target does not count toward being stuck (the
        # progress clock pauses), but time driving without progress still adds up across
        # turns, so a robot that keeps turning back and forth is still caught.
        p = self._progress
        if p.turned_at is not None:
            p.start += c.t - p.turned_at
        # The fastest rate that still stops on the heading at the yaw acceleration limit.
        stop = math.sqrt(2.0 * self.robot.max_yaw_accel * abs(c.bearing))
        rate = math.copysign(min(self.control.rotate_rate, stop), c.bearing)
        return LocalCommand(0.0, rate, LocalState.ROTATING, None)

    def _keeps_turning(self, c: _Cycle) -> LocalCommand | None:
        # Turn until facing the target and nearly at rest: the DWA's window reaches only
        # max_yaw_accel x control_period from the current yaw rate, so a hand-over at the
        # full turn rate leaves it nothing but sharp turns, which overshoot the heading.
        if self.robot.is_car:
            return None  # no turning on the spot: the DWA's arcs take a car round
        settling = abs(c.state.w) > self.robot.max_yaw_accel * self.dwa.control_period
        if not (abs(c.bearing) > self.control.rotate_below or settling) or self._threat(c):
            return None
        return self._turn(c)

    def _faces_away(self, c: _Cycle) -> LocalCommand | None:
        facing_away = abs(c.bearing) > self.control.rotate_above
        if self.robot.is_car or not facing_away or self._threat(c):
            return None
        return self._turn(c)

    def _evades(self, c: _Cycle) -> LocalCommand | None:
        # Braking or turning on the spot would wait for the mover to arrive. Once begun,
        # an evasion goes on for evade_hold: handing back to the DWA the moment one cycle
        # looks clear made the two alternate, each undoing the other, while the mover came.
        result = c.dwa()
        if not (result.threatened or (c.t < self._evade_until and c.moving)):
            return None
        ev = evade(c.state, c.aim, self.robot, self.dwa, c.local(), c.moving, self._evading)
        if ev is None:
            return None
        self._evading = ev.goal
        if result.threatened:
            self._evade_until = c.t + self.control.evade_hold
        return LocalCommand(ev.v, ev.w, LocalState.EVADING, result, ev)

    def _stalled_while_moving(self, c: _Cycle) -> LocalCommand | None:
        # Nothing admissible, or no progress, while moving: brake first (straight, as little
        # sweep as possible); a recovery waits until the robot has stopped.
        if self._stalled(c) and abs(c.state.v) > self.control.at_rest:
            return LocalCommand(0.0, 0.0, LocalState.BRAKING, c.dwa())
        return None

    def _recoveries_used_up(self, c: _Cycle) -> LocalCommand | None:
        if self._stalled(c) and self._progress.recoveries >= self.control.max_recoveries:
            return LocalCommand(0.0, 0.0, LocalState.STUCK, c.dwa())
        return None

    def _no_recovery_arc(self, c: _Cycle) -> LocalCommand | None:
        if self._stalled(c) and self.robot.is_car and not self._clear_sides(c):
            self._progress.recoveries += 1  # counted as tried: the next one alternates
            return LocalCommand(0.0, 0.0, LocalState.STUCK, c.dwa())
        return None

    def _starts_recovery(self, c: _Cycle) -> LocalCommand | None:
        if not self._stalled(c):
            return None
        sign = self._clear_sides(c)[0] if self.robot.is_car else self._next_sign(c)
        p = self._progress
        p.recoveries += 1
        rotate_time = self.control.rotate_time
        p.restart(c.t + rotate_time, c.dist)
        v, w = self._back_off(c.state, c.local()) or self._recovery_command(sign)
        self._recovery = _Recovery(c.t + rotate_time, v, w)
        return LocalCommand(v, w, LocalState.RECOVERING, c.dwa())

    def _nothing_admissible(self, c: _Cycle) -> LocalCommand | None:
        if c.dwa().found:
            return None
        return LocalCommand(0.0, 0.0, LocalState.BRAKING, c.dwa())

    def _drives(self, c: _Cycle) -> LocalCommand:
        result = c.dwa()
        return LocalCommand(result.v, result.w, LocalState.DRIVING, result)


S = LocalState
_ANY = ALL_STATES
TRANSITIONS: tuple[Transition, ...] = (
    # a manoeuvre under way, and turning to face the target: before the DWA
    Transition(
        "recovery_goes_on",
        "a recovery under way goes on until rotate_time is up, a mover threatens (it is "
        "not resumed) or its arc is blocked",
        frozenset({S.RECOVERING}),
        S.RECOVERING,
        LocalPlanner._recovery_goes_on,
        needs_dwa=False,
    ),
    Transition(
        "keeps_turning",
        "a unicycle turning to face the target turns on until within rotate_below of it "
        "with its yaw rate settled, unless a mover threatens",
        frozenset({S.ROTATING}),
        S.ROTATING,
        LocalPlanner._keeps_turning,
        needs_dwa=False,
    ),
    Transition(
        "faces_away",
        "a unicycle facing more than rotate_above away from the target turns to face it, "
        "unless a mover threatens",
        _ANY - {S.ROTATING},
        S.ROTATING,
        LocalPlanner._faces_away,
        needs_dwa=False,
    ),
    # the DWA's evaluation, and the progress judged by it
    Transition(
        "evades",
        "every rollout clear of static obstacles meets a mover, or an evasion is held "
        "(evade_hold): evade, when evasion finds a way",
        _ANY,
        S.EVADING,
        LocalPlanner._evades,
        needs_dwa=True,
    ),
    Transition(
        "stalled_while_moving",
        "stalled (nothing admissible, or stuck_time without min_progress) faster than "
        "at_rest: brake straight first",
        _ANY,
        S.BRAKING,
        LocalPlanner._stalled_while_moving,
        needs_dwa=True,
    ),
    Transition(
        "recoveries_used_up",
        "stalled at rest after max_recoveries in a row",
        _ANY,
        S.STUCK,
        LocalPlanner._recoveries_used_up,
        needs_dwa=True,
    ),
    Transition(
        "no_recovery_arc",
        "stalled at rest, a car whose recovery arc is blocked on both sides",
        _ANY,
        S.STUCK,
        LocalPlanner._no_recovery_arc,
        needs_dwa=True,
    ),
    Transition(
        "starts_recovery",
        "stalled at rest: recover for rotate_time (back off, turn on the spot, or a car's arc)",
        _ANY,
        S.RECOVERING,
        LocalPlanner._starts_recovery,
        needs_dwa=True,
    ),
    Transition(
        "nothing_admissible",
        "no candidate admissible (yet progress made): brake",
        _ANY,
        S.BRAKING,
        LocalPlanner._nothing_admissible,
        needs_dwa=True,
    ),
    Transition(
        "drives",
        "otherwise: the DWA's command",
        _ANY,
        S.DRIVING,
        LocalPlanner._drives,
        needs_dwa=True,
    ),
)
"""The machine, in order: each cycle takes the first row that fires."""
