"""`zennav bench bus`: the JSON contract of a short real run (two processes, real Zenoh).

No timing thresholds here: the bench measures, the test only checks the shape.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[3]
BENCH = [sys.executable, "-m", "zennav", "bench", "bus"]


def test_bench_bus_reports_pose_to_cmd_latency() -> None:
    r = subprocess.run(
        [*BENCH, "--duration", "2", "--rate", "20", "--json"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=90.0,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1
    doc = json.loads(lines[0])
    assert doc["processes"] == 2
    assert doc["rate_hz"] == 20.0
    assert doc["duration_s"] == 2.0
    assert doc["cycles"] == 40
    assert 0 <= doc["lost"] < doc["cycles"]
    lat = doc["pose_to_cmd_ms"]
    for key in ("median", "p99"):
        assert isinstance(lat[key], float)
        assert lat[key] > 0
    assert lat["median"] <= lat["p99"]
    assert isinstance(doc["late_fraction"], float | int)
    assert 0.0 <= doc["late_fraction"] <= 1.0
    assert "zennav bench bus:" in r.stderr  # progress on stderr


def test_bench_bus_rejects_a_bad_rate() -> None:
    r = subprocess.run(
        [*BENCH, "--rate", "0"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=30.0,
        check=False,
    )
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""


def test_bench_bus_measures_again_with_the_observers_running(tmp_path: Path) -> None:
    r = subprocess.run(
        [
            *BENCH,
            "--duration",
            "2",
            "--rate",
            "20",
            "--json",
            "--observers",
            "--blocks",
            "1",
            "--observers-dir",
            str(tmp_path),
        ],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=150.0,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    alone, observed = doc, doc["with_observers"]
    assert observed["observers"] == ["recorder", "rerun_sink"]
    for phase in (alone, observed):
        assert phase["cycles"] == 40
        assert 0 <= phase["lost"] < phase["cycles"]
        assert phase["pose_to_cmd_ms"]["median"] > 0
    p99 = observed["pose_to_cmd_ms"]["p99"] / alone["pose_to_cmd_ms"]["p99"] - 1.0
    assert doc["worse_p99"] == pytest.approx(p99, abs=1e-4)
    # the observers heard the loop: the .rrd and the recording hold the poses they were sent
    assert (tmp_path / "bench.rrd").stat().st_size > 0
    assert "logged" in (tmp_path / "rerun_sink.log").read_text()
    assert list(tmp_path.glob("bench*.mcap"))
