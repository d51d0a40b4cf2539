"""The recorder as its own process over real Zenoh on loopback: SIGKILLed mid-run, its file is
recovered (`zennav recover`) with every message but those of about the last second; on SIGTERM
the file is complete (summary, index, per-key counts) with every message sent.

Each test writes its own stack config with explicit loopback endpoints on free ports; every
wait is on a predicate with a deadline.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader

from common.bus import ZenohBus
from common.messages import Header, Pose2D, PoseStamped, ServiceStatus
from common.stack import UP, endpoint, free_port_base, mesh
from common.topics import Topics

REPO_ROOT = Path(__file__).resolve().parents[3]
TIMEOUT = 60.0  # [s] start-up on a loaded machine
RATE = 200.0  # [Hz] poses published
FLUSH = 1.0  # [s] the recorder's flush period (its default)
SLACK = 1.0  # [s] beyond the flush period, for a loaded machine (scheduling, the queue)


@pytest.fixture
def recorder(
    tmp_path: Path, request: pytest.FixtureRequest
) -> Iterator[tuple[subprocess.Popen[bytes], ZenohBus, Topics, Path]]:
    namespace = f"rec-{tmp_path.name[-12:]}".replace(".", "-")
    base = free_port_base(2)
    endpoints = {UP: endpoint(base), "recorder": endpoint(base + 1)}
    cfg = tmp_path / "stack.yaml"
    doc = {
        "namespace": namespace,
        "time_base": "wall",
        "services": ["recorder"],
        "endpoints": endpoints,
        "robot": {},
        "recorder": {"flush_period": FLUSH, **getattr(request, "param", {})},
    }
    cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp_path / "run.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "services.recorder", "--config", str(cfg), "--out", str(out)],
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    bus = ZenohBus.open(*mesh(endpoints, UP))
    try:
        yield proc, bus, Topics(namespace), out
    finally:
        bus.close()
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def wait_ready(proc: subprocess.Popen[bytes], bus: ZenohBus, t: Topics) -> None:
    ready = threading.Event()

    def on_status(msg: ServiceStatus) -> None:
        if msg.pid == proc.pid and msg.state == "ready":
            ready.set()

    sub = bus.subscribe(t.status("recorder"), ServiceStatus, on_status)
    deadline = time.monotonic() + TIMEOUT
    while not ready.wait(0.2):
        assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
        assert time.monotonic() < deadline, "the recorder never reported ready"
    sub.undeclare()


def publish_poses(bus: ZenohBus, t: Topics, seconds: float) -> list[float]:
    """Poses at RATE for ``seconds``; the wall time each seq (1, 2, ...) went out."""
    sent: list[float] = []
    t0 = time.monotonic()
    while (now := time.monotonic()) - t0 < seconds:
        seq = len(sent) + 1
        bus.publish(t.pose, PoseStamped(Header(now, seq), Pose2D(0.01 * seq, 0.0, 0.0)))
        sent.append(now)
        time.sleep(max(0.0, t0 + seq / RATE - time.monotonic()))
    return sent


def pose_seqs(path: Path) -> list[int]:
    with path.open("rb") as f:
        return [
            m.sequence
            for _, ch, m in make_reader(f).iter_messages(log_time_order=False)
            if ch.topic == "pose"
        ]


# What a kill loses is a matter of the file's chunks, tested at a normal share: under
# SCHED_IDLE (the default) a saturated machine starves the writer, and a kill then loses its
# unwritten backlog too (what idle trades; the README says so).
@pytest.mark.parametrize("recorder", [{"cpu_policy": "normal"}], indirect=True)
def test_sigkilled_recorder_recovered_with_all_but_the_last_second(
    recorder: tuple[subprocess.Popen[bytes], ZenohBus, Topics, Path],
) -> None:
    proc, bus, t, out = recorder
    wait_ready(proc, bus, t)
    sent = publish_poses(bus, t, 4.0)
    killed_at = time.monotonic()
    proc.send_signal(signal.SIGKILL)
    proc.wait(TIMEOUT)
    assert out.is_file()
    r = subprocess.run(
        [sys.executable, "-m", "zennav", "recover", str(out), "--json"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    seqs = pose_seqs(Path(got["out"]))
    assert seqs == list(range(1, len(seqs) + 1))  # no hole: the salvaged part is whole
    must = sum(1 for s in sent if s < killed_at - FLUSH - SLACK)  # older than the last second
    assert len(seqs) >= must > 0, (len(seqs), must, len(sent))
    print(f"sent {len(sent)}, salvaged {len(seqs)}, required {must}")
    assert got["messages"] >= len(seqs)
    info = subprocess.run(
        [sys.executable, "-m", "zennav", "info", got["out"], "--json"],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )
    assert info.returncode == 0, info.stderr
    pose = next(c for c in json.loads(info.stdout)["channels"] if c["topic"] == "pose")
    assert (pose["count"], pose["missing"]) == (len(seqs), 0)


def test_sigterm_finishes_the_file_with_every_message(
    recorder: tuple[subprocess.Popen[bytes], ZenohBus, Topics, Path],
) -> None:
    proc, bus, t, out = recorder
    wait_ready(proc, bus, t)
    if hasattr(os, "SCHED_IDLE"):  # its section's default: every thread, Zenoh's too
        tids = [int(p.name) for p in Path(f"/proc/{proc.pid}/task").iterdir()]
        assert len(tids) > 3
        assert {os.sched_getscheduler(tid) for tid in tids} == {os.SCHED_IDLE}
    sent = publish_poses(bus, t, 1.0)
    # every pose received (the status says so, refreshed once a second) before the stop
    statuses: list[ServiceStatus] = []
    sub = bus.subscribe(t.status("recorder"), ServiceStatus, statuses.append)
    deadline = time.monotonic() + TIMEOUT
    while not any(_count(s) >= len(sent) for s in statuses):
        assert time.monotonic() < deadline, [s.detail for s in statuses[-3:]]
        time.sleep(0.1)
    sub.undeclare()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 0, err.decode()[-2000:]
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None  # finished: summary and index
        assert summary.statistics is not None
        meta = {r.name: dict(r.metadata) for r in reader.iter_metadata()}
    assert pose_seqs(out) == list(range(1, len(sent) + 1))
    keys = json.loads(meta["zennav.keys"][t.pose])
    assert (keys["count"], keys["missing"]) == (str(len(sent)), "0")
    assert meta["zennav.recorder"]["dropped"] == "0"


def _count(s: ServiceStatus) -> int:
    head = s.detail.split(" msgs", 1)[0]
    return int(head) if head.isdigit() else -1
