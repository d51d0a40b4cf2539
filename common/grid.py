"""The one occupancy-grid type every planner uses.

Cells are addressed as Moving AI and image files do: ``x`` is the column, ``y`` the row, and
(0, 0) is the top-left cell. The world frame is ENU (REP-103): metres, x east, y north, so the
map's *bottom* row sits at ``origin_y`` and row 0 at the top, exactly as ROS map_server
places an image (its ``origin`` is the pose of the lower-left pixel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

BoolGrid = npt.NDArray[np.bool_]


class GridError(ValueError):
    """A grid was built from inconsistent data."""


@dataclass(frozen=True, eq=False)  # eq on arrays is ambiguous: compare .blocked explicitly
class OccupancyGrid:
    """A 2-D grid of blocked cells with its place in the world."""

    blocked: BoolGrid  # (height, width), True = blocked; row 0 is the top row
    resolution: float = 1.0  # [m/cell] side length of one square cell
    origin: tuple[float, float] = (0.0, 0.0)  # [m] ENU position of the bottom-left cell's corner
    source: str = field(default="", compare=False)  # where it came from, for messages

    def __post_init__(self) -> None:
        # A private read-only copy: the caller's array stays writable and cannot change ours.
        b = np.array(self.blocked, dtype=np.bool_, copy=True, order="C")
        if b.ndim != 2 or b.shape[0] < 1 or b.shape[1] < 1:
            raise GridError(f"occupancy grid must be a non-empty 2-D array, got shape {b.shape}")
        b.setflags(write=False)
        object.__setattr__(self, "blocked", b)
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise GridError(
                f"resolution must be a positive number of m/cell, got {self.resolution}"
            )
        ox, oy = (float(v) for v in self.origin)
        if not (np.isfinite(ox) and np.isfinite(oy)):
            raise GridError(f"origin must be finite, got {self.origin}")
        far = (ox + b.shape[1] * self.resolution, oy + b.shape[0] * self.resolution)
        if not (math.isfinite(far[0]) and math.isfinite(far[1])):
            raise GridError(
                f"the map's far corner is not finite (origin {self.origin}, resolution "
                f"{self.resolution} m/cell, {b.shape[1]} x {b.shape[0]} cells)"
            )
        object.__setattr__(self, "origin", (ox, oy))

    @property
    def height(self) -> int:
        """Rows [cells]."""
        return int(self.blocked.shape[0])

    @property
    def width(self) -> int:
        """Columns [cells]."""
        return int(self.blocked.shape[1])

    @property
    def obstacle_rate(self) -> float:
        """Share of blocked cells in the whole map [0..1]."""
        return float(self.blocked.mean())

    def in_bounds(self, x: int, y: int) -> bool:
        return 0 <= x < self.width and 0 <= y < self.height

    def is_blocked(self, x: int, y: int) -> bool:
        """Off-map cells count as blocked: the robot may not leave the map."""
        return not self.in_bounds(x, y) or bool(self.blocked[y, x])

    def cell_to_world(self, x: float, y: float) -> tuple[float, float]:
        """Centre of cell (x=column, y=row) in the ENU world frame [m].

        Fractional cells are allowed (a key point between centres stays exact).
        """
        wx = self.origin[0] + (x + 0.5) * self.resolution
        wy = self.origin[1] + (self.height - 1 - y + 0.5) * self.resolution
        return wx, wy

    def world_to_cell(self, wx: float, wy: float) -> tuple[int, int]:
        """The cell (x=column, y=row) that contains the world point [m]; may lie off the map."""
        x = int(np.floor((wx - self.origin[0]) / self.resolution))
        y = self.height - 1 - int(np.floor((wy - self.origin[1]) / self.resolution))
        return x, y

    def world_to_cells(self, points: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
        """:meth:`world_to_cell` for (k, 2) world points [m]: (k, 2) rows of (x, y) cells."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.empty(pts.shape, dtype=np.int64)
        out[:, 0] = np.floor((pts[:, 0] - self.origin[0]) / self.resolution)
        out[:, 1] = self.height - 1 - np.floor((pts[:, 1] - self.origin[1]) / self.resolution)
        return out

    def with_blocked(self, blocked: BoolGrid) -> OccupancyGrid:
        """The same placement with other cells blocked (e.g. an obstacle layer added)."""
        if blocked.shape != self.blocked.shape:
            raise GridError(f"shape {blocked.shape} does not match the grid's {self.blocked.shape}")
        return OccupancyGrid(blocked, self.resolution, self.origin, self.source)
