"""`python -m services.rerun_sink` as its own process over Zenoh on loopback: what it hears
is in its .rrd when it stops on SIGTERM (read back with `rerun rrd`), and --sink/--rrd
override its section, as `zennav up` passes them."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import yaml

from common import messages as m
from common.bus import ZenohBus
from common.stack import UP, endpoint, free_port_base, mesh
from common.topics import Topics

REPO_ROOT = Path(__file__).resolve().parents[3]
TIMEOUT = 60.0  # [s] start-up imports numpy, scipy and rerun


def test_the_sink_process_writes_what_it_hears_to_its_rrd(tmp_path: Path, rrd_reader: Any) -> None:
    base = free_port_base(2)
    endpoints = {UP: endpoint(base), "rerun_sink": endpoint(base + 1)}
    cfg = tmp_path / "stack.yaml"
    doc = {
        "namespace": "sink-smoke",
        "time_base": "sim",
        "services": ["rerun_sink"],
        "endpoints": endpoints,
        "robot": {},
        "rerun_sink": {"rrd": str(tmp_path / "section.rrd")},
    }
    cfg.write_text(yaml.safe_dump(doc))
    rrd = tmp_path / "given.rrd"
    t = Topics("sink-smoke")
    ready = threading.Event()
    logged = [0]

    def on_status(s: m.ServiceStatus) -> None:
        if s.state == "ready":
            ready.set()
        found = re.search(r": (\d+) logged", s.detail)
        if found:
            logged[0] = int(found.group(1))

    listen, connect = mesh(endpoints, UP)
    with ZenohBus.open(listen, connect) as bus:
        bus.subscribe(t.status("rerun_sink"), m.ServiceStatus, on_status)
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "services.rerun_sink",
                "--config",
                str(cfg),
                "--sink",
                "rrd",
                "--rrd",
                str(rrd),
            ],
            cwd=REPO_ROOT,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        try:
            deadline = time.monotonic() + TIMEOUT
            while not ready.wait(0.2):
                assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
                assert time.monotonic() < deadline, "no ready status"
            if hasattr(os, "SCHED_IDLE"):  # its section's default: rerun's threads too
                tids = [int(p.name) for p in Path(f"/proc/{proc.pid}/task").iterdir()]
                assert len(tids) > 3
                assert {os.sched_getscheduler(tid) for tid in tids} == {os.SCHED_IDLE}
            heard = 0
            i = 0
            # publish until the sink has subscribed (its route may lag its status)
            while heard == 0:
                assert time.monotonic() < deadline, "the sink never subscribed"
                for _ in range(10):
                    i += 1
                    pose = m.PoseStamped(m.Header(0.1 * i, i), m.Pose2D(0.1 * i, 1.0, 0.0))
                    bus.publish(t.pose, pose)
                    bus.publish(t.cmd_vel, m.Twist(m.Header(0.1 * i, i), 0.3, 0.0))
                heard = int(bus.has_subscribers(t.pose))
            # more until its status says it logged 20 (its counts, once a second)
            while logged[0] < 20:
                assert time.monotonic() < deadline, f"{logged[0]} logged"
                assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
                i += 1
                pose = m.PoseStamped(m.Header(0.1 * i, i), m.Pose2D(0.1 * i, 1.0, 0.0))
                bus.publish(t.pose, pose)
                time.sleep(0.02)  # a 50 Hz publisher, not a wait for the result
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                _, err = proc.communicate(timeout=TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()  # not left running into the other tests
                proc.communicate()
                raise
    text = err.decode(errors="replace")
    assert proc.returncode == 0, text[-2000:]
    assert f"logging the bus to {rrd}" in text
    assert not (tmp_path / "section.rrd").exists()  # --rrd won over the section
    rrd_reader.verify(rrd)
    rows = rrd_reader.entities(rrd)
    # every message it logged is a pose (the robot's disc) or a command (the v plot)
    assert rows.get("/world/robot", 0) + rows.get("/plots/v", 0) >= 20
    assert rows.get("/world/robot", 0) > 0
