"""`zennav bench bridge`: the JSON contract of a short real run (the emulator in the bench's
process, the bridge in its own). No timing thresholds: the bench measures, this checks shape."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[3]
BENCH = [sys.executable, "-m", "zennav", "bench", "bridge"]


def test_bench_bridge_reports_latency_and_command_jitter() -> None:
    r = subprocess.run(
        [*BENCH, "--duration", "2", "--json"],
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
    assert doc["vehicle"] == "emulator"
    assert doc["processes"] == 2
    assert doc["duration_s"] == 2.0
    assert (doc["telemetry_rate_hz"], doc["command_rate_hz"]) == (20.0, 10.0)
    assert 0 < doc["matched"] <= doc["poses"]
    for block in ("vehicle_to_pose_ms", "command_interval_ms"):
        stats = doc[block]
        assert 0 < stats["median"] <= stats["p99"] <= stats["max"]
    assert 0 <= doc["command_jitter_ms"]["p99"] <= doc["command_jitter_ms"]["max"]
    assert "zennav bench bridge:" in r.stderr


def test_bench_bridge_rejects_a_command_rate_below_5_hz() -> None:
    r = subprocess.run(
        [*BENCH, "--command-rate", "2"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=30.0,
        check=False,
    )
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""


def test_bench_bridge_needs_a_tap_beside_a_real_vehicle() -> None:
    r = subprocess.run(
        [*BENCH, "--vehicle", "tcp:127.0.0.1:9", "--json"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60.0,
        check=False,
    )
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].endswith("--vehicle and --tap go together")
