"""services.map_server.node on a MemoryBus: late joiners get the map; scans mark cells."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.messages import Header, MapMsg, Pose2D, PoseStamped, Scan, TrackedObstacles
from services.common_node import NodeContext
from services.map_server.node import MapServerNode
from zennav.scenario import load_scenario
from zennav.stack_config import StackConfig

GRID = "\n".join(["." * 10] * 10)


@pytest.fixture
def node(tmp_path: Path) -> MapServerNode:
    p = tmp_path / "open.yaml"
    body = "".join(f"  {row}\n" for row in GRID.splitlines())
    p.write_text(f"grid: |\n{body}start: [1.5, 1.5]\ngoal: [8.5, 8.5]\n")
    cfg = StackConfig(scenario=str(p), services=("map_server",))
    n = MapServerNode(NodeContext("map_server", MemoryBus(MemoryNetwork()), cfg, load_scenario(p)))
    n.start()
    return n


def test_a_late_joiner_gets_the_map(node: MapServerNode) -> None:
    assert isinstance(node.bus, MemoryBus)
    late = MemoryBus(node.bus.network)
    msg = late.get(node.topics.map, MapMsg, timeout=1.0)
    assert msg is not None
    assert (msg.width, msg.height) == (10, 10)
    assert not msg.to_grid().blocked.any()


def test_an_unexplained_hit_marks_its_cell_and_the_served_map_has_it(node: MapServerNode) -> None:
    assert isinstance(node.bus, MemoryBus)
    bus = node.bus
    published: list[MapMsg] = []
    bus.subscribe(node.topics.map, MapMsg, published.append)
    h = Header(2.0, 7)
    ranges = np.full(4, 6.0, dtype=np.float32)
    ranges[0] = 2.0  # forward (east) from (1.5, 1.5): a hit at (3.5, 1.5), the face of cell x=3
    bus.publish(node.topics.obstacles, TrackedObstacles(h, ()))
    bus.publish(node.topics.scan, Scan(h, 0.0, np.pi / 2, 6.0, ranges))
    bus.publish(node.topics.pose, PoseStamped(h, Pose2D(1.5, 1.5, 0.0)))
    node.tick()
    grid = bus.get(node.topics.map, MapMsg, timeout=1.0)
    assert grid is not None
    blocked = grid.to_grid().blocked
    assert blocked.sum() == 1
    assert blocked[8, 3]  # row 8 from the top is y = 1.5
    assert published
    assert published[-1].to_grid().blocked[8, 3]
