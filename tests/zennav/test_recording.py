"""zennav/recording.py: a recording (one file or a split set) back into our messages."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.writer import Writer

from common import messages as m
from common.topics import Topics
from services.recorder.mcap_file import RecordingWriter
from zennav.recording import RecordingError, read_recording, split_set

T = Topics("robot0")


def pose(seq: int, t: float) -> m.PoseStamped:
    return m.PoseStamped(m.Header(t, seq), m.Pose2D(float(seq), 0.5, 0.25))


def write(path: Path, seqs: range, dt: float = 0.1) -> list[m.PoseStamped]:
    out = []
    with RecordingWriter(path) as w:
        for s in seqs:
            msg = pose(s, s * dt)
            w.write("pose", T.pose, msg, received=100.0 + s * dt)
            if s % 2 == 0:
                cmd = m.Twist(m.Header(s * dt, s), 0.1 * s, 0.0)
                w.write("cmd_vel", T.cmd_vel, cmd, received=100.0 + s * dt + 0.001)
            out.append(msg)
    return out


def test_one_file_reads_back_in_log_time_order_with_its_times_and_sequence(
    tmp_path: Path,
) -> None:
    sent = write(tmp_path / "run.mcap", range(1, 6))
    got = list(read_recording(tmp_path / "run.mcap"))
    assert [r.topic for r in got] == ["pose", "pose", "cmd_vel", "pose", "pose", "cmd_vel", "pose"]
    poses = [r for r in got if r.topic == "pose"]
    assert [r.msg for r in poses] == sent
    assert [r.sequence for r in poses] == [1, 2, 3, 4, 5]
    assert [r.key for r in poses] == [T.pose] * 5
    times = [r.log_time for r in got]
    assert times == sorted(times)
    assert [r.topic for r in got].count("cmd_vel") == 2
    only = list(read_recording(tmp_path / "run.mcap", keep=lambda topic, _key: topic == "cmd_vel"))
    assert [r.msg.v for r in only if isinstance(r.msg, m.Twist)] == pytest.approx([0.2, 0.4])


def test_a_split_set_reads_as_one_recording_in_order(tmp_path: Path) -> None:
    a = write(tmp_path / "run_0000.mcap", range(1, 4))
    b = write(tmp_path / "run_0001.mcap", range(4, 8))
    c = write(tmp_path / "run_0002.mcap", range(8, 10))
    (tmp_path / "other_0000.mcap").write_bytes((tmp_path / "run_0000.mcap").read_bytes())
    assert [p.name for p in split_set(tmp_path / "run_0000.mcap")] == [
        "run_0000.mcap",
        "run_0001.mcap",
        "run_0002.mcap",
    ]
    got = [r.msg for r in read_recording(tmp_path / "run_0001.mcap") if r.topic == "pose"]
    assert got == a + b + c  # nothing lost at a split, nothing out of order
    asked = [r.msg for r in read_recording(tmp_path / "run.mcap") if r.topic == "pose"]
    assert asked == a + b + c  # the name the recording was asked for (never written itself)
    folder = [r for r in read_recording(tmp_path) if r.topic == "pose"]
    assert len(folder) == 9 + 3  # a folder is every file in it


def test_the_foxglove_view_channels_are_skipped(tmp_path: Path) -> None:
    path = tmp_path / "view.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        cid = w.register_channel("/foxglove/pose", "json", sid)
        w.add_message(cid, 1, json.dumps({"frame_id": "map"}).encode(), 1)
        w.finish()
    assert list(read_recording(path)) == []


def test_unreadable_files_are_one_line_errors_naming_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"this is not an mcap file at all")
    with pytest.raises(RecordingError, match=r"bad\.mcap: not an MCAP file \(it does not") as e:
        list(read_recording(bad))
    assert "\n" not in str(e.value)
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(b"\x89MCAP")
    with pytest.raises(RecordingError, match=r"tiny\.mcap: not an MCAP file \(5 bytes, shorter"):
        list(read_recording(tiny))
    cut = tmp_path / "cut.mcap"  # MCAP's magic, then garbage: a file cut short, or broken
    cut.write_bytes(b"\x89MCAP0\r\n" + b"\x59" + b"\xff" * 40)
    with pytest.raises(RecordingError) as broken:
        list(read_recording(cut))
    assert str(broken.value).startswith(f"{cut}: not a readable MCAP file (")
    assert str(broken.value).endswith(f"`zennav recover {cut}` salvages what it can")
    with pytest.raises(RecordingError, match="no such file"):
        list(read_recording(tmp_path / "missing.mcap"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match=r"no \.mcap file"):
        list(read_recording(tmp_path / "empty"))
