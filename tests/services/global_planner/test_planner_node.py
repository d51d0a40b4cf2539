"""services.global_planner.node on a MemoryBus: a plan on a goal, a status on failure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from common.bus import MemoryBus
from common.messages import Goal, Header, MapMsg, PlanResult, Pose2D, PoseStamped, ReplanRequest
from common.messages import Path as PathMsg
from services.common_node import NodeContext
from services.global_planner.node import GlobalPlannerNode
from zennav.scenario import load_scenario
from zennav.stack_config import StackConfig

# The goal's corner (x >= 8, y <= 2 in rows) is walled off.
GRID = """\
.......@..
.......@..
.......@..
.......@@@
..........
..........
..........
..........
"""


@pytest.fixture
def node(tmp_path: Path) -> GlobalPlannerNode:
    p = tmp_path / "walled.yaml"
    body = "".join(f"  {row}\n" for row in GRID.splitlines())
    p.write_text(f"grid: |\n{body}start: [1.5, 1.5]\ngoal: [4.5, 6.5]\n")
    cfg = StackConfig(scenario=str(p), services=("global_planner",))
    n = GlobalPlannerNode(NodeContext("global_planner", MemoryBus(), cfg, load_scenario(p)))
    n.cfg = type(n.cfg)(map_timeout=0.01)
    n.start()
    n.bus.publish(n.topics.pose, PoseStamped(Header(0.0, 1), Pose2D(1.5, 1.5, 0.0)))
    return n


def collect(node: GlobalPlannerNode) -> tuple[list[PlanResult], list[PathMsg], list[MapMsg]]:
    results: list[PlanResult] = []
    paths: list[PathMsg] = []
    maps: list[MapMsg] = []
    node.bus.subscribe(node.topics.plan_result, PlanResult, results.append)
    node.bus.subscribe(node.topics.path, PathMsg, paths.append)
    node.bus.subscribe(node.topics.plan_map, MapMsg, maps.append)
    return results, paths, maps


def test_a_walled_off_goal_is_a_no_path_status(node: GlobalPlannerNode) -> None:
    results, paths, _ = collect(node)
    node.bus.publish(node.topics.goal, Goal(Header(0.0, 1), 8.5, 6.5))  # row 1, x 8: walled
    node.tick()
    assert [r.status for r in results] == ["no_path"]
    assert results[0].message
    assert results[0].key_points.shape == (0, 2)
    assert paths == []


def test_a_blocked_goal_is_a_goal_blocked_status(node: GlobalPlannerNode) -> None:
    results, _, _ = collect(node)
    node.bus.publish(node.topics.goal, Goal(Header(0.0, 1), 7.5, 6.5))
    node.tick()
    assert [r.status for r in results] == ["goal_blocked"]


def test_a_goal_gives_a_path_from_the_robot_to_the_goal(node: GlobalPlannerNode) -> None:
    results, paths, maps = collect(node)
    node.bus.publish(node.topics.goal, Goal(Header(0.0, 1), 4.5, 6.5))
    node.tick()
    assert [r.status for r in results] == ["ok"]
    kp = paths[0].key_points
    assert tuple(kp[0]) == (1.5, 1.5)
    assert tuple(kp[-1]) == (4.5, 6.5)
    assert np.allclose(results[0].key_points, kp)
    assert maps[0].header == paths[0].header  # the grid the plan used, paired by header


def test_replans_are_rate_limited_in_sim_time(node: GlobalPlannerNode) -> None:
    results, _, _ = collect(node)
    node.bus.publish(node.topics.goal, Goal(Header(0.0, 1), 4.5, 6.5))
    node.tick()
    node.bus.publish(node.topics.replan, ReplanRequest(Header(0.5, 1), "too soon"))
    node.tick()
    assert len(results) == 1
    node.bus.publish(node.topics.pose, PoseStamped(Header(1.0, 2), Pose2D(2.5, 1.5, 0.0)))
    node.bus.publish(node.topics.replan, ReplanRequest(Header(1.0, 2), "blocked"))
    node.tick()
    assert len(results) == 2
