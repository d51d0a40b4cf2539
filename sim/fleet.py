"""Where a fleet's robots start and where they go, in one shared world.

Robot 0 keeps the scenario's own start and goal. Every other robot gets a start and a goal by
a seeded rule, the same for the same scenario, robot, count and seed:

- a place is a cell centre of the world's true map (the known map and its unknown
  obstacles) with at least ``robot.radius + ROOM`` [m] to the nearest blocked cell (the
  obstacle-distance rule of common/clearance.py), in the free region of robot 0's start, so
  every robot can reach every place (8-connected cells of that clearance);
- every start and goal is at least ``spacing`` [m] from every other one (default four radii:
  a robot parked at its goal leaves room to pass it, and no robot starts on another's goal);
- each robot's goal is at least ``travel`` of the map's diagonal from its start (default a
  third), so every robot crosses the world and meets the others;
- each robot but robot 0 (as the scenario says) starts facing its goal.

The moving obstacles of the scenario are left where they are: a robot may start in a mover's
way, as it may in the scenario itself.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from common.clearance import obstacle_distance
from common.kinematics import RobotParams
from sim.obstacles import true_grid
from sim.scenario import Scenario

FloatArray = npt.NDArray[np.float64]

ROOM = 0.25  # [m] beyond the robot's radius to the nearest obstacle, at a start or goal


class FleetError(ValueError):
    """A fleet that does not fit its world."""


@dataclass(frozen=True)
class Placement:
    """One robot of a fleet: its namespace, start and goal."""

    name: str  # [-] its namespace zennav/<name>
    start: tuple[float, float, float]  # [m, m, rad] ENU x, y, yaw
    goal: tuple[float, float]  # [m] ENU


def fleet_names(base: str, n: int) -> tuple[str, ...]:
    """The namespaces of ``n`` robots: counted on from ``base``'s own number (``robot0``:
    robot0, robot1, ...), else ``base`` with 0, 1, ... after it."""
    if n < 1:
        raise FleetError(f"a fleet needs at least one robot, got {n}")
    m = re.fullmatch(r"(.*?)(\d+)", base)
    stem, first = (m.group(1), int(m.group(2))) if m is not None else (base, 0)
    return tuple(f"{stem}{first + i}" for i in range(n))


def place_fleet(
    sc: Scenario,
    robot: RobotParams,
    names: tuple[str, ...],
    seed: int = 0,
    spacing: float | None = None,  # [m] between any two starts or goals; None: four radii
    travel: float = 1.0 / 3.0,  # [-] of the map's diagonal, from a start to its goal at least
) -> tuple[Placement, ...]:
    """The fleet's starts and goals (see the module docstring); FleetError when the world
    has no room for them."""
    gap = 4.0 * robot.radius if spacing is None else spacing
    grid = true_grid(sc.grid, sc.unknown)
    room = obstacle_distance(grid.blocked, grid.resolution) >= robot.radius + ROOM
    labels, _ = ndimage.label(room, structure=np.ones((3, 3), dtype=np.int32))
    col, row = grid.world_to_cell(*sc.start)
    region = labels[row, col] if grid.in_bounds(col, row) else 0
    if region == 0:
        raise FleetError(
            f"the scenario's start {sc.start} has not {robot.radius + ROOM:.2f} m of room: "
            "no place of the fleet can be reached from it"
        )
    rows, cols = np.nonzero(labels == region)
    places = np.array([grid.cell_to_world(int(c), int(r)) for r, c in zip(rows, cols, strict=True)])
    w, h = grid.width * grid.resolution, grid.height * grid.resolution
    far = travel * math.hypot(w, h)
    rng = np.random.default_rng(seed)
    out = [Placement(names[0], (*sc.start, sc.start_yaw), sc.goal)]
    taken = [sc.start, sc.goal]
    for name in names[1:]:
        free = _apart(places, taken, gap)
        if len(free) < 2:
            break
        order = rng.permutation(len(free))
        for i in order:
            start = free[i]
            goals = free[np.hypot(*(free - start).T) >= far]
            if len(goals):
                goal = goals[rng.integers(len(goals))]
                break
        else:
            break
        sx, sy, gx, gy = float(start[0]), float(start[1]), float(goal[0]), float(goal[1])
        out.append(Placement(name, (sx, sy, math.atan2(gy - sy, gx - sx)), (gx, gy)))
        taken += [(sx, sy), (gx, gy)]
    if len(out) < len(names):
        raise FleetError(
            f"{sc.name}: room for {len(out)} robots of {robot.radius:g} m radius, "
            f"{gap:g} m apart with goals {far:.1f} m away, not {len(names)}"
        )
    return tuple(out)


def _apart(places: FloatArray, taken: list[tuple[float, float]], gap: float) -> FloatArray:
    """The places at least ``gap`` [m] from every taken one."""
    keep = np.ones(len(places), dtype=np.bool_)
    for x, y in taken:
        keep &= np.hypot(places[:, 0] - x, places[:, 1] - y) >= gap
    return places[keep]
