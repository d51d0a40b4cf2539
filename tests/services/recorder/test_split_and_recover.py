"""Split recordings lose nothing at a split and are found in order by their names; `zennav
recover` salvages a truncated file and refuses (exit 2, one line) what is not MCAP."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader

from common import messages as m
from common.topics import Topics
from services.recorder.mcap_file import RecordingSet, RecordingWriter, recording_files, split_name
from services.recorder.salvage import salvage

T = Topics("robot0")


def pose(seq: int) -> m.PoseStamped:
    return m.PoseStamped(m.Header(0.01 * seq, seq), m.Pose2D(0.01 * seq, 0.0, 0.0))


def zennav(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "zennav", *args], capture_output=True, text=True, check=False
    )


def read(path: Path) -> tuple[list[int], list[int], dict[str, dict[str, str]]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        got = list(reader.iter_messages())
        meta = {r.name: dict(r.metadata) for r in reader.iter_metadata()}
    return [x.sequence for _, _, x in got], [x.log_time for _, _, x in got], meta


def test_split_by_size_loses_nothing_and_names_the_set_in_order(tmp_path: Path) -> None:
    out = tmp_path / "drive.mcap"
    rec = RecordingSet(out, split_size=20_000, chunk_size=4096)
    n = 3000
    for seq in range(1, n + 1):
        rec.write("pose", T.pose, pose(seq), received=100.0 + 0.001 * seq)
    rec.close()
    files = recording_files(out)
    assert len(files) > 3
    assert files == [split_name(out, i) for i in range(len(files))] == rec.files
    assert files[0].name == "drive_0000.mcap"
    assert not out.exists()
    assert recording_files(files[2]) == files  # any member names the set
    seqs: list[int] = []
    last_end = -1
    for i, f in enumerate(files):
        s, times, meta = read(f)
        assert min(times) > last_end  # no overlap: each message in exactly one file
        last_end = max(times)
        assert meta["zennav.split"] == {"set": "drive", "index": str(i)}
        keys = json.loads(meta["zennav.keys"][T.pose])
        assert keys["count"] == str(len(s))
        seqs += s
    assert seqs == list(range(1, n + 1))  # nothing lost, nothing twice, in order
    assert rec.stats[T.pose].count == n


def test_split_by_duration(tmp_path: Path) -> None:
    now = [0.0]
    rec = RecordingSet(tmp_path / "d.mcap", split_duration=1.0, clock=lambda: now[0])
    for seq in range(1, 31):  # 10 messages a second for 3 s
        now[0] = 0.1 * seq - 0.05
        rec.write("pose", T.pose, pose(seq), received=now[0])
    rec.close()
    per_file = [read(f)[0] for f in rec.files]
    assert [s for f in per_file for s in f] == list(range(1, 31))
    assert [len(f) for f in per_file] == [10, 10, 10]


def test_a_new_recording_never_overwrites_a_set(tmp_path: Path) -> None:
    first = RecordingSet(tmp_path / "d.mcap", split_size=1)
    first.write("pose", T.pose, pose(1), received=1.0)
    first.close()
    second = RecordingSet(tmp_path / "d.mcap", split_size=1)
    second.close()
    assert second.first_path.name == "d-2_0000.mcap"


def test_recover_a_truncated_file(tmp_path: Path) -> None:
    src = tmp_path / "full.mcap"
    with RecordingWriter(src, chunk_size=2048) as w:
        for seq in range(1, 501):
            w.write("pose", T.pose, pose(seq), received=10.0 + 0.01 * seq)
            if seq % 100 == 0:
                w.flush()
    data = src.read_bytes()
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])  # no summary, a partial chunk at the end
    r = zennav("recover", str(cut), "--json")
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["out"] == str(tmp_path / "killed-recovered.mcap")
    assert got["stopped"]
    seqs, _, meta = read(Path(got["out"]))
    assert 100 < len(seqs) < 500
    assert seqs == list(range(1, len(seqs) + 1))
    assert got["messages"] == len(seqs) == got["per_topic"]["pose"]
    keys = json.loads(meta["zennav.keys"][T.pose])  # computed again from the sequences
    assert (keys["count"], keys["missing"]) == (str(len(seqs)), "0")
    assert meta["zennav.recovered"]["from"] == str(cut)
    # a complete file comes through whole
    whole = salvage(src, tmp_path / "again.mcap")
    assert (whole.messages, whole.stopped) == (500, "")
    info = zennav("info", got["out"])
    assert info.returncode == 0, info.stderr


def test_recover_refuses_what_is_not_mcap(tmp_path: Path) -> None:
    for name, content in (("junk.mcap", b"not an mcap file at all"), ("empty.mcap", b"")):
        p = tmp_path / name
        p.write_bytes(content)
        r = zennav("recover", str(p))
        assert r.returncode == 2, r.stdout
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1, lines
        assert lines[0].startswith(f"zennav: error: {p}: ")
        assert not (tmp_path / f"{p.stem}-recovered.mcap").exists()
    r = zennav("recover", str(tmp_path / "missing.mcap"))
    assert r.returncode == 2
    assert "no such file" in r.stderr
