"""common.bus.Bus over MemoryTransport (MemoryBus): the in-process bus node tests use, through
the real codec."""

from __future__ import annotations

import logging

import msgpack
import numpy as np
import pytest

from common.bus import (
    DROPPABLE,
    RELIABLE,
    Bus,
    BusError,
    MemoryBus,
    MemoryNetwork,
    MemoryTransport,
    QoS,
)
from common.codec import WIRE_VERSION, encode
from common.messages import Header, MapMsg, PathMsg, Pose2D, PoseStamped, ServiceStatus, Twist
from common.topics import Topics

T = Topics("test")
H = Header(1.0, 1)


def pose(seq: int, x: float = 1.0) -> PoseStamped:
    return PoseStamped(Header(0.1 * seq, seq), Pose2D(x, 2.0, 0.5))


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_memory_bus_is_a_bus_over_a_memory_transport() -> None:
    bus: Bus = MemoryBus()
    assert isinstance(bus.transport, MemoryTransport)
    bus.close()


def test_a_plain_bus_over_a_memory_transport_talks_to_memory_buses() -> None:
    net = MemoryNetwork()
    plain, mem = Bus(MemoryTransport(net)), MemoryBus(net)
    got: list[PoseStamped] = []
    mem.subscribe(T.pose, PoseStamped, got.append)
    plain.publish(T.pose, pose(1))
    assert [p.header.seq for p in got] == [1]
    plain.close()
    mem.publish(T.pose, pose(2))
    assert [p.header.seq for p in got] == [1, 2]


def test_publish_subscribe_goes_through_the_codec() -> None:
    bus = MemoryBus()
    got: list[PoseStamped] = []
    bus.subscribe(T.pose, PoseStamped, got.append)
    sent = pose(1)
    bus.publish(T.pose, sent)
    bus.publish(T.cmd_vel, Twist(H, 1.0, 0.0))  # another key: not delivered
    assert got == [sent]
    assert got[0] is not sent  # decoded from bytes, not handed over
    path = PathMsg(H, np.arange(6.0).reshape(3, 2), np.zeros((0, 2)))
    paths: list[PathMsg] = []
    bus.subscribe(T.path, PathMsg, paths.append)
    bus.publish(T.path, path)
    assert paths == [path]
    assert not paths[0].poses.flags.writeable


def test_wildcards_undeclare_and_several_subscribers() -> None:
    bus = MemoryBus()
    every: list[object] = []
    statuses: list[ServiceStatus] = []
    sub_all = bus.subscribe(T.everything, PoseStamped, every.append)
    bus.subscribe(T.status_all, ServiceStatus, statuses.append)
    bus.publish(T.pose, pose(1))
    bus.publish(T.status("sim"), ServiceStatus(H, "sim", 1, "h", "ready", 0.0, 0))
    assert len(every) == 1  # the ServiceStatus reached it too, but it wanted PoseStamped
    assert bus.dropped == {T.status("sim"): 1}
    assert [s.name for s in statuses] == ["sim"]
    sub_all.undeclare()
    sub_all.undeclare()  # idempotent
    bus.publish(T.pose, pose(2))
    assert len(every) == 1


def test_buses_on_one_network_hear_each_other_and_close_alone() -> None:
    net = MemoryNetwork()
    a, b = MemoryBus(net), MemoryBus(net)
    got: list[PoseStamped] = []
    b.subscribe(T.pose, PoseStamped, got.append)
    a.publish(T.pose, pose(1))
    assert [p.header.seq for p in got] == [1]
    a.close()
    a.close()  # idempotent
    with pytest.raises(BusError):
        a.publish(T.pose, pose(2))
    b.publish(T.pose, pose(3))  # b still works, hearing itself
    assert [p.header.seq for p in got] == [1, 3]


def test_serve_and_get() -> None:
    net = MemoryNetwork()
    server, client = MemoryBus(net), MemoryBus(net)
    grid_msg = MapMsg(H, 3, 2, 0.5, (1.0, 2.0), bytes([0, 1, 0, 0, 0, 1]))
    latest: list[MapMsg] = []
    server.serve(T.map, lambda: latest[-1] if latest else None)
    assert client.get(T.map, MapMsg, timeout=0.1) is None  # nothing to serve yet
    latest.append(grid_msg)
    got = client.get(T.map, MapMsg, timeout=0.1)
    assert got == grid_msg
    assert got is not grid_msg
    assert client.get(T.pose, PoseStamped, timeout=0.1) is None  # nobody serves it
    # a plain key (no type of its own) with the wrong type: dropped, counted
    assert client.get(str(T.map), PoseStamped, timeout=0.1) is None
    assert client.dropped == {T.map: 1}
    with pytest.raises(ValueError, match="timeout"):
        client.get(T.map, MapMsg, timeout=0)


def test_a_failing_provider_is_logged_and_answers_nothing(caplog: pytest.LogCaptureFixture) -> None:
    bus = MemoryBus()

    def broken() -> MapMsg:
        raise RuntimeError("no map yet")

    bus.serve(T.map, broken)
    with caplog.at_level(logging.ERROR, logger="zennav.bus"):
        assert bus.get(T.map, MapMsg) is None
    assert "provider" in caplog.text
    assert "no map yet" in caplog.text


def test_bad_payloads_are_dropped_counted_and_logged_rate_limited(
    caplog: pytest.LogCaptureFixture,
) -> None:
    clock = FakeClock()
    bus = MemoryBus(clock=clock)
    got: list[PoseStamped] = []
    bus.subscribe(T.pose, PoseStamped, got.append)
    with caplog.at_level(logging.WARNING, logger="zennav.bus"):
        bus.publish_raw(T.pose, b"\xc1garbage")
        bus.publish_raw(T.pose, encode(Twist(H, 1, 2)))  # valid bytes, wrong type
        bus.publish_raw(T.pose, encode(pose(1))[:-2])  # truncated
        bus.publish(T.pose, pose(2))
        assert [p.header.seq for p in got] == [2]
        assert bus.dropped == {T.pose: 3}
        assert bus.dropped_total == 3
        assert len(caplog.records) == 1  # one line per key per 5 s
        assert T.pose in caplog.records[0].getMessage()
        assert "PoseStamped" in caplog.records[0].getMessage()
        bus.publish_raw(T.cmd_vel, b"x")  # no subscriber: nobody decodes, nothing counted
        assert bus.dropped == {T.pose: 3}
        clock.now += 5.0
        bus.publish_raw(T.pose, b"")
        assert len(caplog.records) == 2
        assert "+2 more" in caplog.records[1].getMessage()
    assert bus.dropped == {T.pose: 4}


def test_callback_exceptions_are_logged_and_do_not_kill_the_subscription(
    caplog: pytest.LogCaptureFixture,
) -> None:
    bus = MemoryBus()
    got: list[int] = []

    def flaky(msg: PoseStamped) -> None:
        if msg.header.seq == 1:
            raise ValueError("boom")
        got.append(msg.header.seq)

    bus.subscribe(T.pose, PoseStamped, flaky)
    with caplog.at_level(logging.ERROR, logger="zennav.bus"):
        bus.publish(T.pose, pose(1))
        bus.publish(T.pose, pose(2))
    assert got == [2]
    assert bus.dropped == {}  # a callback failing is not a bad payload
    (record,) = caplog.records
    assert record.exc_info is not None
    assert "boom" in caplog.text


def test_callbacks_may_publish_and_subscribe() -> None:
    bus = MemoryBus()
    echoed: list[Twist] = []
    bus.subscribe(T.cmd_vel, Twist, echoed.append)
    bus.subscribe(T.pose, PoseStamped, lambda p: bus.publish(T.cmd_vel, Twist(p.header, 1, 0)))
    bus.publish(T.pose, pose(5))
    assert [t.header.seq for t in echoed] == [5]


def test_announce_alive_and_watch() -> None:
    net = MemoryNetwork()
    a, b = MemoryBus(net), MemoryBus(net)
    changes: list[tuple[str, bool]] = []
    token = a.announce(T.alive("sim"))
    b.watch_alive(T.alive_prefix, lambda key, alive: changes.append((key, alive)))
    assert changes == [(T.alive("sim"), True)]  # the present tokens first
    a.announce(T.alive("planner"))
    b.announce(Topics("other").alive("sim"))  # another robot: not under the prefix
    assert b.alive(T.alive_prefix) == [T.alive("planner"), T.alive("sim")]
    token.undeclare()
    assert b.alive(T.alive_prefix) == [T.alive("planner")]
    a.close()  # a dies: its tokens go
    assert b.alive(T.alive_prefix) == []
    assert changes == [
        (T.alive("sim"), True),
        (T.alive("planner"), True),
        (T.alive("sim"), False),
        (T.alive("planner"), False),
    ]


def test_invalid_keys_are_value_errors() -> None:
    bus = MemoryBus()
    with pytest.raises(ValueError, match="key expression"):
        bus.publish("a//b", pose(1))
    with pytest.raises(ValueError, match="key expression"):
        bus.subscribe("", PoseStamped, lambda _m: None)
    with pytest.raises(ValueError, match="key expression"):
        bus.announce("a/**/**")


def test_context_manager_closes() -> None:
    with MemoryBus() as bus:
        bus.publish(T.pose, pose(1))
    with pytest.raises(BusError):
        bus.subscribe(T.pose, PoseStamped, lambda _m: None)


def from_release(msg: PoseStamped, tag: str) -> bytes:
    """``msg`` as another release would send it: the same fields, another type tag."""
    doc = msgpack.unpackb(encode(msg), raw=False)
    doc["_type"] = tag
    out = msgpack.packb(doc, use_bin_type=True)
    assert isinstance(out, bytes)
    return out


def test_another_release_is_counted_apart_and_logged_once_per_key(
    caplog: pytest.LogCaptureFixture,
) -> None:
    clock = FakeClock()
    bus = MemoryBus(clock=clock)
    got: list[PoseStamped] = []
    bus.subscribe(T.pose, PoseStamped, got.append)
    bus.subscribe(str(T.odom), PoseStamped, got.append)  # a plain key: any type
    with caplog.at_level(logging.WARNING, logger="zennav.bus"):
        bus.publish_raw(T.pose, from_release(pose(1), "PoseStamped"))  # the release before
        bus.publish_raw(T.pose, from_release(pose(2), f"PoseStamped/{WIRE_VERSION + 1}"))
        clock.now += 60.0  # not rate-limited: once per key for the bus's lifetime
        bus.publish_raw(T.pose, from_release(pose(3), "PoseStamped"))
        bus.publish_raw(T.odom, from_release(pose(4), "PoseStamped"))
        bus.publish(T.pose, pose(5))
    assert [p.header.seq for p in got] == [5]
    assert bus.other_release == {T.pose: 3, T.odom: 1}
    assert bus.other_release_total == 4
    assert bus.dropped == {}  # not bad payloads
    assert bus.dropped_total == 0
    assert [r.getMessage() for r in caplog.records] == [
        f"messages on {key} come from another release of zennav "
        f"(wire version 1, ours {WIRE_VERSION}); dropping them"
        for key in (T.pose, T.odom)
    ]
    assert all(r.levelno == logging.WARNING for r in caplog.records)


def test_a_reply_from_another_release_is_counted_apart() -> None:
    bus = MemoryBus()
    bus.serve_raw(T.map, lambda: from_release(pose(1), "PoseStamped"))
    assert bus.get(str(T.map), PoseStamped) is None  # a plain key: any type
    assert bus.other_release == {T.map: 1}
    assert bus.dropped == {}


def test_qos_is_asked_once_per_key() -> None:
    asked: list[str] = []

    def qos(key: str) -> QoS:
        asked.append(key)
        return DROPPABLE if key == T.pose else RELIABLE

    bus = MemoryBus(qos=qos)  # the memory transport ignores QoS but takes it
    got: list[PoseStamped] = []
    bus.subscribe(T.pose, PoseStamped, got.append)
    for seq in range(3):
        bus.publish(T.pose, pose(seq))
        bus.publish(T.cmd_vel, Twist(H, 1.0, 0.0))
    assert asked == [T.pose, T.cmd_vel]
    assert len(got) == 3


def test_the_qos_presets() -> None:
    assert RELIABLE == QoS() == QoS(reliable=True, block=True, express=False)
    assert not DROPPABLE.block
    assert DROPPABLE.express

    def not_qos(_key: str) -> QoS:
        return "fast"  # type: ignore[return-value]

    with pytest.raises(TypeError, match="must return a QoS"):
        MemoryBus(qos=not_qos).publish(T.pose, pose(1))
