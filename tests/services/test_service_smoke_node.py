"""Every service as its own process, `python -m services.<name> --config FILE`, over real Zenoh
on loopback: it becomes visible on the bus (its liveliness token and its ServiceStatus), drops
and counts garbage published on its keys and keeps running, and exits 0 on SIGTERM; a bad
config exits 2 with one line naming the file and the key.

Each test writes its own stack config with explicit loopback endpoints on free ports: the
service's, and ``up`` (this test's session). Every wait is on a predicate with a deadline.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from common.bus import ZenohBus
from common.messages import ServiceStatus
from common.stack import UP, endpoint, free_port_base, mesh
from common.topics import REGISTRY, Topics

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
PAPER_MAP = REPO_ROOT / "maps" / "paper_fusion.yaml"  # its known map
SERVICES = (
    "map_server",
    "global_planner",
    "keypoint_manager",
    "local_planner",
    "world_sim",
    "mavlink_bridge",
    "recorder",
    "rerun_sink",
)
WAITS_FOR = {  # alone on the bus (no map server, no vehicle): what each says it waits for
    "global_planner": "waiting for: map",
    "keypoint_manager": "waiting for: map",
    "local_planner": "waiting for: map",
    "mavlink_bridge": "waiting for: vehicle heartbeat",
}
TIMEOUT = 60.0  # [s] start-up includes importing numpy/scipy/numba and loading the kernels
GARBAGE = b"\x93not a zennav message"


def section(service: str, tmp_path: Path) -> dict[str, Any]:
    if service == "map_server":
        return {"map": str(PAPER_MAP)}
    if service == "world_sim":
        return {"scenario": str(SCENARIO)}
    if service == "recorder":  # never into the checkout
        return {"out": str(tmp_path / "recording.mcap")}
    if service == "rerun_sink":
        return {"rrd": str(tmp_path / "sink.rrd")}
    if service == "mavlink_bridge":  # a port where no vehicle listens
        return {"connection": f"tcp:127.0.0.1:{free_port_base(1)}"}
    return {}


def write_config(
    tmp_path: Path, service: str, namespace: str, **overrides: Any
) -> tuple[Path, dict[str, str]]:
    base = free_port_base(2)
    endpoints = {UP: endpoint(base), service: endpoint(base + 1)}
    doc: dict[str, Any] = {
        "namespace": namespace,
        "time_base": "sim",
        "services": [service],
        "endpoints": endpoints,
        "robot": {},
        service: section(service, tmp_path),
        **overrides,
    }
    p = tmp_path / "stack.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p, endpoints


def start(service: str, cfg: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", f"services.{service}", "--config", str(cfg)],
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


@pytest.fixture
def children() -> Iterator[list[subprocess.Popen[bytes]]]:
    procs: list[subprocess.Popen[bytes]] = []
    yield procs
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.communicate()


class Statuses:
    """Every ServiceStatus heard, and a condition to wait on."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.seen: list[ServiceStatus] = []

    def add(self, msg: ServiceStatus) -> None:
        with self.cond:
            self.seen.append(msg)
            self.cond.notify_all()

    def wait(
        self,
        pred: Callable[[list[ServiceStatus]], bool],
        proc: subprocess.Popen[bytes],
        timeout: float,
        what: str,
        poke: Callable[[], None] | None = None,
    ) -> None:
        """Until ``pred(seen)``; fails if the process dies or ``timeout`` [s] passes.
        ``poke`` runs between waits (to publish again)."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while not pred(self.seen):
                if proc.poll() is not None:
                    pytest.fail(f"exited {proc.returncode} {what}: {tail(proc)}")
                left = deadline - time.monotonic()
                if left <= 0:
                    pytest.fail(f"timed out {what}")
                if poke is not None:
                    poke()
                self.cond.wait(min(left, 0.2))


def tail(proc: subprocess.Popen[bytes]) -> str:
    _, err = proc.communicate(timeout=10)
    return err.decode(errors="replace")[-2000:]


@pytest.mark.parametrize("service", SERVICES)
def test_service_comes_up_drops_garbage_and_stops_on_sigterm(
    service: str, tmp_path: Path, children: list[subprocess.Popen[bytes]]
) -> None:
    namespace = f"smoke-{service}"
    cfg, endpoints = write_config(tmp_path, service, namespace)
    t = Topics(namespace)
    statuses = Statuses()
    listen, connect = mesh(endpoints, UP)
    with ZenohBus.open(listen, connect) as bus:
        bus.subscribe(t.status(service), ServiceStatus, statuses.add)
        proc = start(service, cfg)
        children.append(proc)

        def heard(seen: list[ServiceStatus]) -> bool:
            return any(s.pid == proc.pid for s in seen)

        statuses.wait(heard, proc, TIMEOUT, f"waiting for {service}'s status")
        first = next(s for s in statuses.seen if s.pid == proc.pid)
        assert first.name == service
        assert first.dropped == 0
        assert t.alive(service) in bus.alive(t.alive_prefix, timeout=2.0)
        if service in WAITS_FOR:
            assert (first.state, first.detail) == ("starting", WAITS_FOR[service])
        else:
            assert first.state == "ready"

        # Garbage on every key of the registry: dropped, counted in the heartbeat, survived.
        keys = [t.key(s.name) for s in REGISTRY if s.name != "status"]

        def garbage() -> None:
            for key in keys:
                bus.publish_raw(key, GARBAGE)

        def counted(seen: list[ServiceStatus]) -> bool:
            return any(s.dropped > 0 for s in seen)

        statuses.wait(counted, proc, TIMEOUT, "waiting for a dropped count", poke=garbage)
        n = len(statuses.seen)

        def another(seen: list[ServiceStatus]) -> bool:
            return len(seen) > n  # a heartbeat after the garbage: still alive and working

        statuses.wait(another, proc, 10.0, "waiting for a heartbeat after the garbage")
        assert proc.poll() is None
        assert statuses.seen[-1].state == first.state

        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=TIMEOUT)
        text = err.decode(errors="replace")
        assert proc.returncode == 0, text[-2000:]
        assert "received SIGTERM, stopping" in text
        assert text.rstrip().endswith("stopped")

        def stopping(seen: list[ServiceStatus]) -> bool:
            return seen[-1].state == "stopping"

        statuses.wait(stopping, proc, 10.0, "waiting for the stopping status")
        deadline = time.monotonic() + 10.0
        while t.alive(service) in bus.alive(t.alive_prefix, timeout=0.5):
            assert time.monotonic() < deadline, "the token outlived the process"


@pytest.mark.parametrize("service", SERVICES)
def test_a_bad_section_exits_2_with_one_line(
    service: str, tmp_path: Path, children: list[subprocess.Popen[bytes]]
) -> None:
    cfg, _ = write_config(tmp_path, service, "smoke-bad", **{service: {"bogus_key": 1}})
    proc = start(service, cfg)
    children.append(proc)
    _, err = proc.communicate(timeout=TIMEOUT)
    lines = err.decode(errors="replace").strip().splitlines()
    assert proc.returncode == 2, lines
    assert len(lines) == 1, lines
    assert "bad config: " in lines[0]
    assert f"{cfg.resolve()}: {service}: unknown key 'bogus_key'" in lines[0]


def test_a_bad_launch_key_exits_2_with_one_line(
    tmp_path: Path, children: list[subprocess.Popen[bytes]]
) -> None:
    cfg, _ = write_config(tmp_path, "map_server", "smoke-bad", time_base="simulated")
    proc = start("map_server", cfg)
    children.append(proc)
    _, err = proc.communicate(timeout=TIMEOUT)
    lines = err.decode(errors="replace").strip().splitlines()
    assert proc.returncode == 2, lines
    assert len(lines) == 1, lines
    assert f"bad config: {cfg}.time_base: expected one of ['sim', 'wall']" in lines[0]


@pytest.mark.parametrize(("service", "key"), [("map_server", "map"), ("world_sim", "scenario")])
def test_a_missing_map_or_scenario_file_exits_2_naming_it(
    service: str, key: str, tmp_path: Path, children: list[subprocess.Popen[bytes]]
) -> None:
    cfg, _ = write_config(tmp_path, service, "smoke-bad", **{service: {key: "no/such.yaml"}})
    proc = start(service, cfg)
    children.append(proc)
    _, err = proc.communicate(timeout=TIMEOUT)
    text = err.decode(errors="replace")
    assert proc.returncode == 2, text[-2000:]
    (line,) = [x for x in text.splitlines() if "bad config" in x]
    assert str(tmp_path / "no" / "such.yaml") in line
