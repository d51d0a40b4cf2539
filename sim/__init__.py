"""The kinematic world the navigation stack is tested in: obstacles, sensors and the world."""

from sim.obstacles import (
    ConstantVelocityMotion,
    Motion,
    MovingObstacle,
    UnknownObstacle,
    WaypointMotion,
    discs_at,
    map_bounds,
    rasterize_unknown,
    true_grid,
)
from sim.sensors import RangeScanner, Tracker
from sim.world import RunOver, StepResult, World, WorldError

__all__ = [
    "ConstantVelocityMotion",
    "Motion",
    "MovingObstacle",
    "RangeScanner",
    "RunOver",
    "StepResult",
    "Tracker",
    "UnknownObstacle",
    "WaypointMotion",
    "World",
    "WorldError",
    "discs_at",
    "map_bounds",
    "rasterize_unknown",
    "true_grid",
]
