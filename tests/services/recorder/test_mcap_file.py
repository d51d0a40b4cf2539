"""An MCAP file written by RecordingWriter, read back with the mcap reader."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
from mcap.reader import make_reader

from common import messages as m
from common.json_form import from_json
from common.topics import Topics
from services.recorder.mcap_file import RecordingWriter

T = Topics("robot0")


def pose(seq: int, t: float) -> m.PoseStamped:
    return m.PoseStamped(m.Header(t, seq), m.Pose2D(float(seq), -1.0, 0.5))


def test_channels_schemas_times_and_counts_read_back(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    sent: list[m.PoseStamped] = []
    with RecordingWriter(out) as w:
        for seq in (1, 2, 3, 5):  # 4 never arrived
            msg = pose(seq, 10.0 + 0.1 * seq)
            sent.append(msg)
            w.write("pose", T.pose, msg, received=100.0 + seq)
        w.write("goal", T.goal, m.Goal(m.Header(1.0, 1), 2.0, 3.0, None, 9), received=101.5)
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == {"pose", "goal"}
        assert channels["pose"].metadata == {"zenoh_key": T.pose, "type": "PoseStamped"}
        assert channels["pose"].message_encoding == "json"
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {"zennav.PoseStamped", "zennav.Goal"}
        assert all(s.encoding == "jsonschema" for s in schemas.values())
        got = list(reader.iter_messages(topics=["pose"]))
        assert [msg.sequence for _, _, msg in got] == [1, 2, 3, 5]
        assert [msg.log_time for _, _, msg in got] == [
            101_000_000_000,
            102_000_000_000,
            103_000_000_000,
            105_000_000_000,
        ]
        assert [msg.publish_time for _, _, msg in got] == [
            round((10.0 + 0.1 * q) * 1e9) for q in (1, 2, 3, 5)
        ]
        for (schema, _, msg), original in zip(got, sent, strict=True):
            doc = json.loads(msg.data)
            jsonschema.validate(doc, json.loads(schema.data), cls=jsonschema.Draft202012Validator)
            assert m.messages_equal(from_json(m.PoseStamped, doc), original)
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
        keys = {k: json.loads(v) for k, v in meta["zennav.keys"].items()}
        assert keys[T.pose]["count"] == "4"
        assert keys[T.pose]["missing"] == "1"
        assert keys[T.pose]["gaps"] == "4"
        assert keys[T.goal]["count"] == "1"
