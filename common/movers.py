"""Moving obstacles as the planners see them, and telling their scan hits from static ones.

Shared by the map server (hits on a mover never mark the map), the key-point manager (nor block
the path) and the local planner (which avoids movers by their predicted motion instead).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class MovingObstacleEstimate:
    """A tracked moving obstacle: its disc now and its velocity, assumed constant."""

    x: float  # [m] ENU
    y: float  # [m]
    vx: float  # [m/s]
    vy: float  # [m/s]
    radius: float  # [m]


def static_points(
    points: npt.NDArray[np.float64], moving: list[MovingObstacleEstimate], margin: float = 0.15
) -> npt.NDArray[np.float64]:
    """The scan points not on any tracked moving obstacle's disc (+ ``margin`` [m])."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not moving or pts.shape[0] == 0:
        return pts
    keep = np.ones(pts.shape[0], dtype=np.bool_)
    for o in moving:
        d2 = (pts[:, 0] - o.x) ** 2 + (pts[:, 1] - o.y) ** 2
        keep &= d2 > (o.radius + margin) ** 2
    return pts[keep]
