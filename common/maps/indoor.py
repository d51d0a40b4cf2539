"""Random indoor maps at real scales: rooms with doors, and warehouse aisles.

The paper's maps are blocks on 1 m cells, 20-45 m wide; real maps are 0.05-0.25 m cells and
tens of metres across. These generators draw the two layouts robots meet most, at any cell
size, as a pure function of (seed, resolution):

* ``rooms``: a building 30-60 m a side with 0.25 m-thick outer and inner walls (at least one
  cell) cut into a grid of rooms 5-10 m wide; every room joins its neighbours through doors
  0.9-1.5 m wide along a random spanning tree, plus about a third of the other walls, so
  there are loops; a few pieces of furniture (0.5-1.5 m blocks) stand in rooms, off the
  doors' approaches.
* ``warehouse``: a hall 30-60 m a side of rack rows 1.0-1.2 m deep and 6-18 m long, aisles
  1.6-3.0 m wide between them and cross aisles 2.5-4 m wide between the rows of racks.

The start is a random cell of the south-west, the goal one of the north-east, both at least
``clear`` [m] from any obstacle and joined by a path a robot fits along.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import ndimage

from common.clearance import obstacle_distance
from common.grid import BoolGrid, OccupancyGrid

IndoorKind = Literal["rooms", "warehouse"]
WALL = 0.25  # [m] wall thickness (at least one cell)
# [m] The robot radius doors are sized for: a plan through cell centres needs about a cell
# either side of the robot's disc, so at 0.5 m cells a door is at least 1.5 m.
DOOR_ROBOT = 0.25


@dataclass(frozen=True)
class IndoorMap:
    grid: OccupancyGrid
    start: tuple[int, int]  # (x=column, y=row): west quarter, south 40%
    goal: tuple[int, int]  # (x=column, y=row): east third, north 40%
    kind: IndoorKind
    seed: int


def _cells(metres: float, resolution: float) -> int:
    return max(1, round(metres / resolution))


def _walled(rng: np.random.Generator, res: float) -> tuple[BoolGrid, int]:
    """A site of 30-60 m a side (drawn from ``rng``) inside its outer walls, and the walls'
    thickness [cells]."""
    width = float(rng.uniform(30.0, 60.0))
    height = float(rng.uniform(30.0, 60.0))
    w, h = _cells(width, res), _cells(height, res)
    t = _cells(WALL, res)
    b = np.zeros((h, w), dtype=np.bool_)
    b[:t, :] = b[-t:, :] = True
    b[:, :t] = b[:, -t:] = True
    return b, t


def _rooms(rng: np.random.Generator, res: float) -> BoolGrid:
    b, t = _walled(rng, res)
    h, w = b.shape

    def cuts(n: int) -> list[int]:
        """Inner wall positions [cells] splitting n cells into rooms 5-10 m wide."""
        out: list[int] = []
        pos = 0
        while True:
            step = _cells(float(rng.uniform(5.0, 10.0)), res)
            if n - (pos + step) < _cells(5.0, res):
                return out
            pos += step
            out.append(pos)

    xs, ys = cuts(w), cuts(h)
    for x in xs:
        b[:, x : x + t] = True
    for y in ys:
        b[y : y + t, :] = True
    # Rooms (i, j): column band i between x-walls, row band j between y-walls.
    xb = [t, *[x + t for x in xs]], [*xs, w - t]
    yb = [t, *[y + t for y in ys]], [*ys, h - t]
    nx, ny = len(xs) + 1, len(ys) + 1

    def door(lo: int, hi: int) -> tuple[int, int]:
        """A door [cells) inside the span lo..hi of a wall, clear of its ends: 0.9-1.5 m, and
        at least what a robot-sized plan through cell centres passes (see DOOR_ROBOT)."""
        width_m = max(float(rng.uniform(0.9, 1.5)), 2 * DOOR_ROBOT + 2 * res)
        width_c = math.ceil(width_m / res - 1e-9)
        margin = _cells(0.5, res)
        a = int(rng.integers(lo + margin, max(lo + margin + 1, hi - margin - width_c)))
        return a, a + width_c

    edges = [((i, j), (i + 1, j)) for i in range(nx - 1) for j in range(ny)]
    edges += [((i, j), (i, j + 1)) for i in range(nx) for j in range(ny - 1)]
    order = rng.permutation(len(edges))
    parent = {(i, j): (i, j) for i in range(nx) for j in range(ny)}

    def find(r: tuple[int, int]) -> tuple[int, int]:
        while parent[r] != r:
            parent[r] = parent[parent[r]]
            r = parent[r]
        return r

    for k in order:
        a, c = edges[int(k)]
        ra, rc = find(a), find(c)
        tree = ra != rc
        if not tree and rng.random() > 0.35:
            continue
        parent[ra] = rc
        (i, j), (i2, _) = a, c
        if i2 != i:  # a door through the x-wall between columns i and i+1
            x = xs[i]
            lo, hi = yb[0][j], yb[1][j]
            d0, d1 = door(lo, hi)
            b[d0:d1, x : x + t] = False
        else:  # through the y-wall between rows j and j+1
            y = ys[j]
            lo, hi = xb[0][i], xb[1][i]
            d0, d1 = door(lo, hi)
            b[y : y + t, d0:d1] = False
    # Furniture: 0-2 blocks a room, kept 1 m off the room's walls (and so off its doors).
    keep = _cells(1.0, res)
    for i in range(nx):
        for j in range(ny):
            x0, x1 = xb[0][i] + keep, xb[1][i] - keep
            y0, y1 = yb[0][j] + keep, yb[1][j] - keep
            for _ in range(int(rng.integers(0, 3))):
                fw = _cells(float(rng.uniform(0.5, 1.5)), res)
                fh = _cells(float(rng.uniform(0.5, 1.5)), res)
                if x1 - x0 <= fw or y1 - y0 <= fh:
                    continue
                fx = int(rng.integers(x0, x1 - fw))
                fy = int(rng.integers(y0, y1 - fh))
                b[fy : fy + fh, fx : fx + fw] = True
    return b


def _warehouse(rng: np.random.Generator, res: float) -> BoolGrid:
    b, _ = _walled(rng, res)
    h, w = b.shape
    # Racks run east-west in bands separated by cross aisles; within a band, rows of racks
    # alternate with aisles. A 2 m apron along the walls is the way round.
    apron_x, apron_y = _cells(2.0, res), _cells(2.0, res)
    x = apron_x
    while True:
        length = _cells(float(rng.uniform(6.0, 18.0)), res)
        if x + length > w - apron_x:
            break
        y = apron_y
        while True:
            depth = _cells(float(rng.uniform(1.0, 1.2)), res)
            if y + depth > h - apron_y:
                break
            b[y : y + depth, x : x + length] = True
            y += depth + _cells(float(rng.uniform(1.6, 3.0)), res)
        x += length + _cells(float(rng.uniform(2.5, 4.0)), res)
    return b


def _pick(
    clear: BoolGrid, xs_share: tuple[float, float], north: bool, rng: np.random.Generator
) -> tuple[int, int] | None:
    """A random cell of ``clear`` whose column lies in the ``xs_share`` of the map's width and
    whose row lies in its north (or south) 40%."""
    ys, xs = np.nonzero(clear)
    h, w = clear.shape
    inside = (xs >= xs_share[0] * w) & (xs < xs_share[1] * w)
    inside &= ys < 0.4 * h if north else ys >= 0.6 * h
    if not inside.any():
        return None
    k = int(rng.choice(np.nonzero(inside)[0]))
    return int(xs[k]), int(ys[k])


def generate_indoor_map(
    kind: IndoorKind,
    seed: int,  # >= 0
    resolution: float,  # [m/cell]
    clear: float = 0.6,  # [m] start and goal at least this far from any obstacle
) -> IndoorMap:
    """A rooms or warehouse map with a start in its south-west and a goal in its north-east,
    joined by a 4-connected path of cells a robot of radius DOOR_ROBOT may stand in (by the
    stack's obstacle-distance rule, common.clearance.obstacle_distance, as the inflation)."""
    if kind not in ("rooms", "warehouse"):
        raise ValueError(f"kind must be rooms or warehouse, got {kind!r}")
    if not (math.isfinite(resolution) and 0.05 <= resolution <= 1.0):
        raise ValueError(f"resolution must lie in [0.05, 1] m/cell, got {resolution!r}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    if not (math.isfinite(clear) and clear > 0.0):  # at 0 a blocked cell (distance 0) would do
        raise ValueError(f"clear must be a distance > 0 m, got {clear!r}")
    for attempt in range(100):
        rng = np.random.default_rng([seed, attempt, round(resolution * 1000)])
        b = _rooms(rng, resolution) if kind == "rooms" else _warehouse(rng, resolution)
        dist = obstacle_distance(b, resolution)
        start = _pick(dist >= clear, (0.0, 0.25), False, rng)
        goal = _pick(dist >= clear, (0.65, 1.0), True, rng)
        if start is None or goal is None:
            continue
        labels, _ = ndimage.label(dist > DOOR_ROBOT)
        a, c = labels[start[1], start[0]], labels[goal[1], goal[0]]
        if a == 0 or a != c:
            continue
        grid = OccupancyGrid(b, resolution, source=f"generated:{kind}:{resolution}:{seed}")
        return IndoorMap(grid, start, goal, kind, seed)
    raise RuntimeError(f"no {kind} map with a joined start and goal for seed {seed}")
