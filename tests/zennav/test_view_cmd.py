"""`zennav view FILE.mcap`: a small synthetic recording as the live sink's Rerun view."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from common import messages as m
from common.topics import Topics
from services.recorder.mcap_file import RecordingWriter
from zennav.cli import main

T = Topics("robot0")


def record(path: Path, first: int, last: int) -> None:
    with RecordingWriter(path) as w:
        if first == 0:
            grid = np.zeros((10, 20), dtype=np.uint8)
            grid[3:5, 4:9] = 1
            msg = m.MapMsg(m.Header(0.0, 1), 20, 10, 0.5, (0.0, 0.0), grid.tobytes(), 1)
            w.write("map", T.map, msg, 0.01)
            kp = np.array([[0.5, 0.5], [9.0, 4.0]])
            w.write("path", T.path, m.PathMsg(m.Header(0.1, 1), kp, kp, 1, 7), 0.11)
        for i in range(first, last):
            t = 0.2 + 0.1 * i
            w.write("pose", T.pose, m.PoseStamped(m.Header(t, i + 1), m.Pose2D(0.5, 0.5, 0.1)), t)
            scan = m.Scan(m.Header(t, i + 1), -1.0, 0.5, 5.0, np.array([1, 2, 5], np.float32))
            w.write("scan", T.scan, scan, t + 0.002)
            w.write("cmd_vel", T.cmd_vel, m.Twist(m.Header(t, i + 1), 0.5, 0.1), t + 0.004)


def test_view_writes_an_rrd_that_verifies_and_holds_the_view(
    tmp_path: Path, rrd_reader: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    record(tmp_path / "run_0000.mcap", 0, 6)
    record(tmp_path / "run_0001.mcap", 6, 10)  # a split set
    out = tmp_path / "view.rrd"
    assert main(["view", str(tmp_path / "run_0000.mcap"), "--rrd", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    rrd_reader.verify(out)
    rows = rrd_reader.entities(out)
    assert rows["/world/robot"] == 10  # both files, nothing throttled
    assert rows["/world/scan"] == 10
    assert rows["/plots/v"] == 10
    assert {"/world/map", "/world/path", "/world/path/key_points"} <= set(rows)


def test_view_of_an_unreadable_file_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"nope")
    assert main(["view", str(bad), "--rrd", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].endswith("bad.mcap: not an MCAP file (4 bytes, shorter than MCAP's 8-byte magic)")
    assert not (tmp_path / "x.rrd").exists()  # no stub left by a view that failed


def test_view_of_an_existing_file_by_another_name_says_it_is_not_mcap(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = tmp_path / "passwd"
    text.write_text("root:x:0:0:root:/root:/bin/bash\n")
    assert main(["view", str(text)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("passwd: not an MCAP file (it does not start with MCAP's magic)")
    assert not text.with_suffix(".rrd").exists()
