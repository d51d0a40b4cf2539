"""What `zennav up` makes of what it hears: the speed on the progress line."""

from __future__ import annotations

import time

from zennav.up_cmd import STALE_POSE, Watch


def test_the_speed_is_over_the_last_second_and_unknown_once_the_poses_stop() -> None:
    watch = Watch()
    assert watch.speed() is None  # no pose yet
    for i in range(11):  # 1 m/s east over 1 s of stamps
        watch.poses.append((0.1 * i, 0.1 * i, 0.0))
    watch.pose_at = time.monotonic()
    assert watch.speed() == 1.0
    watch.pose_at = time.monotonic() - STALE_POSE - 0.1  # a sim that stopped at the goal
    assert watch.speed() is None  # not the last second's 1.00 m/s
    watch.poses[:] = [(5.0, 2.0, 2.0), (5.5, 2.0, 2.0)]
    watch.pose_at = time.monotonic()
    assert watch.speed() == 0.0
