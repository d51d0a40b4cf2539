"""The kinematic world: a unicycle or car-like robot (the robot profile's ``kinematics``)
among known, unknown and moving obstacles.

Time advances in fixed steps of ``dt``. A step changes the robot's velocity within its limits
and drives the exact arc (``common.kinematics.step``); then the end pose is checked against
every obstacle at the new time. The first step whose end pose overlaps an obstacle is the
collision step and ends the run. Only end poses are checked, so a robot (or obstacle) that
moved farther than the robot's diameter in one step could pass a thin obstacle unseen; with
the default limits (1 m/s, dt 0.1 s) it moves 0.1 m, far less than its 0.5 m diameter.

Geometry is exact: the robot is a disc, a blocked cell is its closed square in world metres,
and a moving obstacle is a disc. Off-map is blocked, as the grid says.

A fleet's other robots (:class:`Peer`) are discs too, where their own worlds last put them
(:meth:`World.set_peers`): the scanner sees them, the tracker tracks them as movers, and
overlapping one is a collision with ``robot:<name>``. They come from outside, so they are not
part of a snapshot: a restored world hears them again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from common.grid import OccupancyGrid
from common.kinematics import Lag, Response, RobotParams, RobotState, step
from common.messages import TrackedObstacle
from sim.obstacles import (
    KNOWN,
    UNKNOWN,
    MovingObstacle,
    UnknownObstacle,
    discs_at,
    label_grid,
    true_grid,
)
from sim.sensors import RangeScanner, Tracker

Labels = npt.NDArray[np.int8]
FloatArray = npt.NDArray[np.float64]


class WorldError(ValueError):
    """A world was built from an inconsistent scenario."""


class RunOver(RuntimeError):
    """The robot collided; the run is over and the world no longer steps."""


@numba.njit(cache=True, nogil=True, inline="always")
def _label(labels: Labels, col: int, up: int) -> int:
    """Label of the cell at column ``col``, row ``up`` counted from the bottom; off-map is
    KNOWN (the map's edge is a known wall)."""
    h, w = labels.shape
    if 0 <= col < w and 0 <= up < h:
        return int(labels[h - 1 - up, col])
    return KNOWN


@numba.njit(cache=True, nogil=True, inline="always")
def _square_distance(px: float, py: float, x0: float, y0: float, res: float) -> float:
    """Exact distance [m] from a point to the closed square [x0, x0+res] x [y0, y0+res]."""
    ddx = max(x0 - px, 0.0, px - (x0 + res))
    ddy = max(y0 - py, 0.0, py - (y0 + res))
    return math.sqrt(ddx * ddx + ddy * ddy)


@numba.njit(cache=True, nogil=True, inline="always")
def _blocked_distance(
    labels: Labels, res: float, ox: float, oy: float, px: float, py: float, col: int, up: int
) -> float:
    """Distance [m] to the square of cell (col, up) if it is blocked, else inf."""
    if _label(labels, col, up) == 0:
        return math.inf
    return _square_distance(px, py, ox + col * res, oy + up * res, res)


@numba.njit(cache=True, nogil=True)
def _disc_hits_squares(
    labels: Labels, res: float, ox: float, oy: float, px: float, py: float, r: float
) -> int:
    """0 when the disc overlaps no blocked square, else KNOWN (preferred) or UNKNOWN.

    Overlap means distance from the centre to the square < r: touching is not a collision.
    Only the squares under the disc's bounding box can overlap it.
    """
    c_lo = math.floor((px - r - ox) / res)
    c_hi = math.floor((px + r - ox) / res)
    u_lo = math.floor((py - r - oy) / res)
    u_hi = math.floor((py + r - oy) / res)
    found = 0
    for up in range(u_lo, u_hi + 1):
        for col in range(c_lo, c_hi + 1):
            lab = _label(labels, col, up)
            if lab == 0:
                continue
            if _square_distance(px, py, ox + col * res, oy + up * res, res) < r:
                if lab == KNOWN:
                    return KNOWN
                found = UNKNOWN
    return found


@numba.njit(cache=True, nogil=True)
def _static_distance(
    labels: Labels, res: float, ox: float, oy: float, px: float, py: float
) -> float:
    """Exact distance [m] from a point to the nearest blocked (or off-map) square.

    Searches square rings of cells outward from the point's cell. A cell in ring k is at least
    (k - 1) * res away, so once that bound reaches the best distance no later ring can beat it.
    Off-map cells are blocked, so the search always ends.
    """
    c0 = math.floor((px - ox) / res)
    u0 = math.floor((py - oy) / res)
    best = math.inf
    k = 0
    while (k - 1) * res < best:
        for i in range(-k, k + 1):
            if abs(i) == k:  # the ring's left and right columns: every row
                for j in range(-k, k + 1):
                    best = min(best, _blocked_distance(labels, res, ox, oy, px, py, c0 + i, u0 + j))
            else:  # the columns between: only the top and bottom rows
                best = min(best, _blocked_distance(labels, res, ox, oy, px, py, c0 + i, u0 - k))
                best = min(best, _blocked_distance(labels, res, ox, oy, px, py, c0 + i, u0 + k))
        k += 1
    return best


@dataclass(frozen=True)
class StepResult:
    """What one step did."""

    step: int  # steps taken so far, this one included (1 for the first)
    time: float  # [s] world time at the step's end
    state: RobotState  # the robot at the step's end
    collided: bool  # the end pose overlaps an obstacle; the run is over
    hit: str | None  # "static", "unknown" or "moving:<id>" when collided, else None


@dataclass(frozen=True)
class Peer:
    """Another robot of the fleet in this world: a disc that moves as its own world says."""

    id: int  # [-] its tracker id (>= 0, apart from the scenario's movers' ids)
    name: str  # [-] its namespace, in a collision's ``robot:<name>``
    x: float  # [m] ENU centre
    y: float  # [m] ENU centre
    vx: float  # [m/s] ENU velocity
    vy: float  # [m/s] ENU velocity
    radius: float  # [m] > 0
    # At rest a while (its goal reached, or waiting): no longer a mover, so the tracker leaves
    # it out and it is a static obstacle to this robot's map (scanned, and collided with).
    parked: bool = False

    def __post_init__(self) -> None:
        values = (self.x, self.y, self.vx, self.vy, self.radius)
        if not all(math.isfinite(v) for v in values) or not self.radius > 0 or self.id < 0:
            raise ValueError(f"a peer needs finite numbers, radius > 0 and id >= 0, got {self}")


@dataclass(frozen=True)
class WorldSnapshot:
    """What of a :class:`World` changes as it runs (the rest is its scenario's): enough to
    resume it exactly where it was (:meth:`World.restore`)."""

    steps: int  # [-] steps taken
    time: float  # [s]
    state: RobotState  # the robot
    hit: str | None  # what it collided with, None: nothing
    lag: tuple[tuple[float, float, float], ...] = ()  # commands a Response holds: (t [s], v, w)
    lag_before: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the one in force before them


class World:
    """A deterministic kinematic world; nothing random happens inside it.

    ``known`` is the planners' map; ``unknown`` rectangles are added to it to form the true
    grid the robot collides with and the scanner sees. Collisions with the known map or the
    map's edge are "static", with an unknown rectangle "unknown", with a moving obstacle
    "moving:<id>". When several overlap at once, the first in that order is reported (moving
    obstacles in the order given).
    """

    def __init__(
        self,
        known: OccupancyGrid,
        unknown: Sequence[UnknownObstacle] = (),
        moving: Sequence[MovingObstacle] = (),
        *,
        start: RobotState,  # the robot at t = 0; must not collide
        robot: RobotParams | None = None,  # default: RobotParams()
        dt: float = 0.1,  # [s] fixed step
        scanner: RangeScanner | None = None,  # default: RangeScanner()
        tracker: Tracker | None = None,  # default: Tracker(scanner's max_range)
        response: Response | None = None,  # the robot's answer to commands; default: at once
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise WorldError(f"dt must be > 0 s, got {dt}")
        ids = [ob.id for ob in moving]
        if len(set(ids)) != len(ids):
            raise WorldError(f"moving obstacle ids must be unique, got {ids}")
        self.known = known
        self.unknown = tuple(unknown)
        self.moving = tuple(moving)
        self.robot = robot if robot is not None else RobotParams()
        self._lag = Lag(response) if response is not None and not response.instant else None
        self.dt = float(dt)  # [s]
        self.scanner = scanner if scanner is not None else RangeScanner()
        self.tracker = tracker if tracker is not None else Tracker(self.scanner.max_range)
        try:
            self.true_grid = true_grid(known, self.unknown)
            labels = label_grid(known, self.unknown)
        except ValueError as err:
            raise WorldError(str(err)) from err
        labels.setflags(write=False)
        self._labels: Labels = labels
        self._steps = 0
        self._time = 0.0  # [s] steps * dt, or where place() put the world
        self._state = start
        self._hit: str | None = None
        # The movers' states and discs at the latest time asked for: a step asks three times.
        self._discs_t = math.nan
        self._discs = np.empty((0, 3))
        self._states: list[tuple[tuple[float, float], tuple[float, float]]] = []
        self._peers: tuple[Peer, ...] = ()
        self._peer_discs = np.empty((0, 3))
        hit = self.collision_at(self._state, 0.0)
        if hit is not None:
            raise WorldError(f"the start state {self._state} collides with {hit}")

    @property
    def time(self) -> float:
        """[s] since the start; steps * dt, so it does not drift with the step count (or the
        time of the latest :meth:`place`)."""
        return self._time

    @property
    def steps(self) -> int:
        """Steps taken so far."""
        return self._steps

    @property
    def state(self) -> RobotState:
        return self._state

    @property
    def collided(self) -> bool:
        return self._hit is not None

    @property
    def hit(self) -> str | None:
        """What the robot collided with, or None."""
        return self._hit

    def step(self, v_cmd: float, w_cmd: float) -> StepResult:
        """Command (v [m/s], w [rad/s]) for one dt, then check collision at the new time."""
        if not (math.isfinite(v_cmd) and math.isfinite(w_cmd)):
            raise ValueError(f"commands must be finite, got v={v_cmd!r}, w={w_cmd!r}")
        if self._hit is not None:
            raise RunOver(f"the robot collided with {self._hit} at t={self.time:.3f} s")
        if self._lag is not None:
            v_cmd, w_cmd = self._lag.answer(self.time + self.dt, v_cmd, w_cmd, self._state, self.dt)
        self._state = step(self._state, v_cmd, w_cmd, self.dt, self.robot)
        self._steps += 1
        self._time = self._steps * self.dt
        self._hit = self.collision_at(self._state, self.time)
        return StepResult(self._steps, self.time, self._state, self._hit is not None, self._hit)

    def snapshot(self) -> WorldSnapshot:
        """The world's running state (the movers are functions of time, the tracker has none)."""
        lag, before = self._lag.held() if self._lag is not None else ((), (0.0, 0.0, 0.0))
        return WorldSnapshot(self._steps, self._time, self._state, self._hit, lag, before)

    def restore(self, snap: WorldSnapshot) -> None:
        """Resume where ``snap`` was taken (of a world of the same scenario)."""
        if snap.steps < 0 or not math.isfinite(snap.time) or snap.time < 0:
            raise WorldError(f"a snapshot's steps and time must be >= 0, got {snap}")
        self._steps, self._time = snap.steps, snap.time
        self._state, self._hit = snap.state, snap.hit
        if self._lag is not None:
            self._lag.hold(snap.lag, snap.lag_before)

    def place(self, state: RobotState, t: float) -> str | None:
        """Put the robot where something outside says it is (a vehicle's pose) at time t [s],
        not before the world's time; sensing afterwards is at that pose and time. Returns what
        the robot's disc overlaps there (as :meth:`collision_at`); the verdict is the
        caller's, since the world does not move this robot."""
        if not (math.isfinite(state.x) and math.isfinite(state.y) and math.isfinite(state.yaw)):
            raise ValueError(f"a placed pose must be finite, got {state}")
        if not t >= self._time:
            raise ValueError(f"time must not run backwards: {t!r} < {self._time!r} s")
        self._state, self._time = state, float(t)
        return self.collision_at(state, self._time)

    @property
    def peers(self) -> tuple[Peer, ...]:
        return self._peers

    def set_peers(self, peers: Sequence[Peer]) -> None:
        """The fleet's other robots, as their worlds last reported them (replaces the last)."""
        ids = [p.id for p in peers] + [ob.id for ob in self.moving]
        if len(set(ids)) != len(ids):
            raise WorldError(f"peer ids must be unique and apart from the movers', got {ids}")
        self._peers = tuple(peers)
        self._peer_discs = np.array([(p.x, p.y, p.radius) for p in peers], dtype=np.float64)
        self._peer_discs = self._peer_discs.reshape(-1, 3)

    def collision_at(self, state: RobotState, t: float) -> str | None:
        """What the robot's disc at ``state``'s position overlaps at time t [s], or None."""
        ox, oy = self.known.origin
        r = self.robot.radius
        code = _disc_hits_squares(self._labels, self.known.resolution, ox, oy, state.x, state.y, r)
        if code == KNOWN:
            return "static"
        if code == UNKNOWN:
            return "unknown"
        for ob, (x, y, radius) in zip(self.moving, self._discs_at(t), strict=True):
            if math.hypot(x - state.x, y - state.y) < r + radius:
                return f"moving:{ob.id}"
        for p in self._peers:
            if math.hypot(p.x - state.x, p.y - state.y) < r + p.radius:
                return f"robot:{p.name}"
        return None

    def _discs_at(self, t: float) -> FloatArray:
        if t != self._discs_t:
            self._states = [ob.position_velocity(t) for ob in self.moving]
            self._discs = discs_at(self.moving, t, self._states)
            self._discs_t = t
        return self._discs

    def clearance(self, state: RobotState, t: float) -> float:
        """[m] from the robot's disc edge to the nearest obstacle at time t [s].

        Exact for squares (blocked, unknown and off-map) and discs. Negative when overlapping;
        it is a distance, not a penetration depth, so a square bottoms out at -radius.
        """
        return min(self.static_clearance(state), self.mover_clearance(state, t))

    def static_clearance(self, state: RobotState) -> float:
        """[m] :meth:`clearance` to the walls and static obstacles, known or unknown, alone."""
        ox, oy = self.known.origin
        d = float(_static_distance(self._labels, self.known.resolution, ox, oy, state.x, state.y))
        return d - self.robot.radius

    def mover_clearance(self, state: RobotState, t: float) -> float:
        """[m] :meth:`clearance` to the moving obstacles alone (inf without any)."""
        d = math.inf
        for x, y, radius in (*self._discs_at(t), *self._peer_discs):
            d = min(d, math.hypot(x - state.x, y - state.y) - radius)
        return d - self.robot.radius

    def sense(self) -> tuple[FloatArray, list[TrackedObstacle]]:
        """The scan's ranges [m] (beams laid out as ``scanner`` says) and the tracked obstacles,
        at the current time and pose."""
        t = self.time
        s = self._state
        discs = self._discs_at(t)
        if len(self._peers):
            discs = np.concatenate([discs, self._peer_discs])
        ranges = self.scanner.scan(self.true_grid, (s.x, s.y), s.yaw, discs)
        tracked = self.tracker.track((s.x, s.y), self.moving, t, self._states)
        r2 = self.tracker.max_range**2
        for p in self._peers:  # in range as the tracker's movers are; a parked one is none
            if not p.parked and (p.x - s.x) ** 2 + (p.y - s.y) ** 2 <= r2:
                tracked.append(TrackedObstacle(p.id, p.x, p.y, p.vx, p.vy, p.radius))
        return ranges, tracked
