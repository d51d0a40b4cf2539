"""MAVLink peers of a signed ArduPilot Rover SITL, for tests/integration/test_sitl_signing.py.
Each runs inside the SITL's network namespace and prints one JSON line.

    python sitl_signing_peer.py probe PORT [--key FILE] [--mode NAME] [--arm] [--drive S]
        commands as a ground station would send them (signed with --key, else unsigned):
        a mode change, arming, then S seconds of 1 m/s velocity targets; prints the
        COMMAND_ACKs it got, what the vehicle's heartbeats said and how far it moved.
    python sitl_signing_peer.py bridge CONFIG WATCH_PORT UNTIL SECONDS
        the MAVLink bridge (python -m services.mavlink_bridge --config CONFIG) and a Zenoh
        session of its stack: waits until the bridge's VehicleStatus matches UNTIL
        ("driving", or a word of its preflight), then sends cmd_vel 0.5 m/s for SECONDS;
        meanwhile a plain listener on WATCH_PORT (it sends nothing but heartbeats) records
        the vehicle's modes, arming and position. Prints the bridge's stages and last
        preflight, and what the listener saw.

Where the vehicle moved is from GLOBAL_POSITION_INT (streamed by the SITL on every port,
readable without the key: signing authenticates, it does not encrypt).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from common.mavlink_signing import read_signing_key, signing_timestamp

CONNECT_TIMEOUT = 30.0  # [s] for the SITL's port to accept
ACK_TIMEOUT = 2.0  # [s] for a COMMAND_ACK
UNTIL_TIMEOUT = 90.0  # [s] wall, for the bridge to get where it is asked; only on failure
ROVER_MODES = {"MANUAL": 0, "HOLD": 4, "GUIDED": 15}
EARTH_RADIUS = 6378137.0  # [m]


def connect(port: int, key: bytes | None, sysid: int = 250) -> Any:
    # MAVLink 2 from the start: mavutil would otherwise switch to it at the first message
    # heard, with a new parser that has lost the signing set up here
    os.environ["MAVLINK20"] = "1"
    deadline = time.monotonic() + CONNECT_TIMEOUT
    while True:
        try:
            conn = mavutil.mavlink_connection(
                f"tcp:127.0.0.1:{port}",
                source_system=sysid,
                source_component=190,
                autoreconnect=False,
                dialect="ardupilotmega",
            )
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    if key is not None:
        # the vehicle's messages are read whatever their signature; ours go out signed
        conn.setup_signing(
            key, sign_outgoing=True, allow_unsigned_callback=lambda _m, _i: True,
            initial_timestamp=signing_timestamp(),
        )  # fmt: skip
    return conn


class Watch:
    """What the vehicle says on a connection: modes, arming, and its track [m]."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self.modes: list[int] = []
        self.armed = False
        self.start: tuple[float, float] | None = None
        self.last: tuple[float, float] | None = None
        self.far = 0.0  # [m] from where it was at the mark (first heard, or mark())
        self.acks: dict[int, int] = {}
        self.frames = self.signed = 0  # the vehicle's messages, and those of them signed
        self.last_hb = 0.0

    def pump(self, seconds: float, ack: int | None = None) -> None:
        """Read for ``seconds``, or until the COMMAND_ACK of ``ack`` arrives."""
        end = time.monotonic() + seconds
        while time.monotonic() < end and (ack is None or ack not in self.acks):
            if time.monotonic() - self.last_hb >= 1.0:
                self.last_hb = time.monotonic()
                self.conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None or msg.get_srcSystem() != 1:
                continue
            self.frames += 1
            self.signed += msg.get_header().incompat_flags & 1
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                if not self.modes or self.modes[-1] != msg.custom_mode:
                    self.modes.append(msg.custom_mode)
                self.armed |= bool(msg.base_mode & 128)
            elif kind == "GLOBAL_POSITION_INT":
                lat, lon = msg.lat / 1e7, msg.lon / 1e7
                self.last = (lat, lon)
                if self.start is None:
                    self.start = (lat, lon)
                north = math.radians(lat - self.start[0]) * EARTH_RADIUS
                east = (
                    math.radians(lon - self.start[1]) * EARTH_RADIUS * math.cos(math.radians(lat))
                )
                self.far = max(self.far, math.hypot(north, east))
            elif kind == "COMMAND_ACK":
                self.acks[msg.command] = msg.result

    def mark(self) -> None:
        """Measure from where it is now."""
        if self.last is not None:
            self.start, self.far = self.last, 0.0

    def doc(self) -> dict[str, Any]:
        return {
            "modes": self.modes,
            "armed": self.armed,
            "moved_m": round(self.far, 3),
            "heard": self.start is not None,
            "signed": f"{self.signed}/{self.frames}",
        }


def probe(args: argparse.Namespace) -> dict[str, Any]:
    key = read_signing_key(args.key) if args.key is not None else None
    conn = connect(args.port, key)
    w = Watch(conn)
    w.pump(1.0)  # its heartbeat and where it is, before anything is asked
    w.mark()
    sent: list[int] = []
    if args.mode is not None:
        cmd = mavutil.mavlink.MAV_CMD_DO_SET_MODE
        conn.mav.command_long_send(1, 1, cmd, 0, 1, ROVER_MODES[args.mode], 0, 0, 0, 0, 0)
        sent.append(cmd)
        w.pump(ACK_TIMEOUT, cmd)
    if args.arm:
        cmd = mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM
        conn.mav.command_long_send(1, 1, cmd, 0, 1, 0, 0, 0, 0, 0, 0)
        sent.append(cmd)
        w.pump(ACK_TIMEOUT, cmd)
    end = time.monotonic() + args.drive
    while time.monotonic() < end:
        # as the bridge sends them: body frame, velocity and yaw rate (type_mask 1511)
        conn.mav.set_position_target_local_ned_send(
            0, 1, 1, 8, 1511, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0
        )
        w.pump(0.1)
    if args.drive:
        w.pump(1.0)  # the answer to the last target
    return {"sent": sent, "acks": {str(k): v for k, v in w.acks.items()}, **w.doc()}


def bridge(args: argparse.Namespace) -> dict[str, Any]:
    # here, not at the top: a probe starts sooner without Zenoh
    import yaml

    from common.bus import ZenohBus
    from common.messages import Header, Twist, VehicleStatus
    from common.node import delivery
    from common.stack import UP, mesh
    from common.topics import Topics

    cfg = yaml.safe_load(args.config.read_text())
    topics = Topics(cfg["namespace"])
    statuses: list[Any] = []  # VehicleStatus
    lock = threading.Lock()

    def on_status(msg: Any) -> None:
        with lock:
            statuses.append(msg)

    log = args.config.with_suffix(".log").open("wb")
    proc = subprocess.Popen(
        [sys.executable, "-m", "services.mavlink_bridge", "--config", str(args.config)],
        stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    log.close()
    listen, conn_to = mesh(cfg["endpoints"], UP)
    bus = ZenohBus.open(listen, conn_to, qos=delivery(topics))
    bus.subscribe(topics.vehicle, VehicleStatus, on_status)
    w = Watch(connect(args.watch_port, None, sysid=251))
    w.pump(0.5)
    w.mark()
    seq = 0

    def command(v: float) -> None:
        nonlocal seq
        seq += 1
        bus.publish(topics.cmd_vel, Twist(Header(time.monotonic(), seq), v, 0.0))

    def there() -> bool:
        with lock:
            st = statuses[-1] if statuses else None
        if st is None:
            return False
        return st.stage == args.until if args.until == "driving" else args.until in st.preflight

    try:
        deadline = time.monotonic() + UNTIL_TIMEOUT
        reached = False
        while time.monotonic() < deadline and proc.poll() is None:
            command(0.5)  # wanting to move all along: only a driving bridge passes it on
            w.pump(0.05)
            if there():
                reached = True
                break
        end = time.monotonic() + args.seconds
        while reached and time.monotonic() < end:
            command(0.5)
            w.pump(0.05)
        command(0.0)
        w.pump(1.0)
    finally:
        bus.close()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    with lock:
        stages: list[str] = []
        for st in statuses:
            if not stages or stages[-1] != st.stage:
                stages.append(st.stage)
        last = statuses[-1] if statuses else None
    return {
        "reached": reached,
        "stages": stages,
        "preflight": last.preflight if last else None,
        "sent": last.commands_sent if last else None,
        "vehicle": w.doc(),
    }


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="what", required=True)
    pr = sub.add_parser("probe")
    pr.add_argument("port", type=int)
    pr.add_argument("--key", type=Path)
    pr.add_argument("--mode", choices=sorted(ROVER_MODES))
    pr.add_argument("--arm", action="store_true")
    pr.add_argument("--drive", type=float, default=0.0)
    br = sub.add_parser("bridge")
    br.add_argument("config", type=Path)
    br.add_argument("watch_port", type=int)
    br.add_argument("until")
    br.add_argument("seconds", type=float)
    args = ap.parse_args(argv)
    out = probe(args) if args.what == "probe" else bridge(args)
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
