"""`zennav bench record`: the recorder keeping up with a flood of small messages, and its CPU.

This process publishes --rate small messages a second (Twist on ``odom``, header seq 1, 2, ...)
for --duration s over real Zenoh on loopback to the recorder service, run as its own process
(``python -m services.recorder``, its default section). The publisher's QoS is reliable with
blocking congestion control, so what goes missing is the recorder's doing, not the network
dropping express samples. When the recorder's status says it has written everything (or
DRAIN_TIMEOUT passes) it is stopped with SIGTERM, and the file it finished is read back:
``recorded`` is the messages on the channel, ``lost`` the sequence numbers 1..sent that are
not in the file (what its own accounting also reports as ``dropped``). The recorder's CPU is
its process CPU time (/proc, user + system) over the wall time from the first message to the
last one written. ``--json`` prints {"rate_hz", "duration_s", "sent", "publish_rate_hz",
"recorded", "lost", "dropped_by_recorder", "recorder_cpu", "file_bytes"}.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader

from common.bus import RELIABLE, ZenohBus
from common.messages import Header, ServiceStatus, Twist
from common.stack import UP, endpoint, free_port_base, mesh
from common.topics import Topics
from zennav.errors import CliError
from zennav.lab.bench.process import stop

READY_TIMEOUT = 60.0  # [s] for the recorder to start
DRAIN_TIMEOUT = 60.0  # [s] for it to write what it received
BATCH = 0.001  # [s] the publisher's schedule step


def add_parser(sub: Any) -> None:
    p = sub.add_parser("record", help="the recorder under a flood of small messages")
    p.add_argument("--rate", type=float, default=20_000.0, help="[Hz] messages (default 20000)")
    p.add_argument("--duration", type=float, default=10.0, help="[s] (default 10)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def _say(text: str) -> None:
    sys.stderr.write(f"zennav bench record: {text}\n")
    sys.stderr.flush()


def _cpu_s(pid: int) -> float:
    """[s] user + system CPU time of process ``pid`` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(args: argparse.Namespace) -> int:
    rate, duration = float(args.rate), float(args.duration)
    if not (math.isfinite(rate) and 0 < rate <= 1e6):
        raise CliError(f"--rate must be in (0, 1e6] Hz, got {args.rate}")
    if not (math.isfinite(duration) and duration > 0):
        raise CliError(f"--duration must be > 0 s, got {args.duration}")
    with tempfile.TemporaryDirectory(prefix="zennav-bench-record-") as tmp:
        return _run(rate, duration, Path(tmp), args.json)


def _run(rate: float, duration: float, tmp: Path, as_json: bool) -> int:
    robot = f"bench-rec-{os.getpid()}"
    topics = Topics(robot)
    base = free_port_base(2)
    endpoints = {UP: endpoint(base), "recorder": endpoint(base + 1)}
    cfg = tmp / "stack.yaml"
    doc = {
        "namespace": robot,
        "time_base": "wall",
        "services": ["recorder"],
        "endpoints": endpoints,
        "robot": {},
        "recorder": {},
    }
    cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp / "bench.mcap"
    status: list[ServiceStatus] = []
    lock = threading.Lock()

    def on_status(msg: ServiceStatus) -> None:
        with lock:
            status.append(msg)

    def written() -> int:
        with lock:
            last = status[-1].detail if status else ""
        head = last.split(" msgs", 1)[0]
        return int(head) if head.isdigit() else -1

    argv = [sys.executable, "-m", "services.recorder", "--config", str(cfg), "--out", str(out)]
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    bus = ZenohBus.open(*mesh(endpoints, UP), qos=lambda _key: RELIABLE)
    try:
        bus.subscribe(topics.status("recorder"), ServiceStatus, on_status)
        ready_by = time.monotonic() + READY_TIMEOUT
        while written() < 0 or not bus.has_subscribers(topics.odom):
            if proc.poll() is not None:
                raise CliError(f"the recorder exited with {proc.returncode}")
            if time.monotonic() > ready_by:
                raise CliError(f"the recorder was not ready within {READY_TIMEOUT:.0f} s")
            time.sleep(0.05)
        n = max(1, round(rate * duration))
        per_batch = max(1, round(rate * BATCH))
        _say(f"{n} Twist messages at {rate:g} Hz over {duration:g} s to pid {proc.pid}")
        cpu0, t0 = _cpu_s(proc.pid), time.monotonic()
        seq = 0
        while seq < n:
            for _ in range(min(per_batch, n - seq)):
                seq += 1
                bus.publish(topics.odom, Twist(Header(time.monotonic() - t0, seq), 0.5, 0.1))
            delay = t0 + seq / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        t_sent = time.monotonic()
        drain_by = t_sent + DRAIN_TIMEOUT
        while written() < n and time.monotonic() < drain_by:
            time.sleep(0.05)
        t_done = time.monotonic()
        cpu = _cpu_s(proc.pid) - cpu0
    finally:
        bus.close()
        stop(proc, 30.0)
    if proc.returncode != 0:
        raise CliError(f"the recorder exited with {proc.returncode}")
    seqs: set[int] = set()
    with out.open("rb") as f:
        reader = make_reader(f)
        for _, ch, msg in reader.iter_messages(log_time_order=False):
            if ch.topic == "odom":
                seqs.add(msg.sequence)
        meta = {r.name: dict(r.metadata) for r in reader.iter_metadata()}
    lost = sum(1 for q in range(1, n + 1) if q not in seqs)
    # the writer caught up within the drain: its CPU over [first sent, all written]
    busy = max(t_done - t0, 1e-9)
    result = {
        "rate_hz": rate,
        "duration_s": duration,
        "sent": n,
        "publish_rate_hz": round(n / max(t_sent - t0, 1e-9), 1),
        "recorded": len(seqs),
        "lost": lost,
        "dropped_by_recorder": int(meta["zennav.recorder"]["dropped"]),
        "recorder_cpu": round(cpu / busy, 3),
        "catch_up_s": round(t_done - t_sent, 3),
        "file_bytes": out.stat().st_size,
    }
    if as_json:
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        print(
            f"recorder: {result['recorded']}/{n} messages at {result['publish_rate_hz']:g}/s "
            f"recorded, {lost} lost ({result['dropped_by_recorder']} dropped by the recorder), "
            f"CPU {100 * result['recorder_cpu']:.0f}% of one core, caught up "
            f"{result['catch_up_s']:.2f} s after the last message"
        )
    return 0 if lost == 0 else 1
