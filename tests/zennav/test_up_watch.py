"""What `zennav up` makes of what it hears: the speed on the progress line, the start-up."""

from __future__ import annotations

import time

from common.messages import Header, VehicleStatus
from zennav.goal_client import STALE_POSE, Heard
from zennav.up_cmd import StartUp


def test_the_speed_is_over_the_last_second_and_unknown_once_the_poses_stop() -> None:
    watch = Heard()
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


def vehicle(link: str, stage: str) -> VehicleStatus:
    return VehicleStatus(Header(0.0, 1), link, None, "tcp:127.0.0.1:5760", "", 0, -1, None,
                         None, 0, 0, 0, 0, 0.0, 0.0, "", "", stage)  # fmt: skip


def test_the_start_up_is_timed_from_ups_start_heard_driving_and_moved() -> None:
    s = StartUp(100.0)
    s.on_vehicle(vehicle("down", "no_link"), 101.0)
    s.on_pose(1.5, 1.5, 101.0)  # a pose before the link counts as the start
    s.on_vehicle(vehicle("up", "booting"), 102.5)
    s.on_vehicle(vehicle("up", "arming"), 140.0)
    s.on_vehicle(vehicle("up", "driving"), 147.75)
    s.on_vehicle(vehicle("up", "driving"), 150.0)
    s.on_pose(1.52, 1.52, 148.0)  # 2.8 cm: not yet
    s.on_pose(1.54, 1.54, 149.25)  # 5.7 cm
    s.on_pose(3.0, 3.0, 155.0)
    assert s.summary() == {"heard_s": 2.5, "driving_s": 47.75, "first_motion_s": 49.25}
    assert StartUp(0.0).summary() == {"heard_s": None, "driving_s": None, "first_motion_s": None}
