"""common.node: inputs with a maximum age on the node's clock, pose pairing by stamp, per-key
sequence numbers, the node clock of a time base, and the heartbeat, on the in-memory bus."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import threading
import time
from pathlib import Path
from typing import Any, Literal

import msgpack
import numpy as np
import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.clock import SimClock, WallClock
from common.codec import encode
from common.config import ConfigError
from common.kinematics import RobotParams
from common.messages import (
    Header,
    Pose2D,
    PoseStamped,
    Scan,
    ServiceStatus,
    TrackedObstacle,
    TrackedObstacles,
    Twist,
)
from common.node import (
    STATUS_PERIOD,
    FileKey,
    Heartbeat,
    Latest,
    Node,
    NodeContext,
    Override,
    PoseHistory,
    ScanPairing,
    ServiceSpec,
    SpecError,
    make_clock,
    movers_of,
    scan_ends_at,
    service_config,
)
from common.stack import parse_stack
from common.topics import Topics

TOPICS = Topics("node-test")


def pose(stamp: float, x: float = 0.0, seq: int = 1) -> PoseStamped:
    return PoseStamped(Header(stamp, seq), Pose2D(x, 0.0, 0.0))


def ctx(bus: MemoryBus, clock: SimClock | WallClock, name: str = "svc") -> NodeContext[None]:
    return NodeContext(
        name, bus, TOPICS, clock, None, RobotParams(), "sim", Path("/"), logging.getLogger("t")
    )


# ---------------------------------------------------------------- the clocks


def test_sim_clock_follows_stamps_forward_and_restarts_only_far_back() -> None:
    c = SimClock()
    assert c.now() == 0.0
    c.advance(2.5)
    assert c.now() == 2.5
    c.advance(2.0)  # a late message: ignored
    assert c.now() == 2.5
    c.advance(1.5)  # exactly RESTART behind: still a late message
    assert c.now() == 2.5
    c.advance(1.25)  # farther back: the sim restarted
    assert c.now() == 1.25


def test_make_clock_sim_follows_the_clock_key_and_wall_is_monotonic() -> None:
    net = MemoryNetwork()
    bus, world = MemoryBus(net), MemoryBus(net)
    clock, sub = make_clock("sim", bus, TOPICS)
    assert isinstance(clock, SimClock)
    assert sub is not None
    assert clock.now() == 0.0
    world.publish(TOPICS.clock, Header(3.5, 1))
    assert clock.now() == 3.5
    world.publish(str(TOPICS.pose), Header(9.0, 1))  # another key does not move it
    assert clock.now() == 3.5
    sub.undeclare()
    world.publish(TOPICS.clock, Header(4.0, 2))
    assert clock.now() == 3.5
    wall, none = make_clock("wall", bus, TOPICS)
    assert isinstance(wall, WallClock)
    assert none is None
    a = wall.now()
    assert wall.now() >= a


# ---------------------------------------------------------------- Latest


def test_latest_is_fresh_up_to_max_age_after_arrival_on_the_node_clock() -> None:
    clock = SimClock()
    slot: Latest[PoseStamped] = Latest("pose", 0.5, clock)
    assert slot.fresh() is None
    assert slot.last() is None
    assert slot.age() == math.inf
    assert slot.why_not() == "no pose yet"
    assert slot.count == 0
    clock.advance(1.0)
    msg = pose(100.0)  # the sender's stamp plays no part in the age
    slot.put(msg)
    assert slot.count == 1
    assert slot.age() == 0.0
    assert slot.fresh() is msg
    assert slot.why_not() == ""
    clock.advance(1.5)
    assert slot.age() == 0.5
    assert slot.fresh() is msg  # exactly max_age old: still fresh
    clock.advance(1.75)
    assert slot.age() == 0.75
    assert slot.fresh() is None
    assert slot.last() is msg
    assert slot.why_not() == "pose stale (0.75 s)"
    newer = pose(0.0, seq=2)
    slot.put(newer)
    assert slot.count == 2
    assert slot.age() == 0.0
    assert slot.fresh() is newer


def test_a_message_from_before_a_sim_restart_is_not_fresh() -> None:
    clock = SimClock()
    slot: Latest[PoseStamped] = Latest("keypoint", 1.0, clock)
    clock.advance(10.0)
    slot.put(pose(10.0))
    clock.advance(50.0)
    assert slot.fresh() is None  # stale: 40 s old
    clock.advance(0.5)  # the sim restarted
    assert clock.now() == 0.5
    assert slot.fresh() is None  # still from the old run
    assert slot.why_not().startswith("keypoint stale")


def test_latest_with_infinite_max_age_never_goes_stale() -> None:
    clock = SimClock()
    slot: Latest[PoseStamped] = Latest("scan", math.inf, clock)
    slot.put(pose(0.0))
    clock.advance(1e6)
    assert slot.fresh() is not None
    assert slot.why_not() == ""


def test_node_latest_stores_arrivals_and_wakes_the_node() -> None:
    net = MemoryNetwork()
    bus, sender = MemoryBus(net), MemoryBus(net)
    clock = SimClock()
    node = Node(ctx(bus, clock))
    slot = node.latest("pose", TOPICS.pose, PoseStamped, 0.25)
    assert slot.fresh() is None
    assert not node.wake.is_set()
    clock.advance(2.0)
    sender.publish(TOPICS.pose, pose(0.0, 1.5))
    assert node.wake.is_set()
    got = slot.fresh()
    assert got is not None
    assert got.pose.x == 1.5
    clock.advance(2.25)
    assert slot.fresh() is not None
    clock.advance(2.5)
    assert slot.fresh() is None
    assert slot.why_not() == "pose stale (0.50 s)"
    node.close()
    sender.publish(TOPICS.pose, pose(0.0, 9.0))  # undeclared: no longer stored
    assert slot.count == 1


# ---------------------------------------------------------------- PoseHistory


def test_pose_history_sorts_late_arrivals_and_clears_on_a_restart() -> None:
    h = PoseHistory()
    h.put(pose(2.0, x=2.0))
    h.put(pose(1.5, x=1.5))  # out of order (not a restart: less than 1 s back)
    h.put(pose(2.5, x=2.5))
    # between 1.5 and 2.0, the late arrival in its place (not between 1.5 and 2.5, 1 s apart)
    p = h.at(1.75, 0.6)
    assert p is not None
    assert p.pose.x == pytest.approx(1.75)
    assert h.at(1.75, 0.49) is None  # those neighbours are 0.5 s apart
    h.put(pose(0.25, x=0.25))  # more than 1 s behind the newest: the sender restarted
    assert h.at(2.0, 0.1) is None
    assert h.newest_stamp() == 0.25
    p = h.at(0.25, 0.5)
    assert p is not None
    assert p.pose.x == 0.25


def test_pose_history_keeps_the_newest_poses_only() -> None:
    h = PoseHistory(keep=3)
    for i in range(5):
        h.put(pose(float(i) * 0.5, x=float(i)))
    assert h.at(0.0, 0.6) is None  # dropped
    assert h.at(0.5, 0.6) is None  # dropped
    p = h.at(1.0, 0.6)
    assert p is not None
    assert p.pose.x == 2.0


# ---------------------------------------------------------------- Node


def test_header_counts_seq_per_key_independently() -> None:
    clock = SimClock()
    node = Node(ctx(MemoryBus(), clock))
    clock.advance(4.5)
    seqs = [(k, node.header(k).seq) for k in ("a", "a", "b", "a", "b", "c")]
    assert seqs == [("a", 1), ("a", 2), ("b", 1), ("a", 3), ("b", 2), ("c", 1)]
    assert node.header("a").stamp == 4.5  # now on the node's clock
    assert node.header("a", 1.25) == Header(1.25, 5)  # or the stamp given
    assert node.header("d", -1.0).stamp == 0.0  # never below 0


def test_a_base_node_waits_for_nothing_and_holds_nothing() -> None:
    node = Node(ctx(MemoryBus(), SimClock()))
    assert node.waiting_for() == []
    assert node.detail == ""
    node.start()
    node.tick()
    node.close()
    node.close()  # idempotent


def test_movers_of_a_tracker_message() -> None:
    assert movers_of(None) == []
    msg = TrackedObstacles(Header(0.0, 1), (TrackedObstacle(3, 1.0, 2.0, 0.5, -0.5, 0.3),))
    assert movers_of(msg) == [TrackedObstacle(3, 1.0, 2.0, 0.5, -0.5, 0.3)]


def test_scan_ends_at_a_pose() -> None:
    p = PoseStamped(Header(0.0, 1), Pose2D(1.0, 2.0, math.pi / 2))
    scan = Scan(Header(0.0, 1), 0.0, math.pi / 2, 6.0, np.array([1.0, 6.0], dtype=np.float32))
    ends, hit = scan_ends_at(p, scan)
    assert hit.tolist() == [True, False]  # a beam at range_max has no return
    np.testing.assert_allclose(ends, [[1.0, 3.0], [-5.0, 2.0]], atol=1e-12)


# ---------------------------------------------------------------- Heartbeat


class Waiting(Node):
    def __init__(self, c: NodeContext) -> None:
        super().__init__(c)
        self.needs = ["map"]

    def waiting_for(self) -> list[str]:
        return list(self.needs)


def test_heartbeat_is_starting_until_the_node_has_its_inputs_and_sees_its_peers() -> None:
    net = MemoryNetwork()
    bus, viewer, peer = MemoryBus(net), MemoryBus(net), MemoryBus(net)
    statuses: list[ServiceStatus] = []
    viewer.subscribe(TOPICS.status("svc"), ServiceStatus, statuses.append)
    c = ctx(bus, SimClock())
    node = Waiting(c)
    hb = Heartbeat(c, node, ["svc", "other"])  # itself is no peer
    hb.poll(force=True)
    assert statuses[-1].state == "starting"
    assert statuses[-1].detail == "waiting for: map, service other"
    assert statuses[-1].name == "svc"
    n = len(statuses)
    hb.poll()  # nothing changed, within STATUS_PERIOD: no repeat
    assert len(statuses) == n
    node.needs = []
    hb.poll()
    assert statuses[-1].detail == "waiting for: service other"
    token = peer.announce(TOPICS.alive("other"))
    node.detail = "holding the robot"
    hb.poll()
    assert statuses[-1].state == "ready"
    assert statuses[-1].detail == "holding the robot"
    token.undeclare()
    hb.poll()
    assert statuses[-1].state == "starting"
    assert [s.header.seq for s in statuses] == list(range(1, len(statuses) + 1))
    hb.publish("stopping")
    assert statuses[-1].state == "stopping"
    hb.close()


def test_heartbeat_counts_what_its_bus_dropped() -> None:
    net = MemoryNetwork()
    bus, sender = MemoryBus(net), MemoryBus(net)
    statuses: list[ServiceStatus] = []
    sender.subscribe(TOPICS.status("svc"), ServiceStatus, statuses.append)
    c = ctx(bus, SimClock())
    node = Node(c)
    node.latest("odom", TOPICS.odom, Twist, 1.0)
    hb = Heartbeat(c, node, ["svc"])
    sender.publish_raw(TOPICS.odom, b"\x93not a message")
    hb.poll(force=True)
    assert statuses[-1].state == "ready"
    assert statuses[-1].dropped == 1
    # a Twist of another release is refused too: counted apart on the bus, in the status too
    other = msgpack.unpackb(encode(Twist(Header(0.0, 1), 0.0, 0.0)))
    other["_type"] = "Twist/2"
    sender.publish_raw(TOPICS.odom, msgpack.packb(other))
    hb.poll(force=True)
    assert (bus.dropped_total, bus.other_release_total) == (1, 1)
    assert statuses[-1].dropped == 2


def test_the_heartbeat_repeats_itself_from_its_own_thread_and_says_how_long_a_tick_runs() -> None:
    net = MemoryNetwork()
    bus, viewer = MemoryBus(net), MemoryBus(net)
    statuses: list[ServiceStatus] = []
    viewer.subscribe(TOPICS.status("svc"), ServiceStatus, statuses.append)
    c = ctx(bus, SimClock())
    hb = Heartbeat(c, Node(c), [])
    hb.poll(force=True)
    assert statuses[-1].state == "ready"
    assert statuses[-1].busy == 0.0
    hb.begin_tick()  # a tick that does not end: the loop is stuck in it
    hb.start_pulse()
    try:
        deadline = time.monotonic() + 10.0
        while len(statuses) < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert len(statuses) >= 3  # repeated with the loop stuck: the process is not frozen
        assert statuses[-1].state == "ready"
        assert statuses[-1].busy >= STATUS_PERIOD  # ... and says how long it has been stuck
        assert statuses[-1].busy > statuses[-2].busy
        hb.end_tick()
        assert hb.busy() == 0.0
    finally:
        hb.close()
    n = len(statuses)
    time.sleep(1.5 * STATUS_PERIOD)
    assert len(statuses) == n  # closed: no more


def test_two_threads_publishing_the_status_keep_its_seq_in_wire_order() -> None:
    """The loop's status and the pulse's at once: the one numbered second is never sent
    first (a receiver would count a restart and a missed message)."""
    net = MemoryNetwork()
    bus, viewer = MemoryBus(net), MemoryBus(net)
    c = ctx(bus, SimClock())
    hb = Heartbeat(c, Node(c), [])
    seqs: list[int] = []
    other = threading.Thread(target=hb.publish, args=("ready",))

    def on_status(msg: ServiceStatus) -> None:
        if msg.header.seq == 1:  # still sending the first: the other thread publishes now
            other.start()
            other.join(timeout=0.2)  # done by then if nothing holds it back
        seqs.append(msg.header.seq)

    viewer.subscribe(TOPICS.status("svc"), ServiceStatus, on_status)
    hb.publish("ready")
    other.join(timeout=10.0)
    assert seqs == [1, 2]
    hb.close()


# ---------------------------------------------------------------- service_config


def test_service_config_builds_a_section_or_names_file_and_key(tmp_path: Path) -> None:
    from services.global_planner.config import GlobalPlannerConfig

    p = tmp_path / "stack.yaml"
    data = {
        "services": ["global_planner"],
        "time_base": "sim",
        "robot": {},
        "global_planner": {"replan_interval": 2.0},
    }
    loaded = parse_stack(data, p)
    cfg = service_config(loaded, "global_planner", GlobalPlannerConfig)
    assert cfg == GlobalPlannerConfig(replan_interval=2.0)
    with pytest.raises(ConfigError) as info:
        service_config(loaded, "map_server", GlobalPlannerConfig)
    assert (
        str(info.value) == f"{p.resolve()}: this file does not run 'map_server' (not in services)"
    )
    bad = parse_stack({**data, "global_planner": {"replan_intervall": 2.0}}, p)
    with pytest.raises(ConfigError) as info:
        service_config(bad, "global_planner", GlobalPlannerConfig)
    msg = str(info.value)
    assert msg.startswith(f"{p.resolve()}: global_planner: unknown key 'replan_intervall'")
    assert "\n" not in msg


# ---------------------------------------------------------------- a service as data


@dataclasses.dataclass(frozen=True)
class ViewConfig:
    sink: Literal["rrd", "serve"] = "rrd"  # [-]
    rrd: str = "out.rrd"  # [-]
    scenario: str | None = None  # [-]

    def __post_init__(self) -> None:
        if not self.rrd.endswith(".rrd"):
            raise ValueError(f"rrd must name an .rrd file, got {self.rrd!r}")


def view_spec(**changes: object) -> ServiceSpec[ViewConfig]:
    fields: dict[str, Any] = {
        "name": "view",
        "config": ViewConfig,
        "make_node": Node,
        "role": "observer",
        "inputs": ("pose", "map"),
        "outputs": (),
        "files": (FileKey("scenario", "scenario"),),
        "overrides": (Override("--sink", "sink"), Override("--rrd", "rrd")),
    }
    return ServiceSpec(**(fields | changes))


def test_a_spec_names_only_registry_topics_and_keys_of_its_section() -> None:
    assert view_spec().choices("sink") == ("rrd", "serve")
    assert view_spec().choices("rrd") is None
    with pytest.raises(SpecError, match="'posture' is no topic"):
        view_spec(inputs=("posture",))
    with pytest.raises(SpecError, match="an observer publishes nothing"):
        view_spec(outputs=("map",))
    with pytest.raises(SpecError, match="no key 'map'"):
        view_spec(files=(FileKey("map", "map"),))
    with pytest.raises(SpecError, match="no key 'out'"):
        view_spec(overrides=(Override("--out", "out"),))
    with pytest.raises(SpecError, match="service name"):
        view_spec(name="a/b")
    view_spec(role="robot", outputs=("map",))  # a robot's service may publish


def test_a_spec_turns_section_keys_into_its_flags_and_back() -> None:
    spec = view_spec()
    argv = spec.argv({"sink": "serve", "rrd": "x.rrd"})
    assert argv == ["--sink", "serve", "--rrd", "x.rrd"]
    with pytest.raises(SpecError, match="no flag overrides 'scenario'"):
        spec.argv({"scenario": "s.yaml"})
    parser = argparse.ArgumentParser()
    for o in spec.overrides:
        parser.add_argument(o.flag, dest=o.key, default=None)
    assert spec.overridden(ViewConfig(), parser.parse_args(argv)) == ViewConfig("serve", "x.rrd")
    unchanged = ViewConfig(rrd="keep.rrd")
    assert spec.overridden(unchanged, parser.parse_args([])) is unchanged
    with pytest.raises(ConfigError, match=r"view: the command line: rrd must name an \.rrd"):
        spec.overridden(ViewConfig(), parser.parse_args(["--rrd", "x.txt"]))


def test_a_node_context_is_typed_by_its_config() -> None:
    net = MemoryNetwork()
    c: NodeContext[ViewConfig] = NodeContext(
        "view", MemoryBus(net), TOPICS, SimClock(), ViewConfig(), RobotParams()
    )
    assert c.config.sink == "rrd"  # mypy knows the field: ctx.config is a ViewConfig


# ---------------------------------------------------------------- placing scans at their stamp


def _pose(stamp: float, x: float, y: float, yaw: float = 0.0, seq: int = 1) -> PoseStamped:
    return PoseStamped(Header(stamp, seq), Pose2D(x, y, yaw))


def test_pose_at_a_recorded_stamp_is_that_pose() -> None:
    h = PoseHistory()
    p = _pose(1.0, 2.0, 3.0)
    h.put(_pose(0.9, 0.0, 0.0))
    h.put(p)
    assert h.at(1.0, 0.25) is p


def test_pose_between_two_is_interpolated_with_the_yaw_the_short_way_round() -> None:
    h = PoseHistory()
    h.put(_pose(1.0, 0.0, 0.0, math.pi - 0.1))
    h.put(_pose(1.2, 2.0, -4.0, -math.pi + 0.1, seq=2))
    p = h.at(1.05, 0.25)
    assert p is not None
    assert p.header.stamp == 1.05
    assert p.pose.x == pytest.approx(0.5)
    assert p.pose.y == pytest.approx(-1.0)
    assert p.pose.yaw == pytest.approx(math.pi - 0.05)  # through pi, not through 0


def test_pose_after_the_newest_or_in_a_wide_gap_is_none() -> None:
    h = PoseHistory()
    assert h.at(1.0, 0.25) is None
    h.put(_pose(1.0, 0.0, 0.0))
    h.put(_pose(2.0, 1.0, 0.0, seq=2))
    assert h.at(2.01, 0.25) is None  # newer than every pose: wait, never extrapolate
    assert h.at(1.5, 0.25) is None  # the poses around it are 1 s apart
    assert h.at(0.5, 0.25) is None  # older than every pose
    assert h.newest_stamp() == 2.0


def test_scan_pairing_waits_for_the_pose_of_its_stamp_then_places_it_once() -> None:
    clock = SimClock()
    h = PoseHistory()
    pairing = ScanPairing(h, 0.25, clock)
    scan = Scan(Header(1.05, 7), 0.0, 1.0, 5.0, np.ones(3, dtype=np.float32))
    h.put(_pose(1.0, 0.0, 0.0))
    pairing.put(scan)
    assert pairing.take_new() is None
    assert pairing.waiting == 1
    h.put(_pose(1.1, 1.0, 0.0, seq=2))
    placed = pairing.take_new()
    assert placed is not None
    assert placed[0] is scan
    assert placed[1].pose.x == pytest.approx(0.5)
    assert pairing.take_new() is None  # once
    assert pairing.newest(0.5) is not None  # ... but the newest stays on hand while fresh
    clock.advance(0.6)
    assert pairing.newest(0.5) is None
    pairing.put(Scan(Header(0.5, 8), 0.0, 1.0, 5.0, np.ones(3, dtype=np.float32)))
    assert pairing.take_new() is None
    assert pairing.unplaced == 1  # older than every pose: dropped, counted
    assert pairing.waiting == 0
