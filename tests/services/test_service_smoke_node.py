"""Every service as its own process: `python -m services.<name>` comes up on a real Zenoh
session (its liveliness token and a ready ServiceStatus appear) and exits 0 on SIGTERM."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from common.bus import ZenohBus
from common.messages import ServiceStatus
from common.topics import Topics
from zennav.stack_config import DEFAULT_SERVICES, endpoint, free_port_base

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
TIMEOUT = 30.0  # [s] start-up includes importing numpy/scipy/numba and loading the kernels


@pytest.fixture
def children() -> Iterator[list[subprocess.Popen[bytes]]]:
    procs: list[subprocess.Popen[bytes]] = []
    yield procs
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait()


@pytest.mark.parametrize("service", DEFAULT_SERVICES)
def test_service_comes_up_and_stops_cleanly_on_sigterm(
    service: str, tmp_path: Path, children: list[subprocess.Popen[bytes]]
) -> None:
    robot = f"smoke_{service}".replace("_", "-")
    cfg = tmp_path / "stack.yaml"
    cfg.write_text(f"robot: {robot}\nscenario: {SCENARIO}\nservices: [{service}]\n")
    base = free_port_base(2)
    t = Topics(robot)
    statuses: list[ServiceStatus] = []
    with ZenohBus.open([endpoint(base)], []) as bus:
        bus.subscribe(t.status(service), ServiceStatus, statuses.append)
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                f"services.{service}",
                "--config",
                str(cfg),
                "--listen",
                endpoint(base + 1),
                "--connect",
                endpoint(base),
            ],
            cwd=REPO_ROOT,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        children.append(proc)
        deadline = time.monotonic() + TIMEOUT
        while t.alive(service) not in bus.alive(t.alive_prefix, timeout=0.5):
            assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
            assert time.monotonic() < deadline, f"no liveliness token from {service}"
        while not any(s.state == "ready" for s in statuses):
            assert time.monotonic() < deadline, f"{service} never reported ready"
            time.sleep(0.05)
        st = next(s for s in statuses if s.state == "ready")
        assert (st.name, st.pid) == (service, proc.pid)
        # Bad input: garbage on every key a service listens to is dropped and counted (in its
        # heartbeat), and the service keeps running.
        keys = [
            t.pose,
            t.odom,
            t.scan,
            t.obstacles,
            t.cmd_vel,
            t.goal,
            t.replan,
            t.path,
            t.keypoint,
            t.map,
            t.plan_map,
        ]
        deadline = time.monotonic() + TIMEOUT
        while not any(s.dropped > 0 for s in statuses):
            assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
            assert time.monotonic() < deadline, f"{service} never counted a bad payload"
            for key in keys:
                bus.publish_raw(key, b"\x93not a zennav message")
            time.sleep(0.1)
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=TIMEOUT)
        assert proc.returncode == 0, err.decode()[-2000:]
        assert b"stopped" in err
        deadline = time.monotonic() + 5.0
        while t.alive(service) in bus.alive(t.alive_prefix, timeout=0.5):
            assert time.monotonic() < deadline, "the token outlived the process"
