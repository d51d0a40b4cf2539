"""services.recorder.node on the in-memory bus: every key of the robot into one MCAP file, read
back with the mcap reader: a channel per key, the counts sent, every JSON message valid against
its schema and equal to what was sent, the Foxglove view channels valid against Foxglove's
schemas, and what the recorder had to drop counted in the file."""

from __future__ import annotations

import json
import logging
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from common import messages as m
from common.bus import MemoryBus, MemoryNetwork
from common.clock import SimClock
from common.config import ConfigError, build
from common.json_form import from_json
from common.kinematics import RobotParams
from common.node import NodeContext
from common.topics import Topics
from services.recorder.config import RecorderConfig
from services.recorder.node import RecorderNode, out_path

T = Topics("rec")


def node(tmp_path: Path, net: MemoryNetwork, **cfg: Any) -> RecorderNode:
    config = build(RecorderConfig, cfg)
    ctx = NodeContext(
        "recorder",
        MemoryBus(net),
        T,
        SimClock(),
        config,
        RobotParams(),
        log=logging.getLogger("test.recorder"),
    )
    return RecorderNode(ctx, out=tmp_path / "run.mcap")


def traffic() -> list[tuple[str, m.Message]]:
    h = m.Header
    grid = bytes([0, 1, 0, 0, 0, 0])
    out: list[tuple[str, m.Message]] = [
        (T.map, m.MapMsg(h(0.5, 1), 3, 2, 1.0, (0.0, 0.0), grid, 1)),
        (T.goal, m.Goal(h(0.5, 1), 2.0, 1.0, None, 5)),
        (
            T.path,
            m.PathMsg(h(0.6, 1), np.array([[0.0, 0.0], [2.0, 1.0]]), np.array([[2.0, 1.0]]), 1, 5),
        ),
        (T.status("world_sim"), m.ServiceStatus(h(0.1, 1), "world_sim", 1, "h", "ready", 1, 0)),
    ]
    for i in range(1, 51):
        t = 0.05 * i
        out.append((T.pose, m.PoseStamped(h(t, i), m.Pose2D(0.1 * i, 0.0, 0.0))))
        out.append((T.cmd_vel, m.Twist(h(t, i), 0.5, 0.0)))
        out.append((T.clock, h(t, i)))  # a bare Header: its own stamp and seq
        if i % 5 == 0:
            ranges = np.full(8, 4.0, dtype=np.float32)
            out.append((T.scan, m.Scan(h(t, i // 5), -1.0, 0.25, 4.0, ranges)))
            ob = m.TrackedObstacle(1, 3.0, 1.0, -0.2, 0.0, 0.3)
            out.append((T.obstacles, m.TrackedObstacles(h(t, i // 5), (ob,))))
    return out


def read(path: Path) -> tuple[Any, list[tuple[Any, Any, Any]], dict[str, dict[str, str]]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = list(reader.iter_messages(log_time_order=False))
        meta = {r.name: dict(r.metadata) for r in reader.iter_metadata()}
    return summary, msgs, meta


def test_every_key_recorded_valid_and_equal_with_views(
    tmp_path: Path, foxglove: Callable[[Any, str], None]
) -> None:
    net = MemoryNetwork()
    rec = node(tmp_path, net)
    rec.start()
    pub = MemoryBus(net)
    sent = traffic()
    for key, msg in sent:
        pub.publish(key, msg)
    pub.publish_raw(T.pose, b"garbage")  # dropped and counted by the bus, not recorded
    pub.publish(f"{T.root}/not_in_registry", m.Header(0.0, 1))  # counted as unknown
    pub.publish("zennav/other_robot/pose", sent[-1][1])  # not this robot's: not heard
    rec.tick()
    rec.close()
    assert rec.path == tmp_path / "run.mcap"
    summary, msgs, meta = read(rec.path)
    by_topic = {c.topic: c for c in summary.channels.values()}
    data = {t: c for t, c in by_topic.items() if not t.startswith("view/")}
    assert set(data) == {
        "map",
        "goal",
        "path",
        "status/world_sim",
        "pose",
        "cmd_vel",
        "scan",
        "obstacles",
        "clock",
    }
    assert by_topic["status/world_sim"].metadata["zenoh_key"] == T.status("world_sim")
    counts = Counter(by_topic_of(summary, msg) for _, _, msg in msgs)
    sent_counts = Counter(T.spec_of(k).name for k, _ in sent)  # type: ignore[union-attr]
    sent_counts["status/world_sim"] = sent_counts.pop("status")
    assert {t: counts[t] for t in data} == dict(sent_counts)
    # every data message: valid against its schema, and equal to the one sent
    originals = {(k, header(msg).seq): msg for k, msg in sent}
    for schema, channel, msg in msgs:
        doc = json.loads(msg.data)
        if channel.topic.startswith("view/"):
            foxglove(doc, schema.name)
            continue
        jsonschema.validate(doc, json.loads(schema.data), cls=jsonschema.Draft202012Validator)
        key = channel.metadata["zenoh_key"]
        original = originals[(key, msg.sequence)]
        assert m.messages_equal(from_json(type(original), doc), original)
        assert msg.publish_time == round(header(original).stamp * 1e9)
    # the view channels: one per conversion of each viewed message
    assert counts["view/map"] == 1
    assert counts["view/pose"] == counts["view/tf"] == counts["view/robot"] == 50
    assert counts["view/scan"] == counts["view/obstacles"] == 10
    assert counts["view/path"] == 1
    assert by_topic["view/tf"].metadata == {"view_of": T.pose}
    acct = meta["zennav.recorder"]
    assert (acct["dropped"], acct["undecodable"], acct["unknown_keys"]) == ("0", "1", "1")
    assert acct["failed_writes"] == "0"
    keys = {k: json.loads(v) for k, v in meta["zennav.keys"].items()}
    assert keys[T.pose]["count"] == "50"
    assert keys[T.pose]["missing"] == "0"
    assert "50 msgs" not in rec.detail  # the detail is from before the last messages...
    rec.tick()  # ...and is refreshed at most once a second: still a status line


def header(msg: m.Message) -> m.Header:
    """A message's header (a bare Header, as on ``clock``, is its own)."""
    return msg if isinstance(msg, m.Header) else msg.header  # type: ignore[attr-defined]


def by_topic_of(summary: Any, msg: Any) -> str:
    return str(summary.channels[msg.channel_id].topic)


def test_a_full_queue_drops_and_counts_never_silently(tmp_path: Path) -> None:
    net = MemoryNetwork()
    rec = node(tmp_path, net, queue=3, views=False)
    payload = MemoryBus(net)  # the payloads as the transport hands them over
    from common.codec import encode

    for i in range(1, 6):  # before the writer runs: 3 fit, 2 are dropped
        rec._on_payload(T.pose, encode(m.PoseStamped(m.Header(0.1 * i, i), m.Pose2D(0, 0, 0))))
    assert rec.dropped == {T.pose: 2}
    rec.start()
    rec.close()
    payload.close()
    _, msgs, meta = read(rec.path)
    assert [msg.sequence for _, _, msg in msgs] == [1, 2, 3]
    assert meta["zennav.recorder"]["dropped"] == "2"
    assert json.loads(meta["zennav.recorder"]["dropped_by_key"]) == {T.pose: 2}
    rec.tick()
    assert "2 dropped" in rec.detail


def test_the_key_expression_is_configurable(tmp_path: Path) -> None:
    net = MemoryNetwork()
    rec = node(tmp_path, net, keys=T.pose)
    rec.start()
    pub = MemoryBus(net)
    pub.publish(T.pose, m.PoseStamped(m.Header(0.1, 1), m.Pose2D(0, 0, 0)))
    pub.publish(T.cmd_vel, m.Twist(m.Header(0.1, 1), 0.0, 0.0))
    rec.close()
    summary, _, _ = read(rec.path)
    assert {c.topic for c in summary.channels.values()} == {
        "pose",
        "view/pose",
        "view/tf",
        "view/robot",
    }


def test_a_recorder_never_overwrites(tmp_path: Path) -> None:
    net = MemoryNetwork()
    first = node(tmp_path, net)
    first.start()
    first.close()
    second = node(tmp_path, net)
    second.start()
    second.close()
    assert (first.path.name, second.path.name) == ("run.mcap", "run-2.mcap")


def test_out_template_and_bad_sections() -> None:
    assert out_path("r/zennav-{time}.mcap", 0.0) == Path("r/zennav-19700101T000000Z.mcap")
    with pytest.raises(ConfigError, match=r"out must name an \.mcap file"):
        build(RecorderConfig, {"out": "x.bag"})
    with pytest.raises(ConfigError, match="flush_period must be > 0"):
        build(RecorderConfig, {"flush_period": 0})
