"""Scan geometry on plain data: where each beam of a planar range scan ends in the world."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]


def beam_ends(
    x: float,
    y: float,
    yaw: float,
    angle_min: float,
    angle_increment: float,
    ranges: npt.NDArray[np.floating],
    range_max: float,
) -> tuple[F64, npt.NDArray[np.bool_]]:
    """Every beam's (n, 2) ENU end point [m] (its hit, or its range's end) of a scan taken at
    pose (x [m], y [m], yaw [rad]), beam i at ``angle_min + i * angle_increment`` [rad] in the
    body frame (FLU), and which beams hit something (range below ``range_max`` [m])."""
    r = np.asarray(ranges)
    r64 = r.astype(np.float64)
    angles = yaw + angle_min + angle_increment * np.arange(r64.shape[0])
    ends: F64 = np.column_stack((x + r64 * np.cos(angles), y + r64 * np.sin(angles))).reshape(-1, 2)
    # compare in the ranges' own precision: a float32 no-return reads float32(range_max)
    return ends, r < r.dtype.type(range_max)
