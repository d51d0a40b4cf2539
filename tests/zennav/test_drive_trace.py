"""DriveTrace's cross-track error: each pose against the newest path's key points."""

from __future__ import annotations

from common.messages import Header, PathMsg, Pose2D, PoseStamped
from zennav.drive_figure import DriveTrace


def pose(x: float, y: float, seq: int) -> PoseStamped:
    return PoseStamped(Header(0.1 * seq, seq), Pose2D(x, y, 0.0))


def test_the_cross_track_error_is_measured_against_the_newest_path() -> None:
    trace = DriveTrace()
    trace.on_pose(pose(0.0, 5.0, 1))  # before any path: not counted
    assert trace.cross_track() is None
    kp = [[0.0, 0.0], [10.0, 0.0]]
    trace.on_path(PathMsg(Header(0.0, 1), kp, kp, 1, 1))
    for i, y in enumerate([0.0, 0.5, 1.0, 0.5]):
        trace.on_pose(pose(2.0 * i, y, i + 2))
    assert trace.cross_track() == {"max_m": 1.0, "p95_m": 0.925, "mean_m": 0.5}
    kp2 = [[6.0, 1.0], [10.0, 1.0]]  # a new plan from where the robot is
    trace.on_path(PathMsg(Header(0.0, 2), kp2, kp2, 1, 1))
    trace.on_pose(pose(8.0, 1.0, 9))
    got = trace.cross_track()
    assert got is not None
    assert got["max_m"] == 1.0
    assert got["mean_m"] == 0.4  # (0 + 0.5 + 1 + 0.5 + 0) / 5
