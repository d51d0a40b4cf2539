"""An inflation cost for the global planner, as Nav2's inflation layer gives its planners.

The paper plans for a point: its safety distance D_st keeps a segment off blocked cells'
squares and nothing more, so key points and shortcuts sit a few centimetres from corners that
a robot of radius r cannot reach. Inflation makes the plan robot-sized:

* **lethal** cells, whose centre is within the robot's radius of an obstacle, are blocked for
  the search and for redundant-node removal: the robot's centre cannot be there;
* beyond the radius a cost ``exp(-cost_scaling * (d - radius))`` in (0, 1] decays with the
  distance ``d`` up to ``radius + spread`` and is 0 farther out. The search pays
  ``step * (1 + cost_weight * cost)`` to enter a cell, so a path keeps off walls wherever the
  passage allows and takes a narrow door through its middle (the cheapest cells there).

The distance of a cell is common.clearance.obstacle_distance, the stack's one rule: its centre's
distance to the nearest blocked cell's centre minus half a cell diagonal, a lower bound on the
distance from the cell centre to any blocked square, so a cell that counts as clear of the
radius is clear. (Nav2 measures between cell centres, which is up to half a cell optimistic.)
Off the map counts as blocked, as for the search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from common.clearance import obstacle_distance


@dataclass(frozen=True)
class Inflation:
    """How a robot-sized plan keeps off obstacles; the radius is the robot profile's.
    These defaults are the only defaults."""

    spread: float = 0.75  # [m] beyond the radius, where the cost falls to 0
    cost_scaling: float = 3.0  # [1/m] exponential decay of the cost beyond the radius
    cost_weight: float = 3.0  # [-] a step onto a cell of cost c costs (1 + weight * c) steps
    margin: float = 0.3  # [m] beyond the radius: a shortcut may come this near an obstacle

    def __post_init__(self) -> None:
        for name in ("spread", "cost_scaling", "cost_weight", "margin"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"inflation.{name} must be a number >= 0, got {value!r}")

    @property
    def margin_cost(self) -> float:
        """[-] The cost at ``margin`` beyond the radius (0 beyond the spread)."""
        return math.exp(-self.cost_scaling * self.margin) if self.margin <= self.spread else 0.0


@dataclass(frozen=True)
class CostMap:
    """Per-cell inflation of one grid, (height, width) like ``OccupancyGrid.blocked``."""

    distance: npt.NDArray[np.float64]  # [m] lower bound to the nearest blocked square; 0 on one
    lethal: npt.NDArray[np.bool_]  # blocked, or the robot's centre would touch an obstacle
    cost: npt.NDArray[np.float64]  # [-] 1 on lethal cells, decaying to 0 at radius + spread


def inflate(
    blocked: npt.NDArray[np.bool_], resolution: float, radius: float, params: Inflation
) -> CostMap:
    """The lethal cells and the cost of every cell of a grid of ``resolution`` [m/cell], for a
    robot of ``radius`` [m]."""
    if not (math.isfinite(radius) and radius >= 0.0):
        raise ValueError(f"radius must be a number >= 0 m, got {radius!r}")
    d = obstacle_distance(blocked, resolution)
    lethal = blocked | (d <= radius)
    cost = np.where(d <= radius + params.spread, np.exp(-params.cost_scaling * (d - radius)), 0.0)
    cost = np.minimum(cost, 1.0)
    cost[lethal] = 1.0
    return CostMap(d, lethal, cost)
