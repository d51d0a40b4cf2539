"""The scene: our messages in, the view's shapes out (exact positions, no rerun)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common import messages as m
from services.rerun_sink.scene import Arrows, Grid, Points, Scalar, Scene, Strips, score_colors


def shapes(scene: Scene, topic: str, msg: m.Message, received: float = 0.0) -> dict[str, object]:
    frame = scene.frame(topic, msg, received)
    assert frame is not None
    return {s.path: s for s in frame.shapes}


def pose(t: float, x: float, y: float, yaw: float) -> m.PoseStamped:
    return m.PoseStamped(m.Header(t, 1), m.Pose2D(x, y, yaw))


def test_the_robot_is_a_disc_of_its_radius_with_its_heading() -> None:
    out = shapes(Scene(robot_radius=0.25), "pose", pose(3.0, 1.0, 2.0, math.pi / 2))
    disc = out["world/robot"]
    assert isinstance(disc, Points)
    assert disc.positions.tolist() == [[1.0, 2.0]]
    assert disc.radii.tolist() == [0.25]
    arrow = out["world/robot/heading"]
    assert isinstance(arrow, Arrows)
    assert arrow.vectors[0] == pytest.approx([0.0, 0.5])


def test_the_scan_is_placed_at_the_pose_before_it_and_only_hits_are_drawn() -> None:
    scene = Scene(0.25)
    assert scene.frame("scan", m.Scan(m.Header(0.0, 1), 0.0, 0.5, 5.0, [1.0]), 0.0) is None
    scene.frame("pose", pose(1.0, 1.0, 1.0, 0.0), 1.0)
    scan = m.Scan(m.Header(1.0, 1), -math.pi / 2, math.pi / 2, 5.0, [2.0, 5.0, 1.0])
    out = shapes(scene, "scan", scan, 1.01)
    pts = out["world/scan"]
    assert isinstance(pts, Points)
    assert pts.positions == pytest.approx(np.array([[1.0, -1.0], [1.0, 2.0]]))  # no return at 0


def test_the_map_is_its_grid_and_the_path_has_red_key_points() -> None:
    blocked = np.zeros((2, 3), dtype=np.uint8)
    blocked[0, 2] = 1
    msg = m.MapMsg(m.Header(0.0, 1), 3, 2, 0.5, (1.0, -1.0), blocked.tobytes(), 4)
    grid = shapes(Scene(0.2), "map", msg)["world/map"]
    assert isinstance(grid, Grid)
    assert grid.blocked.tolist() == [[False, False, True], [False, False, False]]
    assert (grid.resolution, grid.origin) == (0.5, (1.0, -1.0))
    path = m.PathMsg(
        m.Header(1.0, 1), [[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]], [[0.0, 0.0], [2.0, 1.0]]
    )
    out = shapes(Scene(0.2), "path", path)
    line = out["world/path"]
    assert isinstance(line, Strips)
    assert line.strips[0].tolist() == [[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]]
    kp = out["world/path/key_points"]
    assert isinstance(kp, Points)
    assert kp.positions.tolist() == [[0.0, 0.0], [2.0, 1.0]]
    assert kp.colors == ((230, 30, 30, 255),)


def test_movers_keep_bounded_trails() -> None:
    scene = Scene(0.2, trail=3, max_trails=1)
    for i in range(5):
        obs = (m.TrackedObstacle(7, float(i), 0.0, 1.0, 0.0, 0.3),)
        out = shapes(scene, "obstacles", m.TrackedObstacles(m.Header(float(i), i + 1), obs))
    trails = out["world/obstacles/trails"]
    assert isinstance(trails, Strips)
    assert [s.tolist() for s in trails.strips] == [[[2.0, 0.0], [3.0, 0.0], [4.0, 0.0]]]
    other = (m.TrackedObstacle(8, 9.0, 9.0, 0.0, 0.0, 0.3),)
    out = shapes(scene, "obstacles", m.TrackedObstacles(m.Header(6.0, 6), other))
    trails = out["world/obstacles/trails"]
    assert isinstance(trails, Strips)
    assert [s.tolist() for s in trails.strips] == [[[9.0, 9.0]]]  # mover 7 forgotten (max 1)


def test_candidates_are_the_admissible_rollouts_coloured_by_score_and_the_best() -> None:
    traj = np.zeros((3, 2, 2), dtype=np.float32)
    traj[:, 1, 0] = [1.0, 2.0, 3.0]
    msg = m.Candidates(m.Header(0.5, 1), traj, [0.2, 0.9, 0.0], [1, 1, 0], 1)
    out = shapes(Scene(0.2), "candidates", msg)
    cands = out["world/candidates"]
    assert isinstance(cands, Strips)
    assert len(cands.strips) == 2  # the inadmissible one is not drawn
    colors = np.asarray(cands.colors)
    assert colors.shape == (2, 4)
    assert colors[1, 0] > colors[0, 0]  # the higher score is the warmer colour
    best = out["world/candidates/best"]
    assert isinstance(best, Strips)
    assert best.strips[0].tolist() == [[0.0, 0.0], [2.0, 0.0]]
    assert score_colors(np.zeros(0)).shape == (0, 4)


def test_scalars_v_w_latency_plan_time_and_distance() -> None:
    scene = Scene(0.2)
    scene.frame("pose", pose(1.0, 0.0, 0.0, 0.0), 100.000)
    out = shapes(scene, "cmd_vel", m.Twist(m.Header(1.0, 1), 0.4, -0.1), 100.003)
    assert {k: v.value for k, v in out.items() if isinstance(v, Scalar)} == pytest.approx(
        {"plots/v": 0.4, "plots/w": -0.1, "plots/loop_latency_ms": 3.0}
    )
    assert scene.frame("odom", m.Twist(m.Header(1.0, 1), 0.4, -0.1), 1.0) is None
    res = m.PlanResult(m.Header(1.0, 1), "ok", "", 3.0, 10, 2.5, [[0.0, 0.0]])
    plan = shapes(scene, "plan_result", res)["plots/plan_ms"]
    assert isinstance(plan, Scalar)
    assert plan.value == 2.5
    outcome = m.SimOutcome(m.Header(2.0, 1), "running", "", 0.0, 0.0, 7.5, 0.2)
    dist = shapes(scene, "sim_outcome", outcome)["plots/distance_to_goal/straight"]
    assert isinstance(dist, Scalar)
    assert dist.value == 7.5


def test_a_message_the_view_does_not_show_gives_nothing() -> None:
    status = m.ServiceStatus(m.Header(0.0, 1), "x", 1, "h", "ready", 0.0, 0)
    assert Scene(0.2).frame("status", status, 0.0) is None
