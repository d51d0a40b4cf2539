"""services.world_sim.node on the in-memory bus: it owns sim time (a fake wall clock drives it,
``speedup`` sim seconds per wall second), stops the robot on a stale command, and publishes
every step's frame and its verdict (SimOutcome)."""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.config import ConfigError
from common.kinematics import Response, RobotParams
from common.messages import (
    Goal,
    GoalStatus,
    Header,
    Message,
    Pose2D,
    PoseStamped,
    Scan,
    SimOutcome,
    SimState,
    TrackedObstacles,
    Twist,
)
from common.node import NodeContext, make_clock
from common.topics import Topics
from services.world_sim.config import WorldSimConfig
from services.world_sim.node import PEER_ID, WorldSimNode
from tests.common import bad_payloads

T = Topics()
DT = 0.125  # [s] sim per step, and ...
SPEEDUP = 8.0  # ... 8x: a step every 1/64 s wall (binary fractions: exact step counts)
OPEN = ["." * 12] * 12
# a wall across column 4, rows 9-11 (x in [4, 5], y in [0, 3])
WALLED = ["." * 12] * 9 + ["....@......."] * 3


class Rig:
    def __init__(
        self,
        tmp_path: Path,
        grid: list[str] = OPEN,
        goal: tuple[float, float] = (10.5, 1.5),
        extra: str = "",
        robot: RobotParams | None = None,
        net: MemoryNetwork | None = None,
        **cfg: object,
    ) -> None:
        p = tmp_path / "world.yaml"
        p.write_text(
            "grid: |\n"
            + "".join(f"  {row}\n" for row in grid)
            + f"start: [1.5, 1.5]\ngoal: [{goal[0]}, {goal[1]}]\n"
            + "scanner: {beams: 8, max_range: 6.0}\n"
            + f"dt: {DT}\n"
            + extra
        )
        self.net = net if net is not None else MemoryNetwork()
        bus = MemoryBus(self.net)
        clock, self.clock_sub = make_clock("sim", bus, T)  # its own clock follows its frames
        config = WorldSimConfig(**{"scenario": "world.yaml", "speedup": SPEEDUP, **cfg})  # type: ignore[arg-type]
        ctx = NodeContext(
            "world_sim",
            bus,
            T,
            clock,
            config,
            robot or RobotParams(),
            "sim",
            tmp_path,
            logging.getLogger("test.world_sim"),
        )
        self.wall = 100.0  # [s] the fake wall clock
        self.node = WorldSimNode(ctx, clock=lambda: self.wall)
        self.stack = MemoryBus(self.net)  # everybody else
        self.frames: list[tuple[str, Message]] = []
        for key, cls in (
            (T.clock, Header),
            (T.obstacles, TrackedObstacles),
            (T.scan, Scan),
            (T.odom, Twist),
            (T.pose, PoseStamped),
            (T.sim_outcome, SimOutcome),
        ):
            self.stack.subscribe(key, cls, lambda m, k=key: self.frames.append((k, m)))
        self.node.start()

    def outcomes(self) -> list[SimOutcome]:
        return [m for k, m in self.frames if isinstance(m, SimOutcome)]

    def poses(self) -> list[PoseStamped]:
        return [m for k, m in self.frames if isinstance(m, PoseStamped)]

    def goal(self, x: float = 10.5, y: float = 1.5, gid: int = 1) -> None:
        self.stack.publish(T.goal, Goal(Header(0.0, gid), x, y, None, gid))

    def cmd(self, v: float, w: float = 0.0) -> None:
        self.stack.publish(T.cmd_vel, Twist(Header(self.node.world.time, 1), v, w))

    def advance(self, sim_seconds: float) -> None:
        """Move the wall clock so that ``sim_seconds`` are due, and tick until they ran."""
        target = self.node.world.time + sim_seconds
        while self.node.running and self.node.world.time < target - 1e-9:
            self.wall += self.node.world.dt / self.node.speedup
            self.node.tick()


def test_paused_at_zero_until_a_goal_then_sim_time_at_speedup(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    assert rig.outcomes()[-1].state == "paused"
    assert not rig.node.running  # the state says so: there is no flag beside it
    rig.wall += 5.0
    rig.node.tick()
    rig.node.tick()  # paused_period (0.1 s wall) not over: no second frame
    assert rig.node.world.time == 0.0
    assert [p.header.stamp for p in rig.poses()] == [0.0, 0.0]  # start + one paused frame
    rig.goal()
    assert rig.node.state is SimState.RUNNING
    assert rig.node.running
    rig.wall += 5 / 64  # 5 steps due: at most max_catch_up (5) in one tick, so all of them
    rig.node.tick()
    assert rig.node.world.steps == 5
    rig.node.tick()
    assert rig.node.world.steps == 5  # nothing more is due
    rig.wall += 3 / 64
    rig.node.tick()
    assert rig.node.world.steps == 8
    assert rig.poses()[-1].header.stamp == 1.0
    assert rig.outcomes()[-1].state == "running"


def test_falling_behind_the_wall_clock_drops_the_debt(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    rig.goal()
    rig.wall += 10.0  # 640 steps due at once: the sim fell behind the wall clock
    for _ in range(3):
        rig.node.tick()
    assert rig.node.world.steps == rig.node.cfg.max_catch_up  # one tick's worth, the rest dropped
    rig.wall += 2 / 64
    rig.node.tick()
    assert rig.node.world.steps == 5 + 2  # from then on in step with the wall clock


def test_every_step_publishes_its_frame_clock_first_all_stamped_with_its_time(
    tmp_path: Path,
) -> None:
    rig = Rig(tmp_path)
    rig.goal()
    rig.frames.clear()
    rig.advance(3 * DT)
    keys = [k for k, _ in rig.frames]
    one = [T.clock, T.obstacles, T.scan, T.odom, T.pose, T.sim_outcome]
    assert keys == one * 3
    for i in range(3):
        frame = rig.frames[6 * i : 6 * i + 6]
        stamps = {(m if isinstance(m, Header) else m.header).stamp for _, m in frame}  # type: ignore[attr-defined]
        assert stamps == {DT * (i + 1)}
    seqs = [m.seq if isinstance(m, Header) else m.header.seq for k, m in rig.frames if k == T.pose]  # type: ignore[attr-defined]
    assert seqs == [seqs[0], seqs[0] + 1, seqs[0] + 2]  # per key: 1, 2, 3, ...
    scan = next(m for _, m in rig.frames if isinstance(m, Scan))
    assert scan.ranges.shape == (8,)
    assert scan.range_max == 6.0
    assert rig.node.clock.now() == 3 * DT  # its own clock follows its frames


def test_a_fresh_command_drives_and_a_stale_one_stops_the_robot(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    rig.goal()
    rig.cmd(1.0)
    rig.advance(0.5)
    assert rig.node.world.state.v > 0.1  # the command is fresh: it drives
    odom = [m for k, m in rig.frames if k == T.odom]
    assert odom[-1].v == rig.node.world.state.v  # type: ignore[attr-defined]
    rig.advance(3.0)  # no newer command: older than stale_after (0.5 s sim), so it brakes
    st = rig.node.world.state
    assert st.v == 0.0
    x = st.x
    rig.advance(1.0)
    assert rig.node.world.state.x == x


def test_the_robot_is_the_stack_robot_profile(tmp_path: Path) -> None:
    rig = Rig(tmp_path, robot=RobotParams(max_speed=0.4))
    rig.goal()
    for _ in range(20):
        rig.cmd(1.0)
        rig.advance(0.1)
    assert rig.node.world.state.v == pytest.approx(0.4)


def test_reached_is_published_and_freezes_the_world(tmp_path: Path) -> None:
    rig = Rig(tmp_path, goal=(3.5, 1.5), extra="goal_tolerance: 0.5\n")
    rig.goal(3.5, 1.5)
    for _ in range(100):
        rig.cmd(0.5)
        rig.advance(0.1)
        if not rig.node.running:
            break
    last = rig.outcomes()[-1]
    assert last.state == "reached"
    assert 0.4 < last.distance_to_goal <= 0.5  # the scenario's goal_tolerance
    assert last.progress == pytest.approx(1.0 - last.distance_to_goal / 2.0)
    assert (last.x, last.y) == (rig.node.world.state.x, rig.node.world.state.y)
    assert last.hit == ""
    t = rig.node.world.time
    rig.wall += 10.0
    rig.node.tick()
    assert rig.node.world.time == t
    assert rig.outcomes()[-1].state == "reached"  # the frame is republished, frozen
    rig.goal(8.5, 1.5, gid=2)  # a new goal: it runs again
    assert rig.node.state == "running"
    rig.advance(0.2)
    assert rig.node.world.time > t


def test_a_collision_is_published_and_ends_the_run(tmp_path: Path) -> None:
    rig = Rig(tmp_path, grid=WALLED)
    rig.goal()
    for _ in range(100):
        rig.cmd(1.0)
        rig.advance(0.1)
        if not rig.node.running:
            break
    last = rig.outcomes()[-1]
    assert last.state == "collision"
    assert last.hit == "static"
    assert last.x < 4.0  # the robot's disc touches the wall's face at x = 4
    t = rig.node.world.time
    rig.goal()
    rig.wall += 10.0
    rig.node.tick()
    assert rig.node.world.time == t  # a new goal does not revive a crashed robot
    assert rig.outcomes()[-1].state == "collision"


def test_the_scenario_timeout_ends_the_run(tmp_path: Path) -> None:
    rig = Rig(tmp_path, extra="timeout: 1.0\n")
    assert rig.node.timeout == 1.0
    rig.goal()
    rig.advance(5.0)
    assert rig.node.world.time == 1.0
    assert rig.outcomes()[-1].state == "timeout"


def test_without_start_on_goal_it_runs_at_once(tmp_path: Path) -> None:
    rig = Rig(tmp_path, start_on_goal=False)
    assert rig.node.state == "running"
    rig.advance(2 * DT)
    assert rig.node.world.steps == 2


def test_a_bad_payload_is_dropped_and_counted(tmp_path: Path) -> None:
    rig = Rig(tmp_path)
    rig.stack.publish_raw(T.cmd_vel, b"\x93garbage")
    rig.stack.publish_raw(T.goal, b"\x93garbage")
    assert rig.node.bus.dropped_total == 2
    assert rig.node.state == "paused"
    rig.goal()
    rig.cmd(1.0)
    rig.advance(0.3)
    assert rig.node.world.state.v > 0.0


def test_the_scenario_path_is_relative_to_the_config(tmp_path: Path) -> None:
    ctx = NodeContext(
        "world_sim",
        MemoryBus(),
        T,
        make_clock("sim", MemoryBus(), T)[0],
        WorldSimConfig(scenario="missing.yaml"),
        RobotParams(),
        "sim",
        tmp_path,
    )
    with pytest.raises(ConfigError) as info:
        WorldSimNode(ctx)
    assert str(tmp_path / "missing.yaml") in str(info.value)


# ---------------------------------------------------------------- a restart


def test_a_restart_resumes_the_world_from_its_checkpoint_exactly(tmp_path: Path) -> None:
    lag = Response(speed_delay=0.25, speed_tau=0.2, yaw_delay=0.125)  # commands held in flight
    rig = Rig(tmp_path, checkpoint="cp.json", response=lag)
    rig.goal()
    for i in range(12):
        rig.cmd(1.0, 0.3 if i % 3 else -0.2)
        rig.advance(0.25)
    died_at, state = rig.node.world.time, rig.node.world.state
    assert state.v > 0.5
    assert died_at == 3.0
    # the process dies here; another starts from the same config and finds the checkpoint
    again = Rig(tmp_path, checkpoint="cp.json", response=lag)
    assert again.node.state is SimState.RUNNING  # nobody sends the goal again
    assert again.node.world.time == died_at
    assert again.node.world.state == state
    assert again.poses()[0].header.stamp == died_at  # the clock goes on, never back to 0
    assert again.node.goal == rig.node.goal
    for i in range(8):  # both driven alike from here: the same world, bit for bit
        for r in (rig, again):
            r.cmd(0.8, 0.1 * i)
            r.advance(0.25)
        assert again.node.world.state == rig.node.world.state
    theirs, ours = again.outcomes()[-1], rig.outcomes()[-1]
    assert dataclasses.replace(theirs, header=ours.header) == ours  # a new process: its own seq
    assert theirs.header.stamp == ours.header.stamp


def test_a_checkpoint_of_another_world_or_a_broken_one_is_refused(tmp_path: Path) -> None:
    rig = Rig(tmp_path, checkpoint="cp.json")
    rig.goal()
    rig.cmd(1.0)
    rig.advance(0.5)
    with pytest.raises(ConfigError, match=r"cp\.json: a checkpoint of another scenario or robot"):
        Rig(tmp_path, grid=WALLED, checkpoint="cp.json")
    with pytest.raises(ConfigError, match="another scenario or robot"):
        Rig(tmp_path, robot=RobotParams(radius=0.3), checkpoint="cp.json")
    (tmp_path / "cp.json").write_text('{"format": 1, "world_of": ')
    with pytest.raises(ConfigError, match=r"world_sim: checkpoint: .*cp.json: not a world_sim"):
        Rig(tmp_path, checkpoint="cp.json")


def test_a_restart_without_a_checkpoint_during_a_goal_is_a_lost_run(tmp_path: Path) -> None:
    net = MemoryNetwork()
    holder = MemoryBus(net)  # the goal holder still has goal 7 open
    open_goal = GoalStatus(Header(0.0, 1), 7, 10.5, 1.5, None, "active", "")
    holder.serve(T.goal_status, lambda: open_goal)
    rig = Rig(tmp_path, net=net)
    assert rig.node.state is SimState.LOST
    last = rig.outcomes()[-1]
    assert last.state is SimState.LOST
    assert last.reason == (
        "world_sim restarted with no checkpoint while goal 7 was active: "
        "the world it was driving in is gone"
    )
    rig.wall += 5.0
    rig.node.tick()
    assert rig.node.world.time == 0.0  # it does not start the world over by itself
    rig.goal(gid=8)  # a new goal is a new run, from where this world has the robot
    assert rig.node.state is SimState.RUNNING
    rig.advance(0.5)
    assert rig.outcomes()[-1].reason == ""


def test_a_fresh_start_with_no_open_goal_waits_for_one(tmp_path: Path) -> None:
    net = MemoryNetwork()
    holder = MemoryBus(net)
    done = GoalStatus(Header(0.0, 1), 7, 10.5, 1.5, None, "succeeded", "")
    holder.serve(T.goal_status, lambda: done)
    rig = Rig(tmp_path, net=net)
    assert rig.node.state is SimState.PAUSED


def test_a_non_finite_command_never_reaches_the_world(tmp_path: Path) -> None:
    """NaN/inf in v or w: dropped and counted by the codec's finiteness rule, before the
    world; the robot drives on the last good command (and stops when that goes stale)."""
    rig = Rig(tmp_path)
    rig.goal()
    bad = bad_payloads.non_finite_twists()
    for payload in bad:
        rig.cmd(1.0)
        rig.stack.publish_raw(T.cmd_vel, payload)
        rig.advance(0.05)
    assert rig.node.bus.dropped == {T.cmd_vel: len(bad)}
    assert rig.node.world.state.v > 0.1  # the good commands drove it
    st = rig.node.world.state
    assert all(math.isfinite(x) for x in (st.x, st.y, st.yaw, st.v, st.w))
    assert all(math.isfinite(p.pose.x + p.pose.y + p.pose.yaw) for p in rig.poses())
    for i in range(60):  # only NaN from here on: as good as no command, it brakes
        rig.stack.publish_raw(T.cmd_vel, bad[i % len(bad)])
        rig.advance(0.05)
    assert rig.node.world.state.v == 0.0
    assert rig.node.bus.dropped_total == len(bad) + 60


def test_the_fleets_other_robots_are_obstacles_where_their_worlds_put_them(
    tmp_path: Path,
) -> None:
    rig = Rig(tmp_path, fleet=("robot1",))
    other = Topics("robot1")
    rig.stack.publish(other.pose, PoseStamped(Header(7.0, 1), Pose2D(3.5, 1.5, math.pi / 2)))
    rig.stack.publish(other.odom, Twist(Header(7.0, 1), 0.5, 0.0))
    rig.goal()
    rig.advance(0.125)
    tracked = [m for k, m in rig.frames if isinstance(m, TrackedObstacles)][-1].obstacles
    assert [(o.id, o.x, o.y, o.radius) for o in tracked] == [(PEER_ID, 3.5, 1.5, 0.25)]
    assert tracked[0].vx == pytest.approx(0.0, abs=1e-12)
    assert tracked[0].vy == pytest.approx(0.5)
    for _ in range(100):  # straight at it: the discs touch at x = 3.0
        rig.cmd(1.0)
        rig.advance(0.125)
        if not rig.node.running:
            break
    last = rig.outcomes()[-1]
    assert (last.state, last.hit) == ("collision", "robot:robot1")
    assert 3.0 < last.x <= 3.0 + 1.0 * DT  # the first step whose end pose overlaps it


def test_a_fleets_robot_starts_where_its_section_says(tmp_path: Path) -> None:
    rig = Rig(tmp_path, start=(5.5, 6.5, 1.0), goal=(9.5, 9.5))
    pose = rig.poses()[-1].pose
    assert (pose.x, pose.y, pose.yaw) == (5.5, 6.5, 1.0)
    assert rig.outcomes()[-1].distance_to_goal == pytest.approx(math.dist((5.5, 6.5), (9.5, 9.5)))
    with pytest.raises(ConfigError, match="world_sim: the start state"):
        Rig(tmp_path, grid=WALLED, start=(4.5, 1.5, 0.0))


def test_a_robot_of_the_fleet_at_rest_parked_after_is_no_longer_tracked(tmp_path: Path) -> None:
    rig = Rig(tmp_path, fleet=("robot1",))
    other = Topics("robot1")
    rig.stack.publish(other.pose, PoseStamped(Header(7.0, 1), Pose2D(3.5, 1.5, 0.0)))

    def tracked_after(stamp: float, v: float) -> list[int]:
        rig.stack.publish(other.odom, Twist(Header(stamp, 1), v, 0.0))
        rig.wall += 0.2  # over paused_period: the paused world publishes a frame
        rig.node.tick()
        last = [m for k, m in rig.frames if isinstance(m, TrackedObstacles)][-1]
        return [o.id for o in last.obstacles]

    assert tracked_after(7.0, 0.0) == [PEER_ID]  # at rest since 7.0 s of its clock
    assert tracked_after(8.9, 0.0) == [PEER_ID]
    assert tracked_after(9.0, 0.0) == []  # parked_after (2 s): a static obstacle now
    assert rig.node.world.collision_at(rig.node.world.state, 0.0) is None
    assert rig.node.world.peers[0].parked
    assert tracked_after(9.1, 0.3) == [PEER_ID]  # it moves again: a mover again
