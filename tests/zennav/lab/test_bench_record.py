"""`zennav bench record`: the JSON contract of a short real run (the recorder as its own
process, real Zenoh). No timing thresholds: the bench measures, the test checks the shape and
that a modest flood is recorded whole (counted from the file's sequence numbers)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[3]
BENCH = [sys.executable, "-m", "zennav", "bench", "record"]


def test_bench_record_counts_every_message_from_the_file() -> None:
    r = subprocess.run(
        [*BENCH, "--duration", "1", "--rate", "500", "--json"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120.0,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    (line,) = r.stdout.strip().splitlines()
    doc = json.loads(line)
    assert (doc["rate_hz"], doc["duration_s"], doc["sent"]) == (500.0, 1.0, 500)
    assert (doc["recorded"], doc["lost"], doc["dropped_by_recorder"]) == (500, 0, 0)
    assert doc["recorder_cpu"] >= 0
    assert doc["file_bytes"] > 0
    assert "zennav bench record:" in r.stderr


def test_bench_record_rejects_a_bad_duration() -> None:
    r = subprocess.run(
        [*BENCH, "--duration", "0"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60.0,
        check=False,
    )
    assert r.returncode == 2
    assert r.stderr.strip() == "zennav: error: --duration must be > 0 s, got 0.0"
