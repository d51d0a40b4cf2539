"""The fleet's other robots in a World (sim/world.py Peer)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.grid import OccupancyGrid
from common.kinematics import RobotParams, RobotState
from sim.obstacles import MovingObstacle, WaypointMotion
from sim.sensors import RangeScanner
from sim.world import Peer, World, WorldError

ROBOT = RobotParams(radius=0.25)


def world(**kw: object) -> World:
    grid = OccupancyGrid(np.zeros((20, 20), dtype=np.bool_))
    return World(grid, start=RobotState(5.0, 5.0, 0.0), robot=ROBOT, **kw)  # type: ignore[arg-type]


def peer(x: float, y: float, pid: int = 10_000, vx: float = 0.0) -> Peer:
    return Peer(pid, "robot1", x, y, vx, 0.0, 0.25)


def test_overlapping_a_peer_is_a_collision_with_that_robot() -> None:
    w = world()
    w.set_peers([peer(5.6, 5.0)])  # 0.6 m apart: 0.1 m between the discs
    assert w.collision_at(w.state, 0.0) is None
    assert w.mover_clearance(w.state, 0.0) == pytest.approx(0.1)
    w.set_peers([peer(5.45, 5.0)])
    assert w.collision_at(w.state, 0.0) == "robot:robot1"
    res = w.step(0.0, 0.0)
    assert res.collided
    assert res.hit == "robot:robot1"


def test_a_peer_is_scanned_and_tracked_as_a_mover_in_range() -> None:
    scanner = RangeScanner(beams=4, max_range=6.0)  # beam 0 points ahead (east)
    w = world(scanner=scanner)
    beam = int(np.argmin(np.abs(scanner.angles)))  # the beam straight ahead (east)
    alone = scanner.scan(w.true_grid, (5.0, 5.0), 0.0)[beam]
    w.set_peers([peer(7.0, 5.0, vx=0.5), peer(15.0, 15.0, pid=10_001)])
    ranges, tracked = w.sense()
    assert ranges[beam] == pytest.approx(1.75)  # to the near peer's disc edge
    assert alone > 1.75
    assert [(o.id, o.x, o.vx, o.radius) for o in tracked] == [(10_000, 7.0, 0.5, 0.25)]
    # the far one (14.1 m) is out of the tracker's range, as a mover would be


def test_peer_ids_must_not_clash_with_each_other_or_the_movers() -> None:
    mover = MovingObstacle(3, 0.2, WaypointMotion([(1.0, 1.0)], 0.0))
    w = world(moving=[mover])
    with pytest.raises(WorldError):
        w.set_peers([peer(9.0, 9.0, pid=3)])
    with pytest.raises(WorldError):
        w.set_peers([peer(9.0, 9.0), peer(12.0, 9.0)])
    with pytest.raises(ValueError, match="a peer needs finite numbers"):
        Peer(10_000, "robot1", math.nan, 0.0, 0.0, 0.0, 0.25)


def test_peers_are_not_part_of_a_snapshot() -> None:
    w = world()
    w.set_peers([peer(9.0, 9.0)])
    snap = w.snapshot()
    fresh = world()
    fresh.restore(snap)
    assert fresh.peers == ()
    assert w.peers == (peer(9.0, 9.0),)
