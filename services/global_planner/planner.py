"""Traditional and improved A* on an :class:`~common.grid.OccupancyGrid`: the planner's core.

Plain data in, plain data out: no bus, no files. One compiled search serves both planners;
the improvements are options so each can be measured alone:

1. ``weight="paper"``: the obstacle-rate weighted heuristic of eq. 3-4;
2. ``diagonal=NO_CORNER_CUTTING``: the child-node constraint of section 3.3;
3. ``remove_redundant=True``: collinear nodes merged, then safe line-of-sight shortcuts (3.4);
4. the key turning points: what remains of 3, start and goal included.
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Literal

import numpy as np
import numpy.typing as npt

from common.grid import OccupancyGrid
from services.global_planner import astar, smoothing
from services.global_planner.errors import Blocked, Cancelled, GoalBlocked, NoPath, StartBlocked
from services.global_planner.inflation import CostMap, Inflation, inflate

Cell = tuple[int, int]  # (x = column, y = row), (0, 0) the top-left cell
CellArray = npt.NDArray[np.int64]  # (n, 2) rows of (x, y)
Point = tuple[float, float]  # [m] world ENU


class Diagonal(StrEnum):
    CORNER_CUTTING = "corner-cutting"  # the paper's traditional A*: L1/L2 of Figure 3 allowed
    NO_CORNER_CUTTING = "no-corner-cutting"  # a diagonal step needs both orthogonals free


class Heuristic(StrEnum):
    EUCLIDEAN = "euclidean"  # the paper's eq. 2
    OCTILE = "octile"  # exact on an empty 8-connected grid


PAPER: Literal["paper"] = "paper"
Weight = float | Literal["paper"]


@dataclass(frozen=True)
class PlannerOptions:
    """One search's options. The defaults are the improved A* (all four improvements)."""

    diagonal: Diagonal = Diagonal.NO_CORNER_CUTTING
    heuristic: Heuristic = Heuristic.EUCLIDEAN
    weight: Weight = PAPER  # [-] heuristic weight, or "paper" for eq. 4
    remove_redundant: bool = True  # section 3.4; False keeps the cell path's turning points
    safety_distance: float = smoothing.D_ST  # [cells] a shortcut keeps this from blocked
    # cell centres: the paper's D_st = sqrt(2)/2 for a point robot; a robot of radius r needs
    # r / resolution + sqrt(2)/2 to fit along every segment
    inflation: Inflation | None = None  # robot-sized plans (inflation.py); None = the paper's
    # point robot, which Table 1 and the paper's figures use
    radius: float = 0.0  # [m] the robot's, for inflation (lethal within it)

    def __post_init__(self) -> None:
        object.__setattr__(self, "diagonal", Diagonal(self.diagonal))
        object.__setattr__(self, "heuristic", Heuristic(self.heuristic))
        w = self.weight
        number = isinstance(w, int | float) and not isinstance(w, bool)
        if w != PAPER and not (number and math.isfinite(w) and w >= 1.0):
            raise ValueError(f"weight must be a number >= 1 or 'paper', got {w!r}")
        if not (math.isfinite(self.radius) and self.radius >= 0.0):
            raise ValueError(f"radius must be >= 0 m, got {self.radius!r}")
        if not (math.isfinite(self.safety_distance) and self.safety_distance >= 0.0):
            raise ValueError(f"safety_distance must be >= 0 cells, got {self.safety_distance!r}")


IMPROVED = PlannerOptions()
TRADITIONAL = PlannerOptions(
    diagonal=Diagonal.CORNER_CUTTING,
    heuristic=Heuristic.EUCLIDEAN,
    weight=1.0,
    remove_redundant=False,
)
ALGORITHMS = {"astar": TRADITIONAL, "improved": IMPROVED}


def paper_weight(obstacle_rate: float) -> float:
    """Eq. 4's weight on h: 1 + 1 / (1 + e^K), from 1.5 on open ground down toward 1.27."""
    return 1.0 + 1.0 / (1.0 + math.exp(obstacle_rate))


@dataclass(frozen=True)
class GridPlan:
    """A found path and what it cost, in cells. Lengths are in metres (cells x resolution).

    What the search returns; a failed search raises instead. The bus's
    :class:`common.messages.PlanResult` is another thing: the node's report of one request's
    outcome (its status, success or failure, and a summary in metres)."""

    start: Cell
    goal: Cell
    path: CellArray  # the searched cell path, start to goal
    key_points: CellArray  # the final polyline: key turning points, start and goal included
    raw_length: float  # [m] the cell path
    length: float  # [m] the key-point polyline
    expanded: int  # nodes closed
    generated: int  # nodes pushed onto the open list (an improved g counts as a push)
    turns: int  # changes of direction along the final polyline
    plan_ms: float  # [ms] search and post-processing, not loading or compiling
    weight: float  # [-] the heuristic weight used
    obstacle_rate: float  # [-] eq. 3's K over the start-goal rectangle


class CancelToken:
    """Set from any thread to stop a running search within a few thousand expansions."""

    def __init__(self) -> None:
        self._flag = np.zeros(1, dtype=np.uint8)

    def cancel(self) -> None:
        self._flag[0] = 1

    @property
    def cancelled(self) -> bool:
        return bool(self._flag[0])


@dataclass(frozen=True)
class _Inflated:
    """One grid's inflation for one parameter set, padded for the kernels."""

    costmap: CostMap
    lethal: npt.NDArray[np.uint8]  # padded like GridPlanner._padded, 1 = lethal
    cost: npt.NDArray[np.float64]  # per padded node; the ring costs 1
    moves: npt.NDArray[np.uint8]  # no-corner-cutting moves among non-lethal cells


@dataclass
class GridPlanner:
    """A planner bound to one grid: the padded grid, move masks and buffers are made once.

    One search at a time per instance (the buffers are shared between queries).
    """

    grid: OccupancyGrid
    _padded: npt.NDArray[np.uint8] = field(init=False, repr=False)
    _stride: int = field(init=False, repr=False)
    _masks: dict[Diagonal, npt.NDArray[np.uint8]] = field(init=False, repr=False)
    _integral: npt.NDArray[np.int64] = field(init=False, repr=False)
    _ws: astar.Workspace = field(init=False, repr=False)
    _inflated: dict[tuple[float, Inflation], _Inflated] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        b = self.grid.blocked
        self._padded = astar.pad_blocked(b)
        self._stride = self.grid.width + 2
        self._masks = {}
        # Summed-area table: eq. 3's obstacle count over any rectangle in O(1).
        self._integral = np.zeros((b.shape[0] + 1, b.shape[1] + 1), dtype=np.int64)
        self._integral[1:, 1:] = np.cumsum(np.cumsum(b, axis=0, dtype=np.int64), axis=1)
        self._ws = astar.Workspace.for_size(self._padded.size)
        self._inflated = {}
        ensure_compiled()

    def costmap(self, radius: float, params: Inflation) -> CostMap:
        """The grid inflated for a robot of ``radius`` [m] (computed once per parameter set)."""
        return self._inflation(radius, params).costmap

    def _inflation(self, radius: float, params: Inflation) -> _Inflated:
        key = (radius, params)
        if key not in self._inflated:
            cm = inflate(self.grid.blocked, self.grid.resolution, radius, params)
            h, w = cm.lethal.shape
            cost = np.ones((h + 2, w + 2), dtype=np.float64)
            cost[1:-1, 1:-1] = cm.cost
            self._inflated[key] = _Inflated(
                costmap=cm,
                lethal=astar.pad_blocked(cm.lethal),
                cost=cost.ravel(),
                moves=astar.move_masks(cm.lethal, corner_cutting=False),
            )
        return self._inflated[key]

    def obstacle_rate(self, start: Cell, goal: Cell) -> float:
        """Eq. 3: blocked cells / all cells in the inclusive start-goal rectangle.

        The paper writes the denominator (G_x+1 - S_x)(G_y+1 - S_y), which is this count when
        the goal lies right of and below the start; we take the rectangle whichever way round.
        """
        x0, x1 = sorted((start[0], goal[0]))
        y0, y1 = sorted((start[1], goal[1]))
        s = self._integral
        blocked = s[y1 + 1, x1 + 1] - s[y0, x1 + 1] - s[y1 + 1, x0] + s[y0, x0]
        return float(blocked) / float((x1 - x0 + 1) * (y1 - y0 + 1))

    def _moves(self, diagonal: Diagonal) -> npt.NDArray[np.uint8]:
        if diagonal not in self._masks:
            cutting = diagonal is Diagonal.CORNER_CUTTING
            self._masks[diagonal] = astar.move_masks(self.grid.blocked, cutting)
        return self._masks[diagonal]

    def plan(
        self,
        start: Cell,
        goal: Cell,
        options: PlannerOptions = IMPROVED,
        cancel: CancelToken | None = None,
    ) -> GridPlan:
        """Plan from ``start`` to ``goal`` (cells). Raises a :class:`PlanningError` subclass."""
        start = (int(start[0]), int(start[1]))
        goal = (int(goal[0]), int(goal[1]))
        if self.grid.is_blocked(*start):
            where = "off the map" if not self.grid.in_bounds(*start) else "blocked"
            raise StartBlocked(f"start {start} is {where}", where)
        if self.grid.is_blocked(*goal):
            where = "off the map" if not self.grid.in_bounds(*goal) else "blocked"
            raise GoalBlocked(f"goal {goal} is {where}", where)
        params = options.inflation
        inflated = self._inflation(options.radius, params) if params is not None else None
        if inflated is None or params is None:
            moves = self._moves(options.diagonal)
            cell_cost, cost_weight = astar.NO_COST, 0.0
        else:
            lethal = inflated.costmap.lethal
            r = options.radius
            near = f"within the robot's radius {r} m of a wall"
            if lethal[start[1], start[0]]:
                raise StartBlocked(f"start {start} is {near}", near)
            if lethal[goal[1], goal[0]]:
                raise GoalBlocked(f"goal {goal} is {near}", near)
            # Inflated plans never cut corners: the robot's disc would.
            moves = inflated.moves
            cell_cost, cost_weight = inflated.cost, params.cost_weight
        flag = cancel._flag if cancel is not None else np.zeros(1, dtype=np.uint8)
        if flag[0]:  # the kernel looks only every few thousand expansions
            raise Cancelled("cancelled before the search started")

        t0 = time.perf_counter()
        k = self.obstacle_rate(start, goal)
        weight = paper_weight(k) if options.weight == PAPER else float(options.weight)
        heuristic = astar.OCTILE if options.heuristic is Heuristic.OCTILE else astar.EUCLIDEAN
        stride = self._stride
        s_node = (start[1] + 1) * stride + start[0] + 1
        g_node = (goal[1] + 1) * stride + goal[0] + 1
        ws = self._ws
        sid = ws.next_id()
        status, expanded, generated = astar.search(
            moves,
            stride,
            s_node,
            g_node,
            heuristic,
            weight,
            ws.g,
            ws.parent,
            ws.state,
            ws.heap_pos,
            sid,
            flag,
            cell_cost,
            cost_weight,
        )
        if status == astar.CANCELLED:
            raise Cancelled(f"cancelled after {expanded} expansions")
        if status == astar.NO_PATH:
            raise NoPath(f"no path from {start} to {goal} ({expanded} cells searched)")
        path = astar.trace_path(ws.parent, stride, g_node)
        corners = smoothing.turning_points(path)
        if not options.remove_redundant:
            key_points = corners
        elif inflated is not None and params is not None:
            key_points = smoothing.shortcut_costed(
                inflated.lethal, inflated.cost, stride, path, params.margin_cost
            )
        else:
            key_points = smoothing.shortcut(
                self._padded, stride, corners, float(options.safety_distance)
            )
        # The search's g counts inflation costs; the cell path's length is geometric.
        raw_cells = smoothing.polyline_length(path) if inflated is not None else float(ws.g[g_node])
        length_cells = smoothing.polyline_length(key_points)
        turns = smoothing.count_turns(key_points)
        plan_ms = (time.perf_counter() - t0) * 1e3

        res = self.grid.resolution
        return GridPlan(
            start=start,
            goal=goal,
            path=path,
            key_points=key_points,
            raw_length=raw_cells * res,
            length=length_cells * res,
            expanded=int(expanded),
            generated=int(generated),
            turns=int(turns),
            plan_ms=plan_ms,
            weight=weight,
            obstacle_rate=k,
        )

    def plan_from_pose(
        self,
        start_xy: Point,
        goal_xy: Point,
        options: PlannerOptions = IMPROVED,
        robot_radius: float = 0.0,
        cancel: CancelToken | None = None,
    ) -> tuple[GridPlan, list[Point]]:
        """Plan from where a robot stands to a world goal [m]; the result and its key points
        in world metres, the robot's own position first and the goal itself last.

        The robot rarely stands on its cell's centre. When the straight line from where it
        stands to the second key point would not keep D_st plus ``robot_radius`` [m] from
        every blocked cell (the robot is off to one side of a corridor's mouth), the start
        cell's centre stays in as a key point, so the robot lines up before it enters.
        """
        grid = self.grid
        # Where the robot (or the goal) stands too near an obstacle for an inflated plan, the
        # plan starts (ends) at the nearest cell the robot's centre may be in; the key points
        # still begin where it stands and end where asked.
        inflation = options.inflation
        keep_off = (
            grid.blocked if inflation is None else self.costmap(options.radius, inflation).lethal
        )
        # The reasons a user reads are in the frame they gave: ENU metres, not cells.
        x0, y0 = grid.origin
        x1, y1 = x0 + grid.width * grid.resolution, y0 + grid.height * grid.resolution
        for name, (wx, wy), error in (
            ("start", start_xy, StartBlocked),
            ("goal", goal_xy, GoalBlocked),
        ):
            if not grid.in_bounds(*grid.world_to_cell(wx, wy)):
                span = f"the map spans x {x0:g}..{x1:g} m, y {y0:g}..{y1:g} m"
                raise error(f"{name} ({wx:g}, {wy:g}) m is off the map: {span}", "off the map")
        start = free_cell_near(keep_off, grid.world_to_cell(*start_xy))
        goal = grid.world_to_cell(*goal_xy)
        if inflation is not None and not grid.is_blocked(*goal):
            goal = free_cell_near(keep_off, goal)
        try:
            result = self.plan(start, goal, options, cancel)
        except Blocked as exc:  # said at the point asked for, not its cell
            name, (wx, wy) = (
                ("goal", goal_xy) if isinstance(exc, GoalBlocked) else ("start", start_xy)
            )
            raise type(exc)(f"{name} ({wx:g}, {wy:g}) m is {exc.why}", exc.why) from None
        pts = [grid.cell_to_world(float(x), float(y)) for x, y in result.key_points]
        pts[-1] = goal_xy  # stop where asked, not at the cell's centre
        if len(pts) >= 2:
            res = grid.resolution
            fx, fy = self._fractional_cell(*start_xy)
            nx, ny = (float(c) for c in result.key_points[1])
            clearance = smoothing.D_ST + robot_radius / res
            if not smoothing.segment_is_safe(self._padded, self._stride, fx, fy, nx, ny, clearance):
                return result, [start_xy, *pts]
        pts[0] = start_xy
        return result, pts

    def first_blocked(
        self, route: npt.NDArray[np.float64], options: PlannerOptions, skip: float = 0.0
    ) -> Point | None:
        """The first point [m] of a world polyline where the robot could not follow it on this
        grid (within D_st of a blocked cell; of a lethal one when inflated), or None.

        The first ``skip`` [m] are not checked: the robot itself stands there, and a cell it
        brushes past may be marked.
        """
        res = self.grid.resolution
        if options.inflation is not None:
            padded = self._inflation(options.radius, options.inflation).lethal
        else:
            padded = self._padded
        travelled = 0.0
        for a, b in itertools.pairwise(route):
            seg = float(np.hypot(*(b - a)))
            n = max(1, math.ceil(seg / (0.5 * res)))
            for k in range(n + 1):
                d = travelled + seg * k / n
                if d < skip:
                    continue
                p = a + (b - a) * (k / n)
                fx, fy = self._fractional_cell(float(p[0]), float(p[1]))
                if not smoothing.segment_is_safe(padded, self._stride, fx, fy, fx, fy):
                    return float(p[0]), float(p[1])
            travelled += seg
        return None

    def _fractional_cell(self, wx: float, wy: float) -> tuple[float, float]:
        """A world point [m] in cell units, (0, 0) the top-left cell's centre."""
        g = self.grid
        fx = (wx - g.origin[0]) / g.resolution - 0.5
        fy = g.height - 1 - ((wy - g.origin[1]) / g.resolution - 0.5)
        return fx, fy

    def padded_grid(self) -> tuple[npt.NDArray[np.uint8], int]:
        """The flat padded grid (1 = blocked) and its row stride, for segment checks."""
        return self._padded, self._stride

    def searched_cells(self) -> npt.NDArray[np.bool_]:
        """The cells the latest search expanded, (height, width), for drawing."""
        return self._ws.closed_mask(self.grid.height, self.grid.width)


def free_cell_near(blocked: npt.NDArray[np.bool_], cell: Cell) -> Cell:
    """``cell`` if free, else the nearest free cell: a robot's own cell can be marked blocked
    when a scan point lands in it while it brushes past an obstacle."""
    x, y = cell
    h, w = blocked.shape
    if 0 <= x < w and 0 <= y < h and not blocked[y, x]:
        return cell
    free = np.argwhere(~blocked)
    if free.shape[0] == 0:
        return cell
    d = (free[:, 1] - x) ** 2 + (free[:, 0] - y) ** 2
    r, c = free[int(np.argmin(d))]
    return int(c), int(r)


CostmapKind = Literal["paper", "inflated"]
"""Which cost the search sees (the ``costmap`` key): the paper's point robot, or the robot-sized
:class:`~services.global_planner.inflation.CostMap` (the per-cell arrays themselves)."""


def for_costmap(
    base: PlannerOptions, costmap: CostmapKind, radius: float, inflation: Inflation | None = None
) -> PlannerOptions:
    """``base`` planning for a point (``paper``: the paper's D_st alone) or for a robot of
    ``radius`` [m] (``inflated``, with ``inflation``'s parameters or their defaults)."""
    if costmap == "paper":
        return replace(base, inflation=None)
    return replace(base, inflation=inflation or Inflation(), radius=radius)


def with_overrides(
    base: PlannerOptions,
    *,
    diagonal: str | None = None,
    heuristic: str | None = None,
    weight: str | None = None,
) -> PlannerOptions:
    """``base`` with the command line's explicit options applied (``None`` keeps ``base``'s)."""
    out = base
    if diagonal is not None:
        out = replace(out, diagonal=Diagonal(diagonal))
    if heuristic is not None:
        out = replace(out, heuristic=Heuristic(heuristic))
    if weight is not None:
        out = replace(out, weight=PAPER if weight == PAPER else float(weight))
    return out


@functools.cache
def ensure_compiled() -> None:
    """Load (or compile, the first time) every kernel once per process, so that no plan_ms
    includes the JIT. numba caches the machine code beside the sources."""
    grid = OccupancyGrid(np.zeros((3, 3), dtype=np.bool_))
    padded = astar.pad_blocked(grid.blocked)
    ws = astar.Workspace.for_size(padded.size)
    moves = astar.move_masks(grid.blocked, corner_cutting=False)
    args = (ws.g, ws.parent, ws.state, ws.heap_pos, ws.next_id(), np.zeros(1, dtype=np.uint8))
    astar.search(moves, 5, 6, 18, astar.EUCLIDEAN, 1.0, *args, astar.NO_COST, 0.0)
    cost = np.zeros(padded.size, dtype=np.float64)
    astar.search(moves, 5, 6, 18, astar.EUCLIDEAN, 1.0, *args, cost, 1.0)
    path = astar.trace_path(ws.parent, 5, 18)
    pts = smoothing.shortcut(padded, 5, smoothing.turning_points(path))
    smoothing.shortcut_costed(padded, cost, 5, path, 0.5)
    smoothing.polyline_length(pts)
    smoothing.count_turns(pts)
