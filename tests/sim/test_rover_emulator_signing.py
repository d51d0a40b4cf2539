"""sim.rover_emulator's MAVLink signing, as ArduPilot's (GCS_Signing.cpp): the server in a
thread on a loopback TCP port, a plain pymavlink peer; what the vehicle handled is its
``on_received`` hook and its events."""

from __future__ import annotations

import io
import json
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from common.mavlink_signing import signing_timestamp
from common.stack import free_port_base
from sim.rover_emulator import EmulatorConfig, EmulatorServer, RoverModel

KEY, OTHER = bytes(range(32)), bytes(range(100, 132))
TIMEOUT = 10.0  # [s] reached only on failure


class Vehicle:
    def __init__(self, key: bytes | None) -> None:
        self.port = free_port_base(1)
        self.events = io.StringIO()
        self.server = EmulatorServer(
            RoverModel(EmulatorConfig(arm_delay=0.0, boot_time=0.0, rc_switch_delay=0.0)),
            ("127.0.0.1", self.port),
            None,
            key=key,
            events=self.events,
        )
        self.got: list[str] = []
        self.server.on_received = lambda msg, _at: self.got.append(msg.get_type())
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.peers: list[Peer] = []

    def peer(self, key: bytes | None) -> Peer:
        """A ground station on its port (closed at teardown)."""
        p = Peer(self.port, key)
        self.peers.append(p)
        return p

    def said(self, kind: str) -> list[dict[str, Any]]:
        docs = [json.loads(line) for line in self.events.getvalue().splitlines()]
        return [d for d in docs if d["event"] == kind]


@pytest.fixture
def vehicle() -> Iterator[Callable[[bytes | None], Vehicle]]:
    made: list[Vehicle] = []

    def make(key: bytes | None) -> Vehicle:
        v = Vehicle(key)
        v.thread.start()
        made.append(v)
        return v

    yield make
    for v in made:
        for p in v.peers:
            p.close()
        v.server.stop = True
        v.thread.join(timeout=2.0)
        v.server.close()


class Peer:
    """A ground station on the vehicle's TCP port, signing with ``key`` (None: unsigned)."""

    def __init__(self, port: int, key: bytes | None) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT)
        self.mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = signing_timestamp()
            self.mav.signing.allow_unsigned_callback = lambda _m, _i: True  # read everything

    def send(self, msg: Any) -> None:
        self.sock.sendall(bytes(msg.pack(self.mav)))

    def heartbeats(self, count: int) -> list[Any]:
        """The next ``count`` vehicle heartbeats."""
        out: list[Any] = []
        deadline = time.monotonic() + TIMEOUT
        while len(out) < count:
            assert time.monotonic() < deadline, "no heartbeat from the emulator"
            for m in self.mav.parse_buffer(self.sock.recv(4096)) or ():
                if m.get_type() == "HEARTBEAT":
                    out.append(m)
        return out

    def close(self) -> None:
        self.sock.close()


def wait_for(pred: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def long(mav: Any, command: int, *params: float) -> Any:
    return mav.command_long_encode(1, 1, command, 0, *params, *([0.0] * (7 - len(params))))


def test_keyed_it_signs_and_drops_the_unsigned_but_the_radios_messages(
    vehicle: Callable[[bytes | None], Vehicle],
) -> None:
    v = vehicle(KEY)
    stranger = v.peer(None)
    (hb,) = stranger.heartbeats(1)
    assert hb.get_header().incompat_flags & mav2.MAVLINK_IFLAG_SIGNED  # what it sends: signed
    stranger.send(stranger.mav.radio_status_encode(200, 180, 90, 10, 5, 0, 0))
    stranger.send(long(stranger.mav, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
    wait_for(lambda: "RADIO_STATUS" in v.got, "the unsigned RADIO_STATUS taken")
    friend = v.peer(KEY)
    friend.send(long(friend.mav, mav2.MAV_CMD_DO_SET_MODE, 1.0, 4.0))  # HOLD
    wait_for(lambda: "COMMAND_LONG" in v.got, "the signed command taken")
    assert v.got.count("COMMAND_LONG") == 1  # the unsigned arming never reached the vehicle
    assert v.said("arm") == []
    assert not v.server.model.armed


def test_setup_signing_keys_every_link_refused_while_armed_and_zero_turns_it_off(
    vehicle: Callable[[bytes | None], Vehicle],
) -> None:
    v = vehicle(None)
    gcs, other = v.peer(None), v.peer(None)
    (hb,) = other.heartbeats(1)
    assert not hb.get_header().incompat_flags & mav2.MAVLINK_IFLAG_SIGNED
    stamp = signing_timestamp()
    gcs.send(gcs.mav.setup_signing_encode(1, 1, KEY, stamp))
    wait_for(lambda: v.server.key == KEY, "the key taken")
    assert v.said("setup_signing") == [
        {**v.said("setup_signing")[0], "accepted": True, "signing": True}
    ]
    # the other link too: it now hears signed heartbeats
    wait_for(
        lambda: bool(other.heartbeats(1)[0].get_header().incompat_flags & 1), "signed heartbeats"
    )
    signed = v.peer(KEY)
    signed.send(long(signed.mav, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
    wait_for(lambda: v.server.model.armed, "armed by a signed command")
    signed.send(signed.mav.setup_signing_encode(1, 1, OTHER, stamp))
    wait_for(lambda: len(v.said("setup_signing")) == 2, "the second SETUP_SIGNING handled")
    assert v.said("setup_signing")[1]["accepted"] is False  # armed
    assert v.server.key == KEY
    signed.send(long(signed.mav, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0))
    wait_for(lambda: not v.server.model.armed, "disarmed")
    signed.send(signed.mav.setup_signing_encode(1, 1, bytes(32), 0))
    wait_for(lambda: v.server.key is None, "signing off")
    assert v.said("setup_signing")[2]["signing"] is False
