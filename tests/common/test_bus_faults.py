"""common.bus.ZenohBus under transport faults: real Zenoh sessions in real processes (a
router-mode session, a real map_server, a flooding publisher), on loopback, explicit endpoints,
multicast scouting off. Each test breaks something (kills the router, stops a process beyond its
lease, congests the link, loses a query reply), then checks that the bus notices (``health``)
and that the traffic recovers by itself. Every wait polls a predicate with a timeout.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from common.bus import DROPPABLE, RELIABLE, LinkHealth, QoS, ZenohBus, ZenohTransport, _Links
from common.messages import Header, MapMsg, Pose2D, PoseStamped, ServiceStatus
from common.stack import free_port_base
from common.topics import Topics

REPO_ROOT = Path(__file__).resolve().parents[2]
T = Topics("ft")
TIMEOUT = 20.0  # [s] upper bound for a recovery on a loaded machine; reached only on failure
LEASE = 2000  # [ms] the sessions' lease in the stop tests (zenoh's default: 10 s)

# A router-mode session in a process of its own, as zenohd would be; stdin EOF stops it.
ROUTER = r"""
import sys
from common.bus import ZenohBus
bus = ZenohBus.open([sys.argv[1]], [], mode="router")
print("up", flush=True)
sys.stdin.read()
bus.close()
"""

# Floods the droppable pose from four threads, and meanwhile publishes three large maps.
FLOOD = r"""
import json, sys, threading, time
from common.bus import DROPPABLE, RELIABLE, ZenohBus
from common.messages import Header, MapMsg, Pose2D, PoseStamped
from common.topics import Topics
cfg = json.loads(sys.argv[1])
t = Topics(cfg["robot"])
bus = ZenohBus.open(
    cfg["listen"], cfg["connect"], qos=lambda k: DROPPABLE if k == t.pose else RELIABLE
)
deadline = time.monotonic() + 20.0
while t.alive("sink") not in bus.alive(t.alive_prefix, 0.5) and time.monotonic() < deadline:
    pass
stop = threading.Event()
def flood():
    seq = 0
    while not stop.is_set():
        bus.publish(t.pose, PoseStamped(Header(0.0, seq), Pose2D(seq, 0.0, 0.0)))
        seq += 1
floods = [threading.Thread(target=flood) for _ in range(4)]
for f in floods:
    f.start()
n = cfg["side"]
data = bytes([0, 1, 1, 0]) * (n * n // 4)
for seq in range(cfg["maps"]):
    bus.publish(t.map, MapMsg(Header(0.0, seq), n, n, 0.05, (0.0, 0.0), data))
    print("published", seq, flush=True)
sys.stdin.read()
stop.set()
for f in floods:
    f.join()
bus.close()
"""


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def free_endpoint() -> str:
    return endpoint(free_port_base(1))


def wait_for(predicate: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
    """Poll ``predicate`` every 20 ms until it holds (True) or ``timeout`` [s] passes (False)."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.02)


class Proc:
    """A child process; stderr to a file; stop() ends it whatever state it is in."""

    def __init__(self, argv: list[str], log: Path) -> None:
        self.log_path = log
        env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
        with log.open("wb") as err:
            self.proc = subprocess.Popen(
                argv,
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=err,
                cwd=REPO_ROOT,
                env=env,
            )

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")[-3000:]

    def signal(self, signum: int) -> None:
        self.proc.send_signal(signum)

    def stop(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            self.proc.send_signal(signal.SIGCONT)  # a stopped process cannot exit
        if self.proc.poll() is None and self.proc.stdin is not None:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=3.0)
        if self.proc.poll() is None:
            self.proc.terminate()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=5.0)
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10.0)
        if self.proc.stdin is not None:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()


@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    started: list[Proc] = []
    yield started
    for p in started:
        p.stop()


@pytest.fixture
def buses() -> Iterator[Callable[..., ZenohBus]]:
    opened: list[ZenohBus] = []

    def open_bus(*args: object, **kwargs: object) -> ZenohBus:
        b = ZenohBus.open(*args, **kwargs)  # type: ignore[arg-type]
        opened.append(b)
        return b

    yield open_bus
    for b in opened:
        b.close()


def lease_file(tmp_path: Path) -> Path:
    """A zenoh config file with a short lease, so a stop beyond it takes seconds."""
    path = tmp_path / "lease.json5"
    path.write_text(f"{{transport: {{link: {{tx: {{lease: {LEASE}, keep_alive: 4}}}}}}}}\n")
    return path


def map_server(tmp_path: Path, procs: list[Proc], listen: str, connect: str) -> Proc:
    """A real map_server (``python -m services.map_server``) on the rooms map, republishing
    every second, with the short lease."""
    config = tmp_path / "stack.yaml"
    config.write_text(
        "namespace: ft\n"
        "time_base: wall\n"
        "services: [map_server]\n"
        "robot: {}\n"
        f"zenoh_config: {lease_file(tmp_path)}\n"
        "map_server:\n"
        f"  map: {REPO_ROOT / 'maps' / 'rooms.yaml'}\n"
        "  republish_period: 1.0\n"
    )
    argv = [sys.executable, "-m", "services.map_server", "--config", str(config)]
    argv += ["--listen", listen, "--connect", connect, "--peer", "map_server"]
    p = Proc(argv, tmp_path / "map_server.stderr")
    procs.append(p)
    return p


def alive_keys(bus: ZenohBus) -> set[str]:
    return set(bus.alive(T.alive_prefix, timeout=0.5))


# --- a router replaced under running clients -------------------------------------------------


def listening(ep: str) -> bool:
    host, port = ep.removeprefix("tcp/").rsplit(":", 1)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        return s.connect_ex((host, int(port))) == 0


def start_router(tmp_path: Path, procs: list[Proc], ep: str, n: int) -> Proc:
    """A router process on ``ep``, once it listens (a client session does not open without
    its router)."""
    script = tmp_path / "router.py"
    script.write_text(ROUTER)
    p = Proc([sys.executable, str(script), ep], tmp_path / f"router{n}.stderr")
    procs.append(p)
    assert wait_for(lambda: listening(ep)), p.log()
    return p


def test_clients_ride_out_a_router_replaced_under_them(
    tmp_path: Path, procs: list[Proc], buses: Callable[..., ZenohBus]
) -> None:
    router_ep = free_endpoint()
    router = start_router(tmp_path, procs, router_ep, 1)
    server = buses([], [router_ep], mode="client")
    client = buses([], [router_ep], mode="client")
    the_map = MapMsg(Header(1.0, 1), 2, 2, 0.5, (0.0, 0.0), bytes([0, 1, 1, 0]))
    server.serve(T.map, lambda: the_map)
    server.announce(T.alive("server"))
    poses: list[int] = []
    server.subscribe(T.pose, PoseStamped, lambda p: poses.append(p.header.seq))
    seq = 0

    def publish_and_count() -> int:
        nonlocal seq
        seq += 1
        client.publish(T.pose, PoseStamped(Header(0.0, seq), Pose2D(0.0, 0.0, 0.0)))
        return len(poses)

    def all_flows() -> bool:
        before = len(poses)
        return (
            T.alive("server") in alive_keys(client)
            and client.get(T.map, MapMsg, timeout=0.5) == the_map
            and wait_for(lambda: publish_and_count() > before, timeout=0.5)
        )

    assert wait_for(all_flows), router.log()
    assert client.health.links == 1
    assert not client.health.isolated

    router.proc.kill()  # no goodbye: the clients learn it from the link
    router.proc.wait(timeout=10.0)
    assert wait_for(lambda: client.health.isolated and server.health.isolated)
    health = client.health
    assert (health.links, health.lost) == (0, 1)
    assert health.last.startswith("link to router ")
    assert health.last.endswith(" lost")
    assert "no link" in health.summary()
    assert T.alive("server") not in alive_keys(client)

    router = start_router(tmp_path, procs, router_ep, 2)  # a new router, the same endpoint
    assert wait_for(all_flows), f"no recovery: {client.health}\n{router.log()}"
    for bus in (client, server):
        health = bus.health
        assert (health.links, health.lost, health.reconnected) == (1, 1, 1), health
        assert not health.isolated
        assert health.last.endswith(" back")


# --- a process stopped beyond its lease ------------------------------------------------------


def test_a_service_stopped_beyond_its_lease_is_seen_to_go_and_comes_back_whole(
    tmp_path: Path, procs: list[Proc], buses: Callable[..., ZenohBus]
) -> None:
    own, theirs = free_endpoint(), free_endpoint()
    bus = buses([own], [theirs], config_file=lease_file(tmp_path))
    changes: list[tuple[str, bool]] = []
    bus.watch_alive(T.alive_prefix, lambda key, alive: changes.append((key, alive)))
    statuses: list[ServiceStatus] = []
    bus.subscribe(T.status("map_server"), ServiceStatus, statuses.append)
    maps: list[MapMsg] = []
    bus.subscribe(T.map, MapMsg, maps.append)
    server = map_server(tmp_path, procs, theirs, own)
    key = T.alive("map_server")
    assert wait_for(lambda: key in alive_keys(bus) and len(maps) > 0), server.log()
    assert wait_for(lambda: any(s.state == "ready" for s in statuses)), server.log()
    assert bus.health.lost == 0

    server.signal(signal.SIGSTOP)  # a hung process: its session answers nothing any more
    assert wait_for(lambda: (key, False) in changes), f"the token never went: {changes}"
    assert key not in alive_keys(bus)
    health = bus.health
    assert health.lost == 1, health
    assert health.last.endswith(" lost"), health
    time.sleep(LEASE / 1000)  # stay stopped well beyond the lease (the others gave up)
    stopped_at = len(statuses)
    server.signal(signal.SIGCONT)

    def back() -> bool:
        return bool(changes) and changes[-1] == (key, True) and key in alive_keys(bus)

    assert wait_for(back), f"the token never came back: {changes}, {bus.health}\n{server.log()}"
    received = len(maps)
    assert wait_for(lambda: len(maps) > received), f"no map after the resume\n{server.log()}"
    assert wait_for(lambda: len(statuses) > stopped_at + 1 and statuses[-1].state == "ready")
    assert bus.health.reconnected >= 1
    # the service noticed too (and, when its link to us was replaced at once, re-opened)
    assert wait_for(lambda: "WARNING zennav.map_server.bus" in server.log()), server.log()
    assert " lost" in server.log()
    assert server.proc.poll() is None, server.log()


# --- a large map under congestion ------------------------------------------------------------


def test_a_large_map_arrives_whole_while_droppable_traffic_floods_a_slow_consumer(
    tmp_path: Path, procs: list[Proc], buses: Callable[..., ZenohBus]
) -> None:
    side, count = 4096, 3  # a 4096 x 4096 map: 16 MiB of cells, sent three times
    own = free_endpoint()
    qos: Callable[[str], QoS] = lambda k: DROPPABLE if k == T.pose else RELIABLE  # noqa: E731
    sink = buses([own], [], qos=qos)
    want = hashlib.sha256(bytes([0, 1, 1, 0]) * (side * side // 4)).hexdigest()
    maps: list[tuple[int, int, int, str]] = []
    poses = [0]

    def on_map(m: MapMsg) -> None:  # keep only a digest: three maps are 48 MiB
        maps.append((m.header.seq, m.width, m.height, hashlib.sha256(m.data).hexdigest()))

    def slow_pose(_p: PoseStamped) -> None:  # a consumer far slower than the flood
        poses[0] += 1
        time.sleep(0.002)

    sink.subscribe(T.map, MapMsg, on_map)
    sink.subscribe(T.pose, PoseStamped, slow_pose)
    sink.announce(T.alive("sink"))
    script = tmp_path / "flood.py"
    script.write_text(FLOOD)
    cfg = {"robot": T.robot, "listen": [free_endpoint()], "connect": [own]}
    cfg |= {"side": side, "maps": count}
    flood = Proc([sys.executable, str(script), json.dumps(cfg)], tmp_path / "flood.stderr")
    procs.append(flood)
    assert wait_for(lambda: len(maps) == count, timeout=45.0), (
        f"maps: {[m[0] for m in maps]}, poses: {poses[0]}, {sink.health}\n{flood.log()}"
    )
    assert maps == [(seq, side, side, want) for seq in range(count)]
    assert poses[0] > 0  # the flood did reach the slow consumer
    assert sink.health.lost == 0  # no link was closed for congestion
    assert sink.dropped == {}


# --- a query reply lost to the timeout -------------------------------------------------------


def test_a_map_reply_lost_to_the_timeout_is_counted_and_the_republish_brings_the_map(
    tmp_path: Path, procs: list[Proc], buses: Callable[..., ZenohBus]
) -> None:
    own, theirs = free_endpoint(), free_endpoint()
    bus = buses([own], [theirs], config_file=lease_file(tmp_path))
    server = map_server(tmp_path, procs, theirs, own)
    assert wait_for(lambda: T.alive("map_server") in alive_keys(bus)), server.log()
    assert wait_for(lambda: bus.get(T.map, MapMsg, timeout=2.0) is not None)
    assert bus.health.timed_out == 0

    # A late joiner, as Node.follow does it: subscribe, then ask once; the server is hung
    # while it asks, so the query times out and the reply (if any) comes too late.
    server.signal(signal.SIGSTOP)
    maps: list[MapMsg] = []
    got = threading.Event()

    def on_map(m: MapMsg) -> None:
        maps.append(m)
        got.set()

    bus.subscribe(T.map, MapMsg, on_map)
    assert bus.get(T.map, MapMsg, timeout=0.3) is None
    health = bus.health
    assert health.timed_out == 1
    assert "1 query reply(ies) lost to the timeout" in health.summary()
    server.signal(signal.SIGCONT)
    assert got.wait(TIMEOUT), f"no map after the lost reply: {bus.health}\n{server.log()}"
    assert (maps[0].width, maps[0].height) == (maps[-1].width, maps[-1].height)
    assert bus.get(T.map, MapMsg, timeout=2.0) is not None  # and asking again is answered


def test_link_health_summary_is_empty_while_all_is_well() -> None:
    assert LinkHealth().summary() == ""
    assert LinkHealth(links=3).summary() == ""
    text = LinkHealth(links=1, lost=2, reconnected=1, repaired=1).summary()
    assert text == "2 link(s) lost, 1 back, 1 up; 1 missed liveliness token(s) recovered"


# --- the pieces, one at a time ---------------------------------------------------------------


def test_a_transport_replaced_at_once_is_told_from_a_reconnection() -> None:
    links = _Links()
    assert links.on_event("a" * 32, "peer", True) == (False, False)  # a new session
    assert links.on_event("a" * 32, "peer", True) == (True, True)  # a second one over the first
    assert links.on_event("a" * 32, "peer", False) == (False, False)
    assert links.on_event("a" * 32, "peer", False) == (False, False)
    assert links.on_event("a" * 32, "peer", True) == (True, True)  # at once after its close
    assert links.on_event("a" * 32, "peer", False) == (False, False)
    links.closed_at["a" * 32] = time.monotonic() - 10.0  # long after its close: a reconnection
    assert links.on_event("a" * 32, "peer", True) == (True, False)
    assert links.on_event("b" * 32, "router", False) == (False, False)  # never open: ignored
    health = links.health()
    assert (health.links, health.lost, health.reconnected) == (1, 3, 3)
    assert health.last == "link to peer aaaaaaaa back"


def test_a_reopened_session_keeps_every_declaration(
    buses: Callable[..., ZenohBus],
) -> None:
    own = free_endpoint()
    other = buses([own], [])
    bus = buses([free_endpoint()], [own])
    the_map = MapMsg(Header(1.0, 1), 2, 2, 0.5, (0.0, 0.0), bytes([0, 1, 1, 0]))
    bus.serve(T.map, lambda: the_map)
    bus.announce(T.alive("reopened"))
    poses: list[int] = []
    bus.subscribe(T.pose, PoseStamped, lambda p: poses.append(p.header.seq))
    seen: list[tuple[str, bool]] = []
    bus.watch_alive(T.alive_prefix, lambda key, alive: seen.append((key, alive)))
    other.announce(T.alive("other"))
    seq = 0

    def works() -> bool:
        nonlocal seq
        seq += 1
        other.publish(T.pose, PoseStamped(Header(0.0, seq), Pose2D(0.0, 0.0, 0.0)))
        return (
            bool(poses)  # one of those sent so far (delivery is not synchronous)
            and T.alive("reopened") in alive_keys(other)
            and other.get(T.map, MapMsg, timeout=0.5) == the_map
            and (T.alive("other"), True) in seen
        )

    assert wait_for(works)
    old = bus.session
    assert isinstance(bus.transport, ZenohTransport)
    bus.transport.reopen()
    assert bus.session is not old
    assert old.is_closed()
    assert bus.health.reopened == 1
    assert "session re-opened 1 time(s)" in bus.health.summary()
    poses.clear()
    assert wait_for(works), bus.health
    bus.publish(T.pose, PoseStamped(Header(0.0, 0), Pose2D(0.0, 0.0, 0.0)))  # its own too
    assert wait_for(lambda: 0 in poses)
