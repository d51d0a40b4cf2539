"""common.bus.ZenohBus (the Bus over ZenohTransport): real Zenoh sessions, in real processes
where it matters, on loopback.

Each cross-process test starts a child Python process running CHILD (a script written to
tmp_path) with its own ZenohBus; the test process is the other end. Endpoints are explicit
(free loopback ports picked at runtime), multicast scouting is off, every wait polls a
predicate with a timeout, and the fixtures kill the children whatever happens.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from common.bus import (
    DROPPABLE,
    Bus,
    BusError,
    Priority,
    QoS,
    ZenohBus,
    ZenohTransport,
    zenoh_config,
)
from common.messages import Goal, Header, MapMsg, Pose2D, PoseStamped, Twist
from common.stack import free_port_base
from common.topics import Topics

REPO_ROOT = Path(__file__).resolve().parents[2]
T = Topics("zt")
TIMEOUT = 5.0  # [s] upper bound for anything to happen on loopback

CHILD = r"""
import json
import sys
import threading
import time

from common.bus import ZenohBus
from common.messages import Header, MapMsg, Pose2D, PoseStamped
from common.topics import Topics

cfg = json.loads(sys.argv[1])
t = Topics(cfg["robot"])
bus = ZenohBus.open(cfg["listen"], cfg["connect"])
stop = threading.Event()


def wait_stdin_eof() -> None:
    sys.stdin.read()  # the parent closes our stdin to stop us
    stop.set()


threading.Thread(target=wait_stdin_eof, daemon=True).start()
role = cfg["role"]
if role == "pose":  # a 50 Hz pose publisher
    seq = 0
    while not stop.is_set():
        bus.publish(t.pose, PoseStamped(Header(time.time(), seq), Pose2D(seq, 2.0 * seq, 0.5)))
        seq += 1
        stop.wait(0.02)
elif role == "map":  # serves the map to late joiners
    w, h = 40, 30
    data = bytes((x * y) % 3 == 0 for y in range(h) for x in range(w))
    the_map = MapMsg(Header(5.0, 1), w, h, 0.25, (-1.0, -2.0), data)
    bus.serve(t.map, lambda: the_map)
elif role == "garbage":  # one bad payload, then one good one, once someone listens
    deadline = time.monotonic() + 10.0
    while not bus.has_subscribers(t.pose) and time.monotonic() < deadline:
        time.sleep(0.01)
    bus.publish_raw(t.pose, b"\xc1 this is not msgpack")
    bus.publish(t.pose, PoseStamped(Header(1.0, 7), Pose2D(1.0, 2.0, 3.0)))
elif role == "forget":  # declares things with callbacks, then exits without closing the bus
    bus.subscribe(t.pose, PoseStamped, print)
    bus.serve(t.map, lambda: None)
    bus.watch_alive(t.alive_prefix, print)
    bus.announce(t.alive(role))
    sys.exit(0)
token = bus.announce(t.alive(role))  # ready
stop.wait()
token.undeclare()
bus.close()
"""


def free_port() -> int:
    """A free loopback port below the ephemeral range (see common.stack.free_port_base)."""
    return free_port_base(1)


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def wait_for(predicate: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
    """Poll ``predicate`` every 10 ms until it holds (True) or ``timeout`` [s] passes (False)."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)


@pytest.fixture
def parent_port() -> int:
    return free_port()


@pytest.fixture
def bus(parent_port: int) -> Iterator[ZenohBus]:
    b = ZenohBus.open([endpoint(parent_port)], [])
    yield b
    b.close()


class Child:
    def __init__(self, proc: subprocess.Popen[bytes], stderr: Path) -> None:
        self.proc = proc
        self.stderr = stderr

    def log(self) -> str:
        return self.stderr.read_text(errors="replace")[-2000:]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.close_stdin()  # a clean exit: the child closes its bus
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=3.0)
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=5.0)
        self.close_stdin()

    def close_stdin(self) -> None:
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()


@pytest.fixture
def spawn(tmp_path: Path, parent_port: int) -> Iterator[Callable[[str], Child]]:
    """Start a child bus process in a role; it connects to the test's bus."""
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    children: list[Child] = []

    def start(role: str) -> Child:
        cfg = {
            "robot": T.robot,
            "role": role,
            "listen": [endpoint(free_port())],
            "connect": [endpoint(parent_port)],
        }
        stderr = tmp_path / f"{role}.stderr"
        env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
        with stderr.open("wb") as err:
            proc = subprocess.Popen(
                [sys.executable, str(script), json.dumps(cfg)],
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=err,
                cwd=REPO_ROOT,
                env=env,
            )
        child = Child(proc, stderr)
        children.append(child)
        return child

    yield start
    for child in children:
        child.stop()


def wait_ready(bus: ZenohBus, child: Child, role: str) -> None:
    key = T.alive(role)
    ready = wait_for(lambda: key in bus.alive(T.alive_prefix, timeout=0.5), timeout=10.0)
    assert ready, f"child {role!r} never announced itself; its stderr:\n{child.log()}"


# --- across processes ------------------------------------------------------------------------


def test_subscribe_to_a_publisher_in_another_process(
    bus: ZenohBus, spawn: Callable[[str], Child]
) -> None:
    got: list[PoseStamped] = []
    bus.subscribe(T.pose, PoseStamped, got.append)
    child = spawn("pose")
    assert wait_for(lambda: len(got) >= 5), f"no poses; child stderr:\n{child.log()}"
    seqs = [p.header.seq for p in got[:5]]
    assert seqs == sorted(seqs)
    assert len(set(seqs)) == 5
    first = got[0]
    assert (first.pose.x, first.pose.y, first.pose.yaw) == (
        first.header.seq,
        2.0 * first.header.seq,
        0.5,
    )
    assert bus.dropped == {}


def test_get_a_map_served_by_another_process(bus: ZenohBus, spawn: Callable[[str], Child]) -> None:
    child = spawn("map")
    wait_ready(bus, child, "map")
    got = bus.get(T.map, MapMsg, timeout=2.0)
    assert got is not None, child.log()
    w, h = 40, 30
    assert (got.width, got.height, got.resolution, got.origin) == (w, h, 0.25, (-1.0, -2.0))
    assert got.data == bytes((x * y) % 3 == 0 for y in range(h) for x in range(w))
    assert got.header == Header(5.0, 1)
    # on a plain key (no type of its own) the wrong type is dropped and counted
    assert bus.get(str(T.map), Twist, timeout=2.0) is None
    assert bus.dropped == {T.map: 1}


def test_bad_payload_from_another_process_is_dropped_and_counted(
    bus: ZenohBus, spawn: Callable[[str], Child], caplog: pytest.LogCaptureFixture
) -> None:
    got: list[PoseStamped] = []
    with caplog.at_level(logging.WARNING, logger="zennav.bus"):
        bus.subscribe(T.pose, PoseStamped, got.append)
        child = spawn("garbage")
        assert wait_for(lambda: len(got) >= 1), f"nothing arrived; child stderr:\n{child.log()}"
    assert got == [PoseStamped(Header(1.0, 7), Pose2D(1.0, 2.0, 3.0))]
    assert bus.dropped == {T.pose: 1}
    assert bus.dropped_total == 1
    assert "dropped a bad payload on zennav/zt/pose: PoseStamped" in caplog.text


def test_liveliness_follows_a_process_that_dies(
    bus: ZenohBus, spawn: Callable[[str], Child]
) -> None:
    changes: list[tuple[str, bool]] = []
    bus.watch_alive(T.alive_prefix, lambda key, alive: changes.append((key, alive)))
    child = spawn("map")
    wait_ready(bus, child, "map")
    assert wait_for(lambda: (T.alive("map"), True) in changes)
    child.proc.kill()  # no clean close: the link drops and the token with it
    assert wait_for(lambda: (T.alive("map"), False) in changes), changes
    assert T.alive("map") not in bus.alive(T.alive_prefix, timeout=0.5)


def test_a_process_that_forgets_to_close_its_bus_still_exits(
    spawn: Callable[[str], Child],
) -> None:
    # zenoh-python's callback threads are not daemons; without ZenohBus's exit hook the
    # interpreter would wait for them forever.
    child = spawn("forget")
    try:
        code = child.proc.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the child hung at exit; its stderr:\n{child.log()}")
    assert code == 0, child.log()


# --- one process -------------------------------------------------------------------------------


def test_zenoh_bus_is_a_bus(bus: ZenohBus) -> None:
    as_bus: Bus = bus
    assert as_bus.dropped == {}
    assert isinstance(bus.transport, ZenohTransport)
    assert bus.transport.session is bus.session


def test_own_publications_and_callback_exceptions(
    bus: ZenohBus, caplog: pytest.LogCaptureFixture
) -> None:
    got: list[int] = []

    def flaky(msg: Twist) -> None:
        if msg.header.seq == 0:
            raise RuntimeError("callback bug")
        got.append(msg.header.seq)

    bus.subscribe(T.cmd_vel, Twist, flaky)
    with caplog.at_level(logging.ERROR, logger="zennav.bus"):
        bus.publish(T.cmd_vel, Twist(Header(0.0, 0), 0.1, 0.0))
        bus.publish(T.cmd_vel, Twist(Header(0.1, 1), 0.2, 0.0))
        assert wait_for(lambda: got == [1]), got
        assert wait_for(lambda: "callback bug" in caplog.text)
    assert bus.dropped == {}


def test_get_with_no_server_is_none_and_close_is_final(parent_port: int) -> None:
    b = ZenohBus.open([endpoint(parent_port)], [])
    start = time.monotonic()
    assert b.get(T.map, MapMsg, timeout=1.0) is None
    assert time.monotonic() - start < 1.0  # no queryable: the query ends at once
    token = b.announce(T.alive("solo"))
    assert b.alive(T.alive_prefix) == [T.alive("solo")]
    b.close()
    b.close()
    token.undeclare()  # after close: a no-op
    with pytest.raises(BusError):
        b.publish(T.pose, PoseStamped(Header(0.0, 0), Pose2D(0, 0, 0)))


def test_config_has_explicit_endpoints_and_no_multicast() -> None:
    config = zenoh_config(["tcp/127.0.0.1:7447"], ["tcp/127.0.0.1:7448"])
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7448"]
    assert json.loads(config.get_json("mode")) == "peer"
    # room for a node's burst of express samples (zenoh's default of 2 batches dropped some)
    assert json.loads(config.get_json("transport/link/tx/queue/size/data")) == 16
    with pytest.raises(ValueError, match="mode"):
        zenoh_config([], [], mode="bridge")


def test_a_client_waits_for_its_router_however_late_it_comes() -> None:
    config = zenoh_config([], ["tcp/127.0.0.1:7447"], mode="client")
    assert json.loads(config.get_json("mode")) == "client"
    assert json.loads(config.get_json("connect/timeout_ms")) == -1
    assert json.loads(config.get_json("connect/exit_on_failure")) is False


def test_open_fails_cleanly_on_a_taken_port() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(BusError, match="cannot open"):
            ZenohBus.open([endpoint(port)], [])


@pytest.fixture
def peer(parent_port: int) -> Iterator[Callable[..., ZenohBus]]:
    """Open more buses that connect to the test's bus; all closed at the end."""
    opened: list[ZenohBus] = []

    def open_peer(**kwargs: Any) -> ZenohBus:
        b = ZenohBus.open([endpoint(free_port())], [endpoint(parent_port)], **kwargs)
        opened.append(b)
        return b

    yield open_peer
    for b in opened:
        b.close()


def test_each_key_is_published_with_its_qos(bus: ZenohBus, peer: Callable[..., ZenohBus]) -> None:
    urgent = QoS(reliable=False, block=False, express=True, priority=Priority.INTERACTIVE_HIGH)
    asked: list[str] = []

    def qos(key: str) -> QoS:
        asked.append(key)
        return urgent if key == T.pose else QoS()

    sender = peer(qos=qos)
    seen: dict[str, tuple[zenoh.CongestionControl, bool, zenoh.Priority]] = {}

    def on_sample(sample: zenoh.Sample) -> None:  # samples carry all of it but reliability
        seen[str(sample.key_expr)] = (sample.congestion_control, sample.express, sample.priority)

    bus.session.declare_subscriber(T.pose, on_sample)
    bus.session.declare_subscriber(T.cmd_vel, on_sample)
    poses: list[PoseStamped] = []
    bus.subscribe(T.pose, PoseStamped, poses.append)  # best effort still arrives over TCP

    def sent_both() -> bool:
        sender.publish(T.pose, PoseStamped(Header(0.0, 1), Pose2D(1, 2, 3)))
        sender.publish(T.cmd_vel, Twist(Header(0.0, 1), 0.5, 0.0))
        return len(seen) == 2 and len(poses) > 0

    assert wait_for(sent_both), seen
    assert seen[T.pose] == (zenoh.CongestionControl.DROP, True, zenoh.Priority.INTERACTIVE_HIGH)
    assert seen[T.cmd_vel] == (zenoh.CongestionControl.BLOCK, False, zenoh.Priority.DATA)
    assert asked == [T.pose, T.cmd_vel]  # once per key, however many publications


def test_has_subscribers_follows_the_subscribers(
    bus: ZenohBus, peer: Callable[..., ZenohBus]
) -> None:
    other = peer()
    assert not bus.has_subscribers(T.goal)  # it once said True for any key
    sub = other.subscribe(T.goal, Goal, lambda _m: None)
    assert wait_for(lambda: bus.has_subscribers(T.goal))
    sub.undeclare()
    assert wait_for(lambda: not bus.has_subscribers(T.goal))


def test_droppable_state_gets_through(bus: ZenohBus, peer: Callable[..., ZenohBus]) -> None:
    sender = peer(qos=lambda _key: DROPPABLE)
    got: list[int] = []
    bus.subscribe(T.pose, PoseStamped, lambda p: got.append(p.header.seq))
    assert wait_for(lambda: sender.has_subscribers(T.pose))
    for seq in range(20):
        sender.publish(T.pose, PoseStamped(Header(0.0, seq), Pose2D(0, 0, 0)))
    assert wait_for(lambda: len(got) == 20), got  # loopback is not congested: nothing dropped
    assert got == sorted(got)


TX_QUEUE = "transport/link/tx/queue/size/data"
CONFIG_FILE = """\
// The deployment's own zenoh settings; zennav puts its endpoints on top.
{
  mode: "client", // the stack's mode wins
  listen: { endpoints: ["tcp/127.0.0.1:1"] }, // so do its endpoints
  scouting: { multicast: { enabled: true } }, // and multicast stays off
  queries_default_timeout: 4321, // harmless: shows the file was read
}
"""


def test_a_config_file_is_the_base_and_the_stack_settings_go_on_top(
    tmp_path: Path, bus: ZenohBus, parent_port: int
) -> None:
    path = tmp_path / "zenoh.json5"
    path.write_text(CONFIG_FILE)
    listen = [endpoint(free_port())]
    config = zenoh_config(listen, [endpoint(parent_port)], config_file=path)
    assert json.loads(config.get_json("queries_default_timeout")) == 4321
    assert json.loads(config.get_json("transport/link/tx/queue/size/data")) == 16
    path.write_text("{transport: {link: {tx: {queue: {size: {data: 4}}}}}}")
    assert json.loads(zenoh_config([], [], config_file=path).get_json(TX_QUEUE)) == 4
    path.write_text(CONFIG_FILE)
    assert json.loads(config.get_json("mode")) == "peer"
    assert json.loads(config.get_json("listen/endpoints")) == listen
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    with ZenohBus.open(listen, [endpoint(parent_port)], config_file=str(path)) as configured:
        got: list[PoseStamped] = []
        bus.subscribe(T.pose, PoseStamped, got.append)
        assert wait_for(lambda: configured.has_subscribers(T.pose))
        configured.publish(T.pose, PoseStamped(Header(0.0, 3), Pose2D(1, 2, 3)))
        assert wait_for(lambda: len(got) == 1)
        configured.announce(T.alive("configured"))
        assert wait_for(lambda: T.alive("configured") in bus.alive(T.alive_prefix, 0.5))
    assert got[0].header.seq == 3


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("missing.json5", None),
        ("broken.json5", "{ mode: 'peer', listen: [ }"),
        ("typo.json5", "{ modde: 'peer' }"),
    ],
)
def test_a_bad_config_file_is_one_line_naming_it(
    tmp_path: Path, name: str, text: str | None
) -> None:
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(BusError) as info:
        ZenohBus.open([endpoint(free_port())], [], config_file=path)
    message = str(info.value)
    assert message.startswith(f"zenoh config file {path}: ")
    assert "\n" not in message
    assert ".rs:" not in message  # not where in zenoh's sources it failed
