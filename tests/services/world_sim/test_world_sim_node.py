"""services.world_sim.node on a MemoryBus: time, stale commands, reached, bad payloads."""

from __future__ import annotations

from pathlib import Path

from common.bus import MemoryBus
from common.messages import Goal, Header, KeyPoint, PoseStamped, Twist
from services.common_node import NodeContext
from services.world_sim.node import WorldSimNode
from zennav.scenario import load_scenario
from zennav.stack_config import StackConfig

GRID = "\n".join(["." * 12] * 12) + "\n"


def make(tmp_path: Path, goal: tuple[float, float] = (10.5, 1.5)) -> tuple[WorldSimNode, MemoryBus]:
    p = tmp_path / "open.yaml"
    p.write_text(
        "grid: |\n"
        + "".join(f"  {row}\n" for row in GRID.splitlines())
        + f"start: [1.5, 1.5]\ngoal: [{goal[0]}, {goal[1]}]\nmoving_obstacles: []\n"
    )
    bus = MemoryBus()
    cfg = StackConfig(scenario=str(p), services=("world_sim",), speedup=10.0)
    clock = [0.0]
    node = WorldSimNode(
        NodeContext("world_sim", bus, cfg, load_scenario(p)), clock=lambda: clock[0]
    )
    node.clock_box = clock  # type: ignore[attr-defined]
    node.start()
    return node, bus


def advance(node: WorldSimNode, sim_seconds: float) -> None:
    """Move the fake wall clock so that ``sim_seconds`` are due, and tick until they ran."""
    box = node.clock_box  # type: ignore[attr-defined]
    target = node.world.time + sim_seconds
    while node.running and node.world.time < target - 1e-9:
        box[0] += node.world.dt / node.speedup
        node.tick()


def test_paused_until_goal_then_real_time_with_speedup(tmp_path: Path) -> None:
    node, bus = make(tmp_path)
    poses: list[PoseStamped] = []
    bus.subscribe(node.topics.pose, PoseStamped, poses.append)
    node.clock_box[0] += 5.0  # type: ignore[attr-defined]
    node.tick()
    assert node.world.time == 0.0
    assert poses
    assert poses[-1].header.stamp == 0.0
    bus.publish(node.topics.goal, Goal(Header(0.0, 1), 10.5, 1.5))
    node.clock_box[0] += 1.0  # type: ignore[attr-defined]  # 1 s wall at 10x: 10 s sim due
    for _ in range(50):
        node.tick()
    # bounded catch-up per tick, but it gets there
    assert node.world.time > 0.0
    assert poses[-1].header.stamp == node.world.time


def test_stale_commands_stop_the_robot(tmp_path: Path) -> None:
    node, bus = make(tmp_path)
    bus.publish(node.topics.goal, Goal(Header(0.0, 1), 10.5, 1.5))
    bus.publish(node.topics.cmd_vel, Twist(Header(0.0, 1), 1.0, 0.0))
    advance(node, 0.5)
    assert node.world.state.v > 0.1  # the command is fresh: it drives
    advance(node, 3.0)  # no newer command: older than 0.5 s, so it brakes to a stop
    st = node.world.state
    assert st.v == 0.0
    x = st.x
    advance(node, 1.0)
    assert node.world.state.x == x


def test_reached_is_published_and_freezes_the_world(tmp_path: Path) -> None:
    node, bus = make(tmp_path, goal=(2.5, 1.5))
    outcomes: list[KeyPoint] = []
    bus.subscribe(node.topics.sim_outcome, KeyPoint, outcomes.append)
    bus.publish(node.topics.goal, Goal(Header(0.0, 1), 2.5, 1.5))
    for _ in range(200):
        bus.publish(node.topics.cmd_vel, Twist(Header(node.world.time, 1), 0.5, 0.0))
        advance(node, 0.1)
        if not node.running:
            break
    assert outcomes[-1].state == "reached"
    assert outcomes[-1].remaining <= 0.3
    t = node.world.time
    node.clock_box[0] += 10.0  # type: ignore[attr-defined]
    node.tick()
    assert node.world.time == t


def test_a_bad_payload_is_dropped_and_counted(tmp_path: Path) -> None:
    node, bus = make(tmp_path)
    bus.publish_raw(node.topics.cmd_vel, b"\x93garbage")
    assert bus.dropped_total == 1
    bus.publish(node.topics.goal, Goal(Header(0.0, 1), 10.5, 1.5))
    bus.publish(node.topics.cmd_vel, Twist(Header(0.0, 2), 1.0, 0.0))
    advance(node, 0.3)
    assert node.world.state.v > 0.0
