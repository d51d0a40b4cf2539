"""`zennav info`: a recording's channels, counts, rates and gaps, as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from common import messages as m
from common.topics import Topics
from services.recorder.mcap_file import RecordingWriter

T = Topics("robot0")


def zennav(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "zennav", *args], capture_output=True, text=True, check=False
    )


def recording(path: Path) -> Path:
    with RecordingWriter(path) as w:
        for seq in (1, 2, 3, 5, 6):  # 4 was missed
            msg = m.PoseStamped(m.Header(0.1 * seq, seq), m.Pose2D(0.0, 0.0, 0.0))
            w.write("pose", T.pose, msg, received=10.0 + 0.5 * (seq - 1))
        w.write("goal", T.goal, m.Goal(m.Header(0.0, 1), 1.0, 2.0, None, 3), received=10.0)
    return path


def test_info_json_counts_rates_and_gaps(tmp_path: Path) -> None:
    out = zennav("info", str(recording(tmp_path / "r.mcap")), "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["duration_s"] == 2.5  # log times 10.0 .. 12.5
    by_topic = {c["topic"]: c for c in doc["channels"]}
    assert by_topic["pose"] == {
        "topic": "pose",
        "key": T.pose,
        "type": "PoseStamped",
        "count": 5,
        "rate_hz": 2.0,
        "missing": 1,
        "gaps": "4",
        "restarts": 0,
    }
    assert by_topic["goal"]["count"] == 1


def test_info_table(tmp_path: Path) -> None:
    out = zennav("info", str(recording(tmp_path / "r.mcap")))
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].endswith("r.mcap: 2.500 s, 2 channels")
    assert lines[1].split() == ["TOPIC", "TYPE", "COUNT", "RATE", "[Hz]", "MISSED", "GAPS"]
    assert ["pose", "PoseStamped", "5", "2.00", "1", "4"] in [ln.split() for ln in lines]


def test_an_unreadable_file_is_one_line_and_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    out = zennav("info", str(bad))
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1
    assert str(bad) in out.stderr
    missing = zennav("info", str(tmp_path / "nope.mcap"))
    assert missing.returncode == 2
    assert "cannot read" in missing.stderr


def test_a_short_a_foreign_and_a_cut_file_each_say_what_they_are(tmp_path: Path) -> None:
    six = tmp_path / "six.mcap"
    six.write_bytes(b"abcdef")  # was a traceback (struct.error)
    out = zennav("info", str(six))
    assert (out.returncode, out.stdout) == (2, "")
    assert out.stderr == (
        f"zennav: error: {six}: not an MCAP file (6 bytes, shorter than MCAP's 8-byte magic)\n"
    )
    text = tmp_path / "passwd"
    text.write_text("root:x:0:0:root:/root:/bin/bash\n")  # was its magic bytes, printed
    out = zennav("info", str(text))
    assert out.stderr.endswith("not an MCAP file (it does not start with MCAP's magic)\n")
    whole = recording(tmp_path / "whole.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[: len(whole) // 2])
    out = zennav("info", str(cut))
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1
    assert out.stderr.endswith(f"`zennav recover {cut}` salvages what it can\n")
