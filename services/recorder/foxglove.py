"""Our messages as Foxglove's well-known JSON messages, for the recorder's view channels. Pure.

Each function returns the JSON object of one Foxglove message (the field names and layout of
foxglove-sdk's JSON schemas, ``foxglove.<Type>``), so the Foxglove app draws a recording in its
3D panel without knowing our types. Frames: ``map`` (ENU, our world frame) and ``base_link``
(FLU, the robot's body), related by :func:`frame_transform` of the pose. Timestamps are the
messages' own stamps. Planar: z = 0, rotations about z only.

:data:`VIEWS` says which view channels each topic gets.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from common.messages import MapMsg, PathMsg, PoseStamped, Scan, TrackedObstacles

MAP_FRAME = "map"
BASE_FRAME = "base_link"
OCCUPIED = 100  # [-] a blocked cell's value in the grid (free is 0), as ROS occupancy grids
UINT8 = 1  # foxglove.NumericType
LINE_STRIP = 0  # foxglove.LineType
DELETE_ALL = 1  # foxglove.SceneEntityDeletionType
PATH_COLOR = (0.1, 0.6, 1.0, 1.0)  # [-] RGBA
KEY_POINT_COLOR = (1.0, 0.0, 0.0, 1.0)  # red, as in the paper's figures
OBSTACLE_COLOR = (1.0, 0.55, 0.0, 0.8)
ROBOT_COLOR = (0.2, 0.8, 0.2, 0.8)
KEY_POINT_SIZE = 0.2  # [m] diameter of a key point's sphere
PATH_WIDTH = 0.05  # [m]
DISC_HEIGHT = 0.1  # [m] of the cylinders drawn for discs

Doc = dict[str, Any]


def timestamp(t: float) -> Doc:
    """[s] as foxglove's {sec, nsec}."""
    ns = max(0, round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def quaternion(yaw: float) -> Doc:
    """A rotation by ``yaw`` [rad] about z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def pose(x: float, y: float, yaw: float = 0.0) -> Doc:
    return {"position": {"x": x, "y": y, "z": 0.0}, "orientation": quaternion(yaw)}


def color(rgba: tuple[float, float, float, float]) -> Doc:
    return {"r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3]}


def grid(msg: MapMsg) -> Doc:
    """foxglove.Grid: the occupancy grid in the map frame, 0 free / 100 blocked. Foxglove's
    rows start at the grid's origin (y up), ours at the top, so the rows are reversed."""
    cells = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.width)
    data = (cells[::-1] * OCCUPIED).astype(np.uint8).tobytes()
    return {
        "timestamp": timestamp(msg.header.stamp),
        "frame_id": MAP_FRAME,
        "pose": pose(msg.origin[0], msg.origin[1]),
        "column_count": msg.width,
        "cell_size": {"x": msg.resolution, "y": msg.resolution},
        "row_stride": msg.width,
        "cell_stride": 1,
        "fields": [{"name": "occupancy", "offset": 0, "type": UINT8}],
        "data": base64.b64encode(data).decode("ascii"),
    }


def laser_scan(msg: Scan) -> Doc:
    """foxglove.LaserScan in the body frame (beam i at start_angle + i * step)."""
    n = len(msg.ranges)
    end = msg.angle_min + (n - 1) * msg.angle_increment if n else msg.angle_min
    return {
        "timestamp": timestamp(msg.header.stamp),
        "frame_id": BASE_FRAME,
        "pose": pose(0.0, 0.0),
        "start_angle": msg.angle_min,
        "end_angle": end,
        "ranges": [float(r) for r in msg.ranges],
        "intensities": [],
    }


def pose_in_frame(msg: PoseStamped) -> Doc:
    """foxglove.PoseInFrame: the robot's pose in the map frame."""
    p = msg.pose
    return {
        "timestamp": timestamp(msg.header.stamp),
        "frame_id": MAP_FRAME,
        "pose": pose(p.x, p.y, p.yaw),
    }


def frame_transform(msg: PoseStamped) -> Doc:
    """foxglove.FrameTransform map -> base_link at the pose's stamp."""
    p = msg.pose
    return {
        "timestamp": timestamp(msg.header.stamp),
        "parent_frame_id": MAP_FRAME,
        "child_frame_id": BASE_FRAME,
        "translation": {"x": p.x, "y": p.y, "z": 0.0},
        "rotation": quaternion(p.yaw),
    }


def _entity(t: float, eid: str, **parts: list[Doc]) -> Doc:
    doc: Doc = {
        "timestamp": timestamp(t),
        "frame_id": MAP_FRAME,
        "id": eid,
        "lifetime": {"sec": 0, "nsec": 0},  # until replaced
        "frame_locked": False,
        "metadata": [],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        doc[kind] = parts.get(kind, [])
    doc["models"] = []
    return doc


def _disc(x: float, y: float, radius: float, rgba: tuple[float, float, float, float]) -> Doc:
    d = 2 * radius
    return {
        "pose": pose(x, y),
        "size": {"x": d, "y": d, "z": DISC_HEIGHT},
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": color(rgba),
    }


def _update(t: float, entities: list[Doc], replace_all: bool) -> Doc:
    deletions = [{"timestamp": timestamp(t), "type": DELETE_ALL, "id": ""}] if replace_all else []
    return {"deletions": deletions, "entities": entities}


def path_scene(msg: PathMsg) -> Doc:
    """foxglove.SceneUpdate: the global path as a line and its key points as red spheres."""
    t = msg.header.stamp
    points = [{"x": float(x), "y": float(y), "z": 0.0} for x, y in msg.poses]
    line = {
        "type": LINE_STRIP,
        "pose": pose(0.0, 0.0),
        "thickness": PATH_WIDTH,
        "scale_invariant": False,
        "points": points,
        "color": color(PATH_COLOR),
        "colors": [],
        "indices": [],
    }
    size = {"x": KEY_POINT_SIZE, "y": KEY_POINT_SIZE, "z": KEY_POINT_SIZE}
    spheres = [
        {"pose": pose(float(x), float(y)), "size": size, "color": color(KEY_POINT_COLOR)}
        for x, y in msg.key_points
    ]
    return _update(
        t, [_entity(t, "path", lines=[line]), _entity(t, "key_points", spheres=spheres)], False
    )


def obstacles_scene(msg: TrackedObstacles) -> Doc:
    """foxglove.SceneUpdate: every tracked mover as a disc (the previous ones deleted)."""
    t = msg.header.stamp
    entities = [
        _entity(t, f"obstacle/{o.id}", cylinders=[_disc(o.x, o.y, o.radius, OBSTACLE_COLOR)])
        for o in msg.obstacles
    ]
    return _update(t, entities, True)


def robot_scene(msg: PoseStamped, radius: float) -> Doc:
    """foxglove.SceneUpdate: the robot's disc of ``radius`` [m] at its pose."""
    t, p = msg.header.stamp, msg.pose
    return _update(
        t, [_entity(t, "robot", cylinders=[_disc(p.x, p.y, radius, ROBOT_COLOR)])], False
    )


@dataclass(frozen=True)
class View:
    """One view channel of a topic: its channel name, Foxglove type and conversion."""

    channel: str
    schema: str  # foxglove.<Type>
    convert: Callable[[Any, float], Doc]  # (message, robot radius [m]) -> the JSON object


VIEWS: dict[str, tuple[View, ...]] = {
    "map": (View("view/map", "foxglove.Grid", lambda m, _r: grid(m)),),
    "scan": (View("view/scan", "foxglove.LaserScan", lambda m, _r: laser_scan(m)),),
    "pose": (
        View("view/pose", "foxglove.PoseInFrame", lambda m, _r: pose_in_frame(m)),
        View("view/tf", "foxglove.FrameTransform", lambda m, _r: frame_transform(m)),
        View("view/robot", "foxglove.SceneUpdate", robot_scene),
    ),
    "path": (View("view/path", "foxglove.SceneUpdate", lambda m, _r: path_scene(m)),),
    "obstacles": (
        View("view/obstacles", "foxglove.SceneUpdate", lambda m, _r: obstacles_scene(m)),
    ),
}
"""Registry topic name -> its view channels."""


def schema_stub(name: str) -> dict[str, Any]:
    """The schema registered for a view channel: Foxglove picks the well-known type by the
    schema's name; the full schemas are foxglove-sdk's (tests validate against them)."""
    return {"title": name, "type": "object", "$comment": "Foxglove's well-known schema " + name}
