"""services.keypoint_manager.node and services.local_planner.node on one MemoryBus."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from common.bus import MemoryBus
from common.messages import (
    Header,
    KeyPoint,
    MapMsg,
    Pose2D,
    PoseStamped,
    ReplanRequest,
    Scan,
    TrackedObstacles,
    Twist,
)
from common.messages import Path as PathMsg
from common.topics import Topics
from services.common_node import NodeContext
from services.keypoint_manager.node import KeypointManagerNode
from services.local_planner.node import LocalPlannerNode
from zennav.scenario import Scenario, load_scenario
from zennav.stack_config import StackConfig

GRID = "\n".join(["." * 10] * 10)


@pytest.fixture
def scenario(tmp_path: Path) -> Scenario:
    p = tmp_path / "open.yaml"
    body = "".join(f"  {row}\n" for row in GRID.splitlines())
    p.write_text(f"grid: |\n{body}start: [1.5, 1.5]\ngoal: [8.5, 1.5]\n")
    return load_scenario(p)


def frame(bus: MemoryBus, seq: int, t: float, x: float, ranges: np.ndarray) -> None:
    h = Header(t, seq)
    bus.publish("zennav/robot0/obstacles", TrackedObstacles(h, ()))
    bus.publish("zennav/robot0/scan", Scan(h, 0.0, np.pi / 2, 6.0, ranges))
    bus.publish(Topics().odom, Twist(h, 0.0, 0.0))
    bus.publish("zennav/robot0/pose", PoseStamped(h, Pose2D(x, 1.5, 0.0)))


def send_path(bus: MemoryBus, sc: Scenario, seq: int) -> None:
    h = Header(0.0, seq)
    kps = np.array([[1.5, 1.5], [8.5, 1.5]])
    bus.publish("zennav/robot0/plan_map", MapMsg.from_grid(h, sc.grid))
    bus.publish("zennav/robot0/path", PathMsg(h, kps, kps))


def test_keypoints_then_blocked_by_a_new_obstacle_asks_for_a_replan(scenario: Scenario) -> None:
    bus = MemoryBus()
    ctx = NodeContext(
        "keypoint_manager", bus, StackConfig(services=("keypoint_manager",)), scenario
    )
    node = KeypointManagerNode(ctx)
    node.start()
    assert node.topics.plan_map == "zennav/robot0/plan_map"
    kps: list[KeyPoint] = []
    replans: list[ReplanRequest] = []
    bus.subscribe(node.topics.keypoint, KeyPoint, kps.append)
    bus.subscribe(node.topics.replan, ReplanRequest, replans.append)
    free = np.full(4, 6.0, dtype=np.float32)
    frame(bus, 1, 0.0, 1.5, free)
    node.tick()
    assert kps == []  # no path yet: nothing to follow
    send_path(bus, scenario, 1)
    frame(bus, 2, 0.1, 1.6, free)
    node.tick()
    assert kps[-1].state == "following"
    assert (kps[-1].x, kps[-1].y) == (8.5, 1.5)
    wall = free.copy()
    wall[0] = 2.9  # a hit at x = 4.5 on the path ahead: not on the plan's map
    frame(bus, 3, 0.2, 1.6, wall)
    node.tick()
    assert kps[-1].state == "blocked"
    assert len(replans) == 1
    assert "new obstacle" in replans[0].reason
    frame(bus, 4, 0.3, 8.4, free)
    node.tick()
    assert kps[-1].state == "arrived"


def test_local_planner_commands_per_frame_toward_the_keypoint(scenario: Scenario) -> None:
    bus = MemoryBus()
    ctx = NodeContext("local_planner", bus, StackConfig(services=("local_planner",)), scenario)
    node = LocalPlannerNode(ctx)
    node.start()
    cmds: list[Twist] = []
    bus.subscribe(node.topics.cmd_vel, Twist, cmds.append)
    free = np.full(4, 6.0, dtype=np.float32)
    frame(bus, 1, 0.0, 1.5, free)
    node.tick()
    assert cmds == []  # no key point yet
    bus.publish(node.topics.keypoint, KeyPoint(Header(0.0, 1), 1, 8.5, 1.5, 0.0, 7.0, "following"))
    frame(bus, 2, 0.1, 1.5, free)
    node.tick()
    assert len(cmds) == 1
    assert cmds[0].header.stamp == 0.1
    assert cmds[0].v > 0.0  # straight ahead, nothing in the way
    bus.publish(node.topics.keypoint, KeyPoint(Header(0.2, 2), 1, 8.5, 1.5, 1.0, 0.0, "arrived"))
    frame(bus, 3, 0.2, 8.5, free)
    node.tick()
    assert (cmds[-1].v, cmds[-1].w) == (0.0, 0.0)


def test_local_planner_publishes_its_rollouts_at_a_lower_rate(scenario: Scenario) -> None:
    from common.messages import Candidates

    bus = MemoryBus()
    ctx = NodeContext("local_planner", bus, StackConfig(services=("local_planner",)), scenario)
    node = LocalPlannerNode(ctx)
    node.start()
    sets: list[Candidates] = []
    bus.subscribe(node.topics.candidates, Candidates, sets.append)
    free = np.full(4, 6.0, dtype=np.float32)
    bus.publish(node.topics.keypoint, KeyPoint(Header(0.0, 1), 1, 8.5, 1.5, 0.0, 7.0, "following"))
    for seq in range(1, 8):  # 0.1 s apart: 0.6 s of sim time
        frame(bus, seq, 0.1 * seq, 1.5, free)
        node.tick()
    period = node.cfg.candidates_period
    assert len(sets) == 1 + int(0.6 // period)
    c = sets[0]
    n = c.trajectories.shape[0]
    assert n == scenario.spec.dwa.v_samples * scenario.spec.dwa.w_samples
    assert c.trajectories.shape[2] == 2
    assert 0 <= c.best < n
    assert c.admissible[c.best] == 1
    assert c.scores[c.best] == c.scores.max()
