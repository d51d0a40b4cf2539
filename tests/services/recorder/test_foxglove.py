"""Our messages as Foxglove's well-known JSON messages (services/recorder/foxglove.py): exact
values, and valid against foxglove-sdk's schemas."""

from __future__ import annotations

import base64
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from common import messages as m
from services.recorder import foxglove as fx

H = m.Header(12.25, 7)
STAMP = {"sec": 12, "nsec": 250_000_000}


def test_timestamp_and_quaternion() -> None:
    assert fx.timestamp(12.25) == STAMP
    assert fx.timestamp(0.0) == {"sec": 0, "nsec": 0}
    assert fx.timestamp(1.9999999999) == {"sec": 2, "nsec": 0}
    q = fx.quaternion(math.pi / 2)
    assert q == {"x": 0.0, "y": 0.0, "z": math.sin(math.pi / 4), "w": math.cos(math.pi / 4)}


def test_grid_rows_flipped_to_start_at_the_origin(foxglove: Callable[[Any, str], None]) -> None:
    # 3 wide, 2 tall; our row 0 is the top: (0,0) top-left blocked, (2,1) bottom-right blocked
    msg = m.MapMsg(H, 3, 2, 0.5, (-1.0, 2.0), bytes([1, 0, 0, 0, 0, 1]), 4)
    doc = fx.grid(msg)
    assert doc == {
        "timestamp": STAMP,
        "frame_id": "map",
        "pose": {
            "position": {"x": -1.0, "y": 2.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        },
        "column_count": 3,
        "cell_size": {"x": 0.5, "y": 0.5},
        "row_stride": 3,
        "cell_stride": 1,
        "fields": [{"name": "occupancy", "offset": 0, "type": 1}],
        "data": base64.b64encode(bytes([0, 0, 100, 100, 0, 0])).decode(),
    }
    foxglove(doc, "foxglove.Grid")


def test_laser_scan_angles_and_ranges(foxglove: Callable[[Any, str], None]) -> None:
    ranges = np.array([1.0, 2.5, 8.0], dtype=np.float32)
    doc = fx.laser_scan(m.Scan(H, -0.5, 0.25, 8.0, ranges))
    assert doc["frame_id"] == "base_link"
    assert (doc["start_angle"], doc["end_angle"]) == (-0.5, 0.0)
    assert doc["ranges"] == [1.0, 2.5, 8.0]
    assert doc["intensities"] == []
    assert doc["timestamp"] == STAMP
    foxglove(doc, "foxglove.LaserScan")


def test_pose_and_transform(foxglove: Callable[[Any, str], None]) -> None:
    ps = m.PoseStamped(H, m.Pose2D(3.0, -2.0, math.pi))
    doc = fx.pose_in_frame(ps)
    assert doc["frame_id"] == "map"
    assert doc["pose"]["position"] == {"x": 3.0, "y": -2.0, "z": 0.0}
    assert doc["pose"]["orientation"]["z"] == 1.0
    foxglove(doc, "foxglove.PoseInFrame")
    tf = fx.frame_transform(ps)
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("map", "base_link")
    assert tf["translation"] == {"x": 3.0, "y": -2.0, "z": 0.0}
    assert tf["rotation"] == fx.quaternion(math.pi)
    foxglove(tf, "foxglove.FrameTransform")


def test_path_scene_line_and_red_key_points(foxglove: Callable[[Any, str], None]) -> None:
    poses = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    keys = np.array([[0.0, 0.0], [1.0, 2.0]])
    doc = fx.path_scene(m.PathMsg(H, poses, keys, 3, 9))
    assert doc["deletions"] == []
    path, kp = doc["entities"]
    assert path["id"] == "path"
    (line,) = path["lines"]
    assert line["points"] == [
        {"x": 0.0, "y": 0.0, "z": 0.0},
        {"x": 1.0, "y": 0.0, "z": 0.0},
        {"x": 1.0, "y": 2.0, "z": 0.0},
    ]
    assert kp["id"] == "key_points"
    assert [s["pose"]["position"] for s in kp["spheres"]] == [
        {"x": 0.0, "y": 0.0, "z": 0.0},
        {"x": 1.0, "y": 2.0, "z": 0.0},
    ]
    assert all(s["color"] == {"r": 1.0, "g": 0.0, "b": 0.0, "a": 1.0} for s in kp["spheres"])
    foxglove(doc, "foxglove.SceneUpdate")


def test_obstacles_replace_the_previous_ones_and_the_robot_disc(
    foxglove: Callable[[Any, str], None],
) -> None:
    obs = m.TrackedObstacles(H, (m.TrackedObstacle(4, 1.0, 2.0, 0.5, 0.0, 0.3),))
    doc = fx.obstacles_scene(obs)
    assert doc["deletions"] == [{"timestamp": STAMP, "type": 1, "id": ""}]
    (e,) = doc["entities"]
    assert e["id"] == "obstacle/4"
    (c,) = e["cylinders"]
    assert c["pose"]["position"] == {"x": 1.0, "y": 2.0, "z": 0.0}
    assert c["size"] == {"x": 0.6, "y": 0.6, "z": fx.DISC_HEIGHT}
    foxglove(doc, "foxglove.SceneUpdate")
    foxglove(fx.obstacles_scene(m.TrackedObstacles(H, ())), "foxglove.SceneUpdate")
    robot = fx.robot_scene(m.PoseStamped(H, m.Pose2D(5.0, 6.0, 0.0)), 0.25)
    (r,) = robot["entities"]
    assert r["id"] == "robot"
    assert r["cylinders"][0]["size"] == {"x": 0.5, "y": 0.5, "z": fx.DISC_HEIGHT}
    assert r["cylinders"][0]["pose"]["position"] == {"x": 5.0, "y": 6.0, "z": 0.0}
    foxglove(robot, "foxglove.SceneUpdate")


def test_every_view_names_a_foxglove_schema_that_exists() -> None:
    for views in fx.VIEWS.values():
        for v in views:
            assert v.channel.startswith("view/")
            assert v.schema.startswith("foxglove.")
            assert fx.schema_stub(v.schema)["title"] == v.schema
