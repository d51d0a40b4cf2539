"""Random fusion scenarios: maps with unknown obstacles and movers on the way.

Map classes:

* ``paper``: a paper-like map (20x20 to 45x45 cells of 1 m, 15-30% blocked, start and goal
  near opposite corners), as the paper's Figure 5;
* ``rooms`` and ``warehouse``: common/maps/indoor.py's rooms with doors and rack aisles,
  30-60 m a side at 0.25 m or 0.5 m cells (drawn per seed).

On it: 2-4 unknown static obstacles, about half of them across the improved A*'s path and the
rest beside it (1-2 cells on paper maps; boxes and pallets of 0.5-1.2 m on indoor ones); 1-3
moving obstacles going back and forth across that path through free ground, over lanes at
least 2.5 m long, crossing it at least 4 m apart (``mover_spacing``; 0 lets them cross
together, as people in a group). Every scenario stays solvable with the unknown obstacles in
place (for a point on paper maps, as the paper plans; for the robot's disc on indoor ones:
the stack config's robot profile, RobotParams' defaults without one), and nothing starts
within 3 m of the robot or stands within 2.5 m of the goal. A scenario is a pure function of
(seed, class, mover_spacing, and on indoor maps the robot's radius).
"""

from __future__ import annotations

import math
from typing import Literal, get_args

import numpy as np
import numpy.typing as npt

from common.grid import OccupancyGrid
from common.kinematics import RobotParams
from common.maps import generate_paper_map
from common.maps.indoor import generate_indoor_map
from services.global_planner.errors import PlanningError
from services.global_planner.planner import IMPROVED, GridPlanner, PlannerOptions, for_costmap
from sim.obstacles import MovingObstacle, UnknownObstacle, WaypointMotion, true_grid
from sim.scenario import MovingSpec, Scenario, ScenarioFile, UnknownSpec

MapClass = Literal["paper", "rooms", "warehouse"]
MAP_CLASSES: tuple[MapClass, ...] = get_args(MapClass)
INDOOR_RESOLUTIONS = (0.25, 0.5)  # [m/cell] an indoor map is drawn at one of these
CLEAR_OF_ENDS = 3.0  # [m] no obstacle this near the start, nor (2.5 m) the goal
MOVER_SPACING = 4.0  # [m] between two movers' crossings of the path: one gap to time at once


def _polyline_point(pts: npt.NDArray[np.float64], frac: float) -> tuple[np.ndarray, np.ndarray]:
    """The point at ``frac`` of the polyline's length and the unit direction there."""
    seg = np.diff(pts, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    target = frac * lens.sum()
    i = int(np.searchsorted(np.cumsum(lens), target))
    i = min(i, len(lens) - 1)
    before = lens[:i].sum()
    u = seg[i] / max(lens[i], 1e-9)
    return pts[i] + u * (target - before), u


def _solvable(
    grid: OccupancyGrid, start: tuple[int, int], goal: tuple[int, int], options: PlannerOptions
) -> bool:
    try:
        GridPlanner(grid).plan(start, goal, options)
    except PlanningError:
        return False
    return True


def _disc_free(truth: OccupancyGrid, q: np.ndarray, radius: float) -> bool:
    """True when a disc of ``radius`` [m] (+5 cm) at q overlaps no blocked cell (sampled rim)."""
    for ang in np.linspace(0.0, 2 * math.pi, 12, endpoint=False):
        e = q + (radius + 0.05) * np.array([math.cos(ang), math.sin(ang)])
        if truth.is_blocked(*truth.world_to_cell(float(e[0]), float(e[1]))):
            return False
    return not truth.is_blocked(*truth.world_to_cell(float(q[0]), float(q[1])))


def _free_run(
    truth: OccupancyGrid, p: np.ndarray, d: np.ndarray, radius: float, max_len: float
) -> float:
    """How far [m] a disc of ``radius`` can go from p along d over free cells, up to max_len."""
    step = 0.1
    s = 0.0
    while s + step <= max_len and _disc_free(truth, p + d * (s + step), radius):
        s += step
    return s


def scenario_name(seed: int, map_class: MapClass = "paper") -> str:
    """``random_0042`` for the paper class, ``rooms_0042`` and ``warehouse_0042`` for the
    others."""
    return f"{'random' if map_class == 'paper' else map_class}_{seed:04d}"


def random_scenario(
    seed: int,
    map_class: MapClass = "paper",
    mover_spacing: float = MOVER_SPACING,
    robot: RobotParams | None = None,
) -> Scenario:
    """``mover_spacing`` [m]: the least distance between two movers' crossings of the path.
    It changes only which draws are kept, so 0 gives the scenarios the generator drew before
    it applied the spacing (a bug, fixed on 2026-12-15). ``robot``: the robot that will drive
    it (None: RobotParams()), whose disc must fit the indoor routes."""
    if map_class not in MAP_CLASSES:
        raise ValueError(f"map class must be one of {', '.join(MAP_CLASSES)}, got {map_class!r}")
    if not mover_spacing >= 0.0:
        raise ValueError(f"mover_spacing must be >= 0 m, got {mover_spacing!r}")
    if map_class == "paper":
        rng = np.random.default_rng([20261213, seed])
        size = int(rng.integers(20, 46))
        rate = float(rng.uniform(0.15, 0.30))
        m = generate_paper_map(size, rate, int(rng.integers(0, 2**31 - 1)))
        grid, cell_start, cell_goal = m.grid, m.start, m.goal
        options = IMPROVED
        sizes = (1, 3)  # [cells) of an unknown obstacle's side
    else:
        rng = np.random.default_rng([20261213, seed, MAP_CLASSES.index(map_class)])
        res = float(rng.choice(INDOOR_RESOLUTIONS))
        im = generate_indoor_map(map_class, int(rng.integers(0, 2**31 - 1)), res)
        grid, cell_start, cell_goal = im.grid, im.start, im.goal
        radius = (robot if robot is not None else RobotParams()).radius
        options = for_costmap(IMPROVED, "inflated", radius)
        sizes = (max(1, round(0.5 / res)), round(1.2 / res) + 1)
    start = grid.cell_to_world(*cell_start)
    goal = grid.cell_to_world(*cell_goal)
    plan = GridPlanner(grid).plan(cell_start, cell_goal, options)
    pts = np.array([grid.cell_to_world(float(x), float(y)) for x, y in plan.key_points])

    def far_from_ends(p: np.ndarray, margin: float = 0.0) -> bool:
        return (
            math.dist(p, start) >= CLEAR_OF_ENDS + margin
            and math.dist(p, goal) >= CLEAR_OF_ENDS - 0.5 + margin
        )

    unknown: list[UnknownObstacle] = []
    want = int(rng.integers(2, 5))
    for attempt in range(40):
        if len(unknown) == want:
            break
        p, u = _polyline_point(pts, float(rng.uniform(0.15, 0.85)))
        across = attempt % 2 == 0  # alternate: on the path, then beside it
        if not across:
            normal = np.array([-u[1], u[0]]) * rng.choice([-1.0, 1.0])
            p = p + normal * float(rng.uniform(1.0, 2.5))
        w, h = int(rng.integers(*sizes)), int(rng.integers(*sizes))
        cx, cy = grid.world_to_cell(float(p[0]), float(p[1]))
        ob = UnknownObstacle(cx - (w - 1) // 2, cy - (h - 1) // 2, w, h)
        if ob.x < 0 or ob.y < 0 or ob.x + w > grid.width or ob.y + h > grid.height:
            continue
        corners = [
            grid.cell_to_world(ob.x + dx, ob.y + dy) for dx in (0, w - 1) for dy in (0, h - 1)
        ]
        if not all(far_from_ends(np.array(c), 0.5) for c in corners):
            continue
        if grid.blocked[ob.y : ob.y + h, ob.x : ob.x + w].all():
            continue
        trial = [*unknown, ob]
        if _solvable(true_grid(grid, trial), cell_start, cell_goal, options):
            unknown = trial
    truth = true_grid(grid, unknown)

    moving: list[MovingSpec] = []
    crossings: list[np.ndarray] = []  # where each mover's lane crosses the path
    want_m = int(rng.integers(1, 4))
    for _ in range(60):
        if len(moving) == want_m:
            break
        p, u = _polyline_point(pts, float(rng.uniform(0.25, 0.85)))
        if not far_from_ends(p, 1.0):
            continue
        radius = float(rng.uniform(0.25, 0.4))
        normal = np.array([-u[1], u[0]])
        a = _free_run(truth, p, normal, radius, float(rng.uniform(2.0, 4.0)))
        b = _free_run(truth, p, -normal, radius, float(rng.uniform(2.0, 4.0)))
        if a + b < 2.5 or not _disc_free(truth, p, radius):
            continue
        if any(math.dist(p, c) < mover_spacing for c in crossings):
            continue
        e0, e1 = p + normal * a, p - normal * b
        ends = [(float(e0[0]), float(e0[1])), (float(e1[0]), float(e1[1]))]
        if rng.random() < 0.5:
            ends.reverse()
        if not all(far_from_ends(np.array(e)) for e in ends):
            continue
        moving.append(
            MovingSpec(len(moving), radius, (ends[0], ends[1]), speed=float(rng.uniform(0.2, 0.5)))
        )
        crossings.append(p)

    # The budget of default_timeout: the planner's route on the true map (known + unknown).
    true_plan = GridPlanner(truth).plan(cell_start, cell_goal, options)
    route = np.array([grid.cell_to_world(float(x), float(y)) for x, y in true_plan.key_points])
    route_length = round(float(np.hypot(*np.diff(route, axis=0).T).sum()), 3)
    spec = ScenarioFile(
        start=start,
        goal=goal,
        grid="",  # filled by to_yaml from the grid itself
        start_yaw=math.atan2(goal[1] - start[1], goal[0] - start[0]),
        resolution=grid.resolution,
        unknown_obstacles=tuple(UnknownSpec(u.x, u.y, u.width, u.height) for u in unknown),
        moving_obstacles=tuple(moving),
        route_length=route_length,
        name=scenario_name(seed, map_class),
    )
    movers = tuple(
        MovingObstacle(s.id, s.radius, WaypointMotion(s.waypoints, s.speed, s.loop)) for s in moving
    )
    return Scenario(spec.name, grid, start, spec.start_yaw, goal, tuple(unknown), movers, spec)
