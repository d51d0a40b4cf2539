"""The MAVLink link, a thin layer over pymavlink's MAVLink 2 codec and a byte transport.

Connection strings (as MAVProxy / mavutil write them): ``tcp:HOST:PORT`` (connect, as to
ArduPilot SITL's 5760), ``udpin:HOST:PORT`` (listen; replies go to the last sender),
``udpout:HOST:PORT`` (send there; listen on an ephemeral port), or a serial device path with
the config's baud rate. pymavlink's own ``mavutil`` is not used: it keeps its dialect in a
process-wide global chosen by an environment variable, prints to stdout on every EOF and
reconnects by itself inside ``recv``; the bridge wants a link that fails loudly, once, so it
can stop commanding, report the drop and reconnect on its own schedule.
"""

from __future__ import annotations

import os
import select
import socket
import termios
import threading
import tty
from collections.abc import Sequence
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from common.mavlink_signing import signing_timestamp

READ_SIZE = 4096  # [bytes] per read
CONNECT_TIMEOUT = 2.0  # [s] for a TCP connect


class LinkError(OSError):
    """The link cannot be opened, or it failed (closed by the peer, an I/O error)."""


class MavlinkTransport(Protocol):
    """The byte stream under a MAVLink link (a TCP or UDP socket, a serial port). Not the bus's
    :class:`common.bus.Transport`, which moves keyed payloads between buses."""

    def read(self, timeout: float) -> bytes:
        """Bytes that arrived within ``timeout`` [s] (b"" if none); LinkError on EOF/error."""
        ...

    def write(self, data: bytes) -> None:
        """Send ``data``; LinkError on failure."""
        ...

    def close(self) -> None: ...


def _host_port(text: str, what: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise LinkError(f"{what}: expected HOST:PORT, got {text!r}")
    return host, int(port)


def _wait_readable(fd: Any, timeout: float) -> bool:
    ready, _, _ = select.select([fd], [], [], max(0.0, timeout))
    return bool(ready)


class TcpClient:
    def __init__(self, host: str, port: int) -> None:
        try:
            self.sock = socket.create_connection((host, port), timeout=CONNECT_TIMEOUT)
        except OSError as exc:
            raise LinkError(f"tcp:{host}:{port}: {exc.strerror or exc}") from None
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(None)
        self.name = f"tcp:{host}:{port}"

    def read(self, timeout: float) -> bytes:
        if not _wait_readable(self.sock, timeout):
            return b""
        try:
            data = self.sock.recv(READ_SIZE)
        except OSError as exc:
            raise LinkError(f"{self.name}: {exc.strerror or exc}") from None
        if not data:
            raise LinkError(f"{self.name}: closed by the vehicle")
        return data

    def write(self, data: bytes) -> None:
        try:
            self.sock.sendall(data)
        except OSError as exc:
            raise LinkError(f"{self.name}: {exc.strerror or exc}") from None

    def close(self) -> None:
        self.sock.close()


class Udp:
    """``udpin`` binds HOST:PORT and answers the last sender; ``udpout`` sends to HOST:PORT."""

    def __init__(self, host: str, port: int, listen: bool) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.name = f"{'udpin' if listen else 'udpout'}:{host}:{port}"
        self.peer: tuple[str, int] | None = None
        if listen:
            try:
                self.sock.bind((host, port))
            except OSError as exc:
                self.sock.close()
                raise LinkError(f"{self.name}: {exc.strerror or exc}") from None
        else:
            self.peer = (host, port)

    def read(self, timeout: float) -> bytes:
        if not _wait_readable(self.sock, timeout):
            return b""
        try:
            data, addr = self.sock.recvfrom(65535)
        except OSError as exc:  # e.g. ECONNREFUSED from a previous send: nobody there yet
            if isinstance(exc, ConnectionRefusedError):
                return b""
            raise LinkError(f"{self.name}: {exc.strerror or exc}") from None
        if self.name.startswith("udpin"):
            self.peer = addr
        return data

    def write(self, data: bytes) -> None:
        if self.peer is None:
            return  # udpin: nobody has spoken yet
        try:
            self.sock.sendto(data, self.peer)
        except ConnectionRefusedError:
            return  # udpout before the vehicle listens: datagrams are lost, as they may be
        except OSError as exc:
            raise LinkError(f"{self.name}: {exc.strerror or exc}") from None

    def close(self) -> None:
        self.sock.close()


class Serial:
    def __init__(self, device: str, baud: int) -> None:
        speed = getattr(termios, f"B{baud}", None)
        if speed is None:
            raise LinkError(f"{device}: unsupported baud rate {baud}")
        try:
            self.fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise LinkError(f"{device}: {exc.strerror or exc}") from None
        try:
            tty.setraw(self.fd)
            attrs = termios.tcgetattr(self.fd)
            attrs[4] = attrs[5] = speed
            termios.tcsetattr(self.fd, termios.TCSANOW, attrs)
        except termios.error as exc:
            os.close(self.fd)
            raise LinkError(f"{device}: not a serial port ({exc})") from None
        self.name = device

    def read(self, timeout: float) -> bytes:
        if not _wait_readable(self.fd, timeout):
            return b""
        try:
            data = os.read(self.fd, READ_SIZE)
        except BlockingIOError:
            return b""
        except OSError as exc:
            raise LinkError(f"{self.name}: {exc.strerror or exc}") from None
        if not data:
            raise LinkError(f"{self.name}: device closed")
        return data

    def write(self, data: bytes) -> None:
        try:
            os.write(self.fd, data)
        except OSError as exc:
            raise LinkError(f"{self.name}: {exc.strerror or exc}") from None

    def close(self) -> None:
        os.close(self.fd)


def check_connection(connection: str) -> str:
    """``connection`` if it is one of the supported forms, else a ValueError saying which."""
    kind, sep, rest = connection.partition(":")
    if sep and kind in ("tcp", "udpin", "udpout"):
        try:
            _host_port(rest, kind)
        except LinkError as exc:
            raise ValueError(str(exc)) from None
        return connection
    if connection.startswith("/"):
        return connection
    raise ValueError(
        f"connection must be tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or a serial "
        f"device path, got {connection!r}"
    )


def open_transport(connection: str, baud: int) -> MavlinkTransport:
    """The transport of a connection string; LinkError when it cannot be opened."""
    kind, sep, rest = connection.partition(":")
    if sep and kind == "tcp":
        return TcpClient(*_host_port(rest, kind))
    if sep and kind in ("udpin", "udpout"):
        return Udp(*_host_port(rest, kind), listen=kind == "udpin")
    return Serial(connection, baud)


class MavLink:
    """MAVLink 2 over a transport: ``send`` packs and writes, ``receive`` reads and parses.
    Writes come from one thread and reads from another; each holds its own lock."""

    def __init__(
        self,
        transport: MavlinkTransport,
        source_system: int,
        source_component: int,
        key: bytes | None = None,
    ) -> None:
        self.transport = transport
        self._wlock = threading.Lock()
        self.mav = mavlink2.MAVLink(self, srcSystem=source_system, srcComponent=source_component)
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = signing_timestamp()
        # With a key, frames signed with another key (or not signed) are refused; without
        # one, signed frames are read unchecked. Both are counted, so the bridge can say why
        # a vehicle is deaf or silent to it.
        self.bad_signatures = 0  # [-] frames refused for their signature
        self.signed_frames = 0  # [-] frames that carried a signature

    def write(self, data: bytes) -> None:  # pymavlink's MAVLink writes through this
        self.transport.write(bytes(data))

    def send(self, msg: Any) -> None:
        with self._wlock:
            self.mav.send(msg)

    def receive(self, timeout: float) -> Sequence[Any]:
        """The messages that arrived within ``timeout`` [s] (bad bytes skipped)."""
        data = self.transport.read(timeout)
        if not data:
            return ()
        out = []
        for m in self.mav.parse_buffer(data) or ():
            if m.get_type() == "BAD_DATA":
                if "signature" in str(m.reason):
                    self.bad_signatures += 1
                continue
            if m.get_header().incompat_flags & mavlink2.MAVLINK_IFLAG_SIGNED:
                self.signed_frames += 1
            out.append(m)
        return out

    def close(self) -> None:
        self.transport.close()
