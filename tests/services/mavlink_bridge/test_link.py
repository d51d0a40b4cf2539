"""The bridge's MAVLink link: connection strings, the transports (TCP, UDP, a serial pty) with
MAVLink 2 through them, and the config's checks."""

from __future__ import annotations

import os
import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from common.config import ConfigError, build
from common.mavlink_signing import signing_timestamp
from services.mavlink_bridge import protocol as p
from services.mavlink_bridge.config import MavlinkBridgeConfig
from services.mavlink_bridge.link import (
    LinkError,
    MavLink,
    Serial,
    TcpClient,
    Udp,
    check_connection,
    open_transport,
)


@pytest.mark.parametrize(
    "good", ["tcp:127.0.0.1:5760", "udpin:0.0.0.0:14550", "udpout:10.0.0.2:14551", "/dev/ttyACM0"]
)
def test_the_supported_connection_strings(good: str) -> None:
    assert check_connection(good) == good


@pytest.mark.parametrize(
    "bad", ["127.0.0.1:5760", "tcp:127.0.0.1", "udp:1.2.3.4:5", "tcp:host:99999", "ttyUSB0"]
)
def test_a_bad_connection_string_is_one_error(bad: str) -> None:
    with pytest.raises(ValueError, match=r"HOST:PORT"):
        check_connection(bad)


def test_the_config_rejects_what_cannot_work() -> None:
    with pytest.raises(ConfigError, match="mavlink_bridge: connection must be"):
        build(MavlinkBridgeConfig, {"connection": "5760"}, where="mavlink_bridge")
    with pytest.raises(ConfigError, match="command_rate must be >= 5 Hz"):
        build(MavlinkBridgeConfig, {"command_rate": 4.0}, where="mavlink_bridge")
    with pytest.raises(ConfigError, match="command_timeout must be > 0"):
        build(MavlinkBridgeConfig, {"command_timeout": 0.0}, where="mavlink_bridge")
    with pytest.raises(ConfigError, match=r"source_system must be 1\.\.255"):
        build(MavlinkBridgeConfig, {"source_system": 0}, where="mavlink_bridge")
    cfg = MavlinkBridgeConfig()
    assert (cfg.connection, cfg.source_system, cfg.source_component) == (
        "tcp:127.0.0.1:5760",
        1,
        191,
    )
    assert cfg.source_component == p.MAV_COMP_ID_ONBOARD_COMPUTER
    assert (cfg.arm, cfg.set_guided, cfg.command_timeout) == (False, True, 0.5)


def heartbeat(link: MavLink) -> None:
    link.send(
        link.mav.heartbeat_encode(p.MAV_TYPE_ONBOARD_CONTROLLER, p.MAV_AUTOPILOT_INVALID, 0, 0, 4)
    )


def receive(link: MavLink, kind: str, timeout: float = 5.0) -> object:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for msg in link.receive(0.1):
            if msg.get_type() == kind:
                return msg
    pytest.fail(f"no {kind} within {timeout} s")


def test_tcp_carries_mavlink2_and_an_eof_is_a_link_error() -> None:
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(1)
        port = listener.getsockname()[1]
        ours = MavLink(TcpClient("127.0.0.1", port), 1, 191)
        peer, _ = listener.accept()
        heartbeat(ours)
        data = peer.recv(4096)
        assert data[0] == 0xFD  # MAVLink 2
        parser = mav2.MAVLink(None)
        (msg,) = parser.parse_buffer(data)
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 191)
        assert (msg.type, msg.autopilot) == (p.MAV_TYPE_ONBOARD_CONTROLLER, p.MAV_AUTOPILOT_INVALID)
        peer.close()
        with pytest.raises(LinkError, match="closed by the vehicle"):
            ours.receive(5.0)  # readable at once: the EOF
        ours.close()


def test_a_refused_tcp_connection_is_one_link_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: refused
        with pytest.raises(LinkError, match=rf"tcp:127.0.0.1:{port}: "):
            open_transport(f"tcp:127.0.0.1:{port}", 115200)


def test_udpin_answers_whoever_spoke_last_and_udpout_sends_there() -> None:
    vehicle = MavLink(Udp("127.0.0.1", 0, listen=True), 1, 1)
    port = vehicle.transport.sock.getsockname()[1]  # type: ignore[attr-defined]
    bridge = MavLink(Udp("127.0.0.1", port, listen=False), 1, 191)
    try:
        heartbeat(vehicle)  # nobody has spoken yet: nowhere to send, no error
        heartbeat(bridge)
        got = receive(vehicle, "HEARTBEAT")
        assert got.get_srcComponent() == 191  # type: ignore[attr-defined]
        heartbeat(vehicle)  # now to the bridge's address
        assert receive(bridge, "HEARTBEAT").get_srcComponent() == 1  # type: ignore[attr-defined]
    finally:
        vehicle.close()
        bridge.close()


def test_a_serial_device_carries_mavlink() -> None:
    master, slave = os.openpty()
    try:
        link = MavLink(Serial(os.ttyname(slave), 57600), 1, 191)
        heartbeat(link)
        data = b""
        deadline = time.monotonic() + 5.0
        parser = mav2.MAVLink(None)
        msgs: list[object] = []
        while not msgs and time.monotonic() < deadline:
            data = os.read(master, 4096)
            msgs = [m for m in parser.parse_buffer(data) or [] if m.get_type() == "HEARTBEAT"]
        assert msgs
        os.write(
            master,
            mav2.MAVLink_heartbeat_message(10, 3, 1, 15, 4, 3).pack(mav2.MAVLink(None, 1, 1)),
        )
        got = receive(link, "HEARTBEAT")
        assert got.custom_mode == p.ROVER_MODE_GUIDED  # type: ignore[attr-defined]
        link.close()
    finally:
        os.close(master)
        os.close(slave)


def test_a_path_that_is_not_a_serial_port_is_one_link_error() -> None:
    with pytest.raises(LinkError, match="/no/such/device"):
        open_transport("/no/such/device", 115200)
    with pytest.raises(LinkError, match="unsupported baud rate 12345"):
        open_transport("/dev/null", 12345)


class Replay:
    """A transport that hands out the bytes given, once."""

    def __init__(self, data: bytes) -> None:
        self.data = data

    def read(self, timeout: float) -> bytes:
        out, self.data = self.data, b""
        return out

    def write(self, data: bytes) -> None:
        pass

    def close(self) -> None:
        pass


def frames(key: bytes | None, count: int) -> bytes:
    """``count`` vehicle heartbeats, signed with ``key`` (None: unsigned)."""
    sender = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    if key is not None:
        sender.signing.secret_key = key
        sender.signing.sign_outgoing = True
        sender.signing.timestamp = signing_timestamp()
    hb = sender.heartbeat_encode(p.MAV_TYPE_GROUND_ROVER, p.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3)
    return b"".join(bytes(hb.pack(sender)) for _ in range(count))


KEY, OTHER = bytes(range(32)), bytes(range(1, 33))


@pytest.mark.parametrize(
    ("ours", "theirs", "read", "bad", "signed"),
    [
        (KEY, KEY, 3, 0, 3),  # the same key: read, and counted signed
        (KEY, OTHER, 0, 3, 0),  # another key: refused, counted
        (KEY, None, 0, 3, 0),  # a keyed link refuses the unsigned too
        (None, KEY, 3, 0, 3),  # no key: signed frames read unchecked, counted
        (None, None, 3, 0, 0),
    ],
    ids=["same-key", "another-key", "keyed-unsigned", "unkeyed-signed", "unkeyed-unsigned"],
)
def test_the_link_counts_frames_by_their_signature(
    ours: bytes | None, theirs: bytes | None, read: int, bad: int, signed: int
) -> None:
    link = MavLink(Replay(frames(theirs, 3)), 1, 191, ours)
    assert len(link.receive(0.0)) == read
    assert (link.bad_signatures, link.signed_frames) == (bad, signed)
