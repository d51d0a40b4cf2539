"""Telling the scan hits on tracked moving obstacles from the static ones.

A tracked mover is :class:`common.messages.TrackedObstacle` everywhere (the sim's tracker, the
bus, the planners): a disc now and its velocity, which the planners assume constant. Shared by
the map server (hits on a mover never mark the map), the key-point manager (nor block the path)
and the local planner (which avoids movers by their predicted motion instead).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from common.messages import TrackedObstacle


def static_points(
    points: npt.NDArray[np.float64], moving: list[TrackedObstacle], margin: float = 0.15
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
