"""services.map_server.node on the in-memory bus with a stepped sim clock: the map is served
from the start, scans paired with the pose nearest their stamp mark and clear the obstacle
layer, every change bumps the version."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.clock import SimClock
from common.config import ConfigError, build
from common.kinematics import RobotParams
from common.messages import (
    Header,
    MapMsg,
    Pose2D,
    PoseStamped,
    Scan,
    TrackedObstacle,
    TrackedObstacles,
)
from common.node import NodeContext
from common.topics import Topics
from services.map_server.config import MapServerConfig
from services.map_server.node import MapServerNode
from sim.sensors import RangeScanner

T = Topics()
# 10 x 10 cells of 1 m; one known wall cell at column 7, row 8 (y = 1.5)
GRID = ["." * 10] * 8 + [".......@..", "." * 10]
FREE = 6.0  # [m] range_max: no return


def map_file(tmp_path: Path) -> Path:
    """GRID as an ASCII map file (1 m cells, origin at 0, 0)."""
    p = tmp_path / "open.txt"
    p.write_text("".join(f"{row}\n" for row in GRID))
    return p


class Rig:
    """A map server, a sensor bus (pose and scan senders) and a viewer on one network."""

    def __init__(self, tmp_path: Path, **cfg: object) -> None:
        map_file(tmp_path)
        self.net = MemoryNetwork()
        self.clock = SimClock()
        config = build(
            MapServerConfig,
            {"map": "open.txt", "publish_period": 1.0, "republish_period": 1e6, **cfg},
        )
        ctx = NodeContext(
            "map_server",
            MemoryBus(self.net),
            T,
            self.clock,
            config,
            RobotParams(),
            "sim",
            tmp_path,
            logging.getLogger("test.map_server"),
        )
        self.sensors = MemoryBus(self.net)
        self.viewer = MemoryBus(self.net)
        self.published: list[MapMsg] = []
        self.viewer.subscribe(T.map, MapMsg, self.published.append)
        self.node = MapServerNode(ctx)
        self.node.start()
        self.seq = 0

    def at(self, t: float) -> None:
        self.clock.advance(t)

    def pose(self, stamp: float, x: float, y: float, yaw: float = 0.0) -> None:
        self.seq += 1
        self.sensors.publish(T.pose, PoseStamped(Header(stamp, self.seq), Pose2D(x, y, yaw)))

    def scan(self, stamp: float, ranges: list[float]) -> None:
        """Four beams: east, north, west, south (FLU, at yaw 0)."""
        self.seq += 1
        r = np.array(ranges, dtype=np.float32)
        self.sensors.publish(T.scan, Scan(Header(stamp, self.seq), 0.0, math.pi / 2, FREE, r))

    def served(self) -> MapMsg:
        msg = self.viewer.get(T.map, MapMsg, timeout=1.0)
        assert msg is not None
        return msg

    def sensed(self) -> set[tuple[int, int]]:
        """The (column, row) cells blocked in the served map but not in the known one."""
        blocked = self.served().to_grid().blocked & ~self.node.known.blocked
        return {(int(x), int(y)) for y, x in zip(*np.nonzero(blocked), strict=True)}


@pytest.fixture
def rig(tmp_path: Path) -> Rig:
    return Rig(tmp_path)


def test_the_map_is_published_and_served_at_start_with_version_0(rig: Rig) -> None:
    assert [m.version for m in rig.published] == [0]
    late = MemoryBus(rig.net)  # a late joiner asks for it
    msg = late.get(T.map, MapMsg, timeout=1.0)
    assert msg is not None
    assert msg.version == 0
    assert (msg.width, msg.height, msg.resolution, msg.origin) == (10, 10, 1.0, (0.0, 0.0))
    blocked = msg.to_grid().blocked
    assert blocked.sum() == 1
    assert blocked[8, 7]
    assert rig.node.waiting_for() == []


def test_a_served_map_uses_no_sequence_number(rig: Rig) -> None:
    """seq counts the publications on the key (a recorder finds gaps by it): the replies to
    late joiners carry the last one's and take none of their own."""
    assert rig.served().header.seq == rig.published[-1].header.seq == 1
    assert rig.served().header.seq == 1
    rig.node.publish()
    assert [m.header.seq for m in rig.published] == [1, 2]
    assert rig.served().header.seq == 2


def test_a_moving_ai_map_file(tmp_path: Path) -> None:
    (tmp_path / "tiny.map").write_text("type octile\nheight 2\nwidth 3\nmap\n.@.\n...\n")
    cfg = MapServerConfig(map="tiny.map")
    ctx = NodeContext("map_server", MemoryBus(), T, SimClock(), cfg, RobotParams(), "sim", tmp_path)
    node = MapServerNode(ctx)
    node.start()
    msg = node.bus.get(T.map, MapMsg, timeout=1.0)
    assert msg is not None
    assert msg.to_grid().blocked.tolist() == [[False, True, False], [False, False, False]]


def test_a_bad_map_file_is_a_config_error_naming_the_service(tmp_path: Path) -> None:
    (tmp_path / "bad.map").write_text("type octile\nheight 2\nwidth 3\nmap\n.x.\n...\n")
    ctx = NodeContext(
        "map_server",
        MemoryBus(),
        T,
        SimClock(),
        MapServerConfig(map="bad.map"),
        RobotParams(),
        "sim",
        tmp_path,
    )
    with pytest.raises(ConfigError) as info:
        MapServerNode(ctx)
    assert str(info.value).startswith("map_server: ")
    assert "bad.map" in str(info.value)
    assert "\n" not in str(info.value)


def test_a_map_file_is_required_and_a_scenario_is_no_map() -> None:
    with pytest.raises(ConfigError, match="map"):
        build(MapServerConfig, {}, where="map_server")
    with pytest.raises(ConfigError, match="unknown key 'scenario'"):
        build(MapServerConfig, {"map": "a.yaml", "scenario": "b.yaml"}, where="map_server")


def test_a_new_obstacle_is_marked_at_the_pose_of_the_scan_stamp(rig: Rig) -> None:
    rig.at(1.0)
    rig.pose(0.90, 1.5, 1.5)
    rig.pose(1.00, 1.5, 2.5)  # the newest pose: 1 m north (the scan is not from here)
    rig.scan(0.93, [2.0, FREE, FREE, FREE])  # a hit 2 m east of (1.5, 1.8): (3.5, 1.8)
    rig.node.tick()
    assert rig.node.detail == ""
    assert rig.sensed() == {(3, 8)}  # row 8 is 1 <= y < 2; placed at the newest pose: row 7
    assert rig.served().version == 1
    assert rig.node.version == 1
    assert [m.version for m in rig.published] == [0, 1]  # publish_period (1 s) since start
    assert rig.published[-1].to_grid().blocked[8, 3]


def test_the_same_hit_again_changes_nothing(rig: Rig) -> None:
    rig.at(1.0)
    rig.pose(1.0, 1.5, 1.5)
    rig.scan(1.0, [2.0, FREE, FREE, FREE])
    rig.node.tick()
    assert rig.served().version == 1
    rig.at(2.5)
    rig.pose(2.5, 1.5, 1.5)
    rig.scan(2.5, [2.0, FREE, FREE, FREE])
    rig.node.tick()
    assert rig.served().version == 1  # explained by the cell it marked
    assert [m.version for m in rig.published] == [0, 1]


def test_updates_go_out_at_most_every_publish_period(rig: Rig) -> None:
    rig.at(1.0)
    rig.pose(1.0, 1.5, 1.5)
    rig.scan(1.0, [2.0, FREE, FREE, FREE])
    rig.node.tick()
    assert [m.version for m in rig.published] == [0, 1]
    rig.at(1.5)
    rig.pose(1.5, 1.5, 1.5)
    rig.scan(1.5, [2.0, 3.0, FREE, FREE])  # and a hit north: (1.5, 4.5), row 5
    rig.node.tick()
    assert rig.served().version == 2  # get always answers with the newest layer ...
    assert [m.version for m in rig.published] == [0, 1]  # ... the topic waits
    rig.at(1.9)
    rig.node.tick()
    assert [m.version for m in rig.published] == [0, 1]
    rig.at(2.0)
    rig.node.tick()
    assert [m.version for m in rig.published] == [0, 1, 2]
    assert rig.sensed() == {(3, 8), (1, 5)}


def test_clearing_along_a_beam_frees_a_sensed_cell_but_never_a_known_one(rig: Rig) -> None:
    rig.at(1.0)
    rig.pose(1.0, 1.5, 1.5)
    rig.scan(1.0, [2.0, FREE, FREE, FREE])
    rig.node.tick()
    assert rig.sensed() == {(3, 8)}
    rig.at(1.2)
    rig.pose(1.2, 1.5, 1.5)
    rig.scan(1.2, [FREE, FREE, FREE, FREE])  # the beam east passes through (3, 8) and (7, 8)
    rig.node.tick()
    assert rig.sensed() == set()
    assert rig.served().version == 2
    assert rig.served().to_grid().blocked[8, 7]  # the known wall stays


def test_a_beam_clears_nothing_at_its_own_hit(rig: Rig) -> None:
    rig.at(1.0)
    rig.pose(1.0, 1.5, 1.5)
    rig.scan(1.0, [2.0, FREE, FREE, FREE])
    rig.node.tick()
    rig.at(1.2)
    rig.pose(1.2, 1.5, 1.5)
    rig.scan(1.2, [2.0, FREE, FREE, FREE])
    rig.node.tick()
    assert rig.sensed() == {(3, 8)}
    assert rig.served().version == 1


def test_no_marking_without_a_fresh_pose(rig: Rig) -> None:
    rig.at(1.0)
    rig.scan(1.0, [2.0, FREE, FREE, FREE])
    rig.node.tick()
    assert rig.node.detail == "not marking: waiting for a pose at the scan's stamp"
    rig.pose(1.0, 1.5, 1.5)
    rig.at(1.75)  # pose_max_age is 0.5 s on the node clock
    rig.node.tick()  # the waiting scan is placed now, but the pose is old
    assert rig.node.detail == "not marking: pose stale (0.75 s)"
    assert rig.sensed() == set()
    assert rig.served().version == 0
    assert [m.version for m in rig.published] == [0]


def test_a_scan_no_pose_places_is_dropped_and_a_later_one_is_placed(rig: Rig) -> None:
    rig.at(1.0)
    rig.pose(1.0, 1.5, 1.5)
    rig.scan(0.85, [2.0, FREE, FREE, FREE])  # older than every pose: nothing to place it by
    rig.node.tick()
    assert rig.node.detail == "not marking: a scan no pose places (dropped)"
    assert rig.served().version == 0
    rig.scan(1.05, [2.0, FREE, FREE, FREE])  # newer than every pose: waits
    rig.node.tick()
    assert rig.node.detail == "not marking: waiting for a pose at the scan's stamp"
    rig.pose(1.1, 1.5, 1.5)
    rig.node.tick()
    assert rig.node.detail == ""
    assert rig.sensed() == {(3, 8)}


def test_a_scan_is_used_once(rig: Rig) -> None:
    rig.at(1.0)
    rig.pose(1.0, 1.5, 1.5)
    rig.scan(1.0, [2.0, FREE, FREE, FREE])
    rig.node.tick()
    rig.node.sensed[8, 3] = False  # forget the cell by hand: only a new scan marks again
    rig.node.tick()
    assert not rig.node.sensed[8, 3]


def test_hits_on_a_tracked_mover_and_far_hits_do_not_mark(tmp_path: Path) -> None:
    rig = Rig(tmp_path, mark_range=3.0)
    rig.at(1.0)
    rig.pose(1.0, 1.5, 1.5)
    mover = TrackedObstacle(0, 3.8, 1.5, 0.3, 0.0, 0.3)  # the disc the east hit lands on
    rig.sensors.publish(T.obstacles, TrackedObstacles(Header(1.0, 1), (mover,)))
    rig.scan(1.0, [2.0, 4.0, FREE, FREE])  # north: (1.5, 5.5), 4 m away, beyond mark_range
    rig.node.tick()
    assert rig.sensed() == set()
    assert rig.served().version == 0
    rig.at(2.0)  # the tracker's message is stale now (0.5 s): the hit counts as static
    rig.pose(2.0, 1.5, 1.5)
    rig.scan(2.0, [2.0, 4.0, FREE, FREE])
    rig.node.tick()
    assert rig.sensed() == {(3, 8)}


def test_an_untracked_movers_ghost_is_cleared_within_a_second_of_it_leaving(rig: Rig) -> None:
    """A mover the tracker missed walks north past the robot, leaving a trail of marked cells;
    once it is out of the scanner's reach the beams pass through the trail, and the map the
    server publishes within a second holds none of it."""
    scanner = RangeScanner(beams=360, max_range=FREE)
    world = rig.node.known
    robot = (1.5, 1.5)
    step = 0.1  # [s] 10 Hz scans
    marked_while_passing = set()
    left_at = None
    t = 0.0
    while t < 14.0:
        t = round(t + step, 6)
        y = -1.0 + 1.0 * t  # [m] the mover's centre, 1 m/s north along x = 4.5 m
        disc = [(4.5, y, 0.3)] if y < 12.0 else []
        ranges = scanner.scan(world, robot, 0.0, disc)
        rig.at(t)
        rig.pose(t, *robot)
        rig.seq += 1
        rig.sensors.publish(
            T.scan,
            Scan(Header(t, rig.seq), scanner.angle_min, 2 * math.pi / 360, FREE, ranges),
        )
        rig.node.tick()
        if disc and math.dist(robot, disc[0][:2]) - 0.3 < FREE:
            marked_while_passing |= rig.sensed()
        elif left_at is None:
            left_at = t  # out of the scanner's reach from now on
        if left_at is not None and t >= left_at + 1.0:
            break
    assert len(marked_while_passing) >= 3  # the trail was marked ...
    assert left_at is not None
    assert rig.published[-1].header.stamp <= left_at + 1.0 + 1e-9
    latest = rig.published[-1].to_grid().blocked & ~rig.node.known.blocked
    assert not latest.any()  # ... and is gone from what was published within a second


def test_the_last_published_grid_goes_out_again_while_a_change_waits_for_the_clock(
    tmp_path: Path,
) -> None:
    # A paused sim's clock stands still: a change cannot go out, but a subscriber that missed
    # the first grid must still get one (every tick is a republish here).
    rig = Rig(tmp_path, republish_period=1e-9)
    rig.pose(0.0, 1.5, 1.5)
    rig.scan(0.0, [2.0, FREE, FREE, FREE])
    rig.node.tick()
    assert rig.served().version == 1
    assert [m.version for m in rig.published] == [0, 0]  # the repeat, not the waiting change
    assert rig.published[1].header.seq == rig.published[0].header.seq + 1
    assert not rig.published[1].to_grid().blocked[8, 3]
    rig.at(1.0)  # publish_period since the first
    rig.node.tick()
    assert [m.version for m in rig.published] == [0, 0, 1]
    assert rig.published[-1].to_grid().blocked[8, 3]
