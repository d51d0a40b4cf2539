"""`zennav vehicle sign`: turn MAVLink 2 signing on (or off) on the vehicle itself.

    zennav vehicle sign --connection tcp:127.0.0.1:5762 --key FILE [--current FILE]
    zennav vehicle sign --connection ... --off --current FILE

It talks to the vehicle directly (not through the bus: the bridge need not run) and sends
SETUP_SIGNING with the key of ``--key`` (a file in one of common/mavlink_signing.py's forms,
the same file the bridge's ``signing_key`` names). ArduPilot stores the key (it survives a
reboot), signs everything it sends on every link, and from then on drops every message that
is not signed with the key, but on its first link (SERIAL0: a board's USB, the SITL's TCP
5760), which it takes as physically secure, and but RADIO_STATUS and RADIO (radios cannot
sign). So a vehicle with a key takes a new SETUP_SIGNING only signed with the key it has:
``--current FILE``. ``--off`` sends the all-zero key, which turns signing off. ArduPilot
refuses SETUP_SIGNING while armed.

Then it checks: it asks the vehicle for a message with a command signed with the new key
(plain with ``--off``) and waits for the COMMAND_ACK, taken only when it is signed with that
key (plain with ``--off``). Exit 0: the vehicle answered so; 1: no answer, or the link
cannot be opened (one line on stderr, saying which); 3: the vehicle is armed; 2: bad
arguments or key files.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from common.mavlink_signing import KEY_BYTES, read_signing_key, signing_timestamp
from services.mavlink_bridge import protocol as p
from services.mavlink_bridge.link import LinkError, MavLink, check_connection, open_transport
from zennav.errors import CliError

ARMED = 3  # exit code: ArduPilot refuses SETUP_SIGNING while armed
ASK_PERIOD = 0.5  # [s] between the checking commands
HEARTBEAT_PERIOD = 1.0  # [s] our own heartbeat: the vehicle then treats the link as a GCS's


def add_parser(sub: Any) -> None:
    p_ = sub.add_parser(
        "sign",
        help="turn MAVLink 2 signing on (or off) on the vehicle",
        description=(
            "Send SETUP_SIGNING to the vehicle over a MAVLink connection, then check that it "
            "answers a command signed with the new key."
        ),
    )
    p_.add_argument("--connection", required=True, help="tcp:HOST:PORT, udpin:, udpout: or a tty")
    p_.add_argument("--baud", type=int, default=115200, help="[bit/s] serial devices only")
    which = p_.add_mutually_exclusive_group(required=True)
    which.add_argument("--key", type=Path, help="the new signing key file")
    which.add_argument("--off", action="store_true", help="turn signing off (needs --current)")
    p_.add_argument("--current", type=Path, help="the key the vehicle has now, if it has one")
    p_.add_argument("--target-system", type=int, default=1, help="the vehicle's system id")
    p_.add_argument("--target-component", type=int, default=1, help="its autopilot's component")
    p_.add_argument("--source-system", type=int, default=255, help="ours (default 255, a GCS)")
    p_.add_argument("--source-component", type=int, default=190, help="ours (default 190)")
    p_.add_argument("--timeout", type=float, default=10.0, help="[s] for each answer")
    p_.add_argument("--json", action="store_true", help="one JSON line on stdout")
    p_.set_defaults(func=run_cmd)


def _key(path: Path, what: str) -> bytes:
    try:
        return read_signing_key(path)
    except OSError as exc:
        raise CliError(f"{what} {path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise CliError(f"{what}: {exc}") from None


class Session:
    """The MAVLink link to the vehicle, read until something from it turns up."""

    def __init__(self, link: MavLink, args: argparse.Namespace) -> None:
        self.link = link
        self.system, self.component = args.target_system, args.target_component
        self.last_heartbeat = -float("inf")

    def pump(self, want: str, deadline: float) -> Any:
        """The vehicle's next ``want`` message before ``deadline`` (monotonic), else None."""
        while time.monotonic() < deadline:
            now = time.monotonic()
            if now - self.last_heartbeat >= HEARTBEAT_PERIOD:
                self.last_heartbeat = now
                mav = self.link.mav
                self.link.send(
                    mav.heartbeat_encode(p.MAV_TYPE_GCS, p.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                )
            for msg in self.link.receive(min(0.1, max(0.0, deadline - now))):
                ours = want != "HEARTBEAT" or msg.get_srcComponent() == self.component
                if msg.get_srcSystem() == self.system and msg.get_type() == want and ours:
                    return msg
        return None


def _use_key(link: MavLink, key: bytes | None) -> None:
    signing = link.mav.signing
    signing.secret_key = key
    signing.sign_outgoing = key is not None
    signing.timestamp = max(signing.timestamp, signing_timestamp())
    signing.allow_unsigned_callback = None


def sign(args: argparse.Namespace, new: bytes | None, current: bytes | None) -> tuple[int, str]:
    """(exit code, what happened in one line)."""
    conn = args.connection
    try:
        transport = open_transport(conn, args.baud)
    except LinkError as exc:
        return 1, str(exc)
    link = MavLink(transport, args.source_system, args.source_component, current)
    # whatever key the vehicle has (if any), its heartbeat says it is there and not armed
    link.mav.signing.allow_unsigned_callback = lambda _mav, _msg_id: True
    try:
        s = Session(link, args)
        hb = s.pump("HEARTBEAT", time.monotonic() + args.timeout)
        if hb is None:
            return 1, f"{conn}: no heartbeat from system {s.system} within {args.timeout:g} s"
        if hb.base_mode & p.MAV_MODE_FLAG_SAFETY_ARMED:
            return ARMED, "the vehicle is armed: it refuses SETUP_SIGNING then; disarm it first"
        key = new if new is not None else bytes(KEY_BYTES)
        stamp = signing_timestamp() if new is not None else 0
        link.send(link.mav.setup_signing_encode(s.system, s.component, key, stamp))
        _use_key(link, new)
        bad_before = link.bad_signatures
        sent_at = time.monotonic()
        deadline = sent_at + args.timeout
        while time.monotonic() < deadline:
            ask = link.mav.command_long_encode(
                s.system, s.component, p.MAV_CMD_REQUEST_MESSAGE, 0, p.MSG_HEARTBEAT, 0, 0, 0, 0,
                0, 0,
            )  # fmt: skip
            link.send(ask)
            ack = s.pump("COMMAND_ACK", min(deadline, time.monotonic() + ASK_PERIOD))
            if ack is None or ack.command != p.MAV_CMD_REQUEST_MESSAGE:
                continue
            signed = bool(ack.get_header().incompat_flags & 1)
            if signed == (new is not None):
                took = time.monotonic() - sent_at
                state = "on" if new is not None else "off"
                return 0, f"signing {state}: the vehicle answered as it should after {took:.1f} s"
        if new is not None and link.bad_signatures > bad_before:
            return 1, (
                f"{conn}: the vehicle still signs with another key: it had one already "
                "(give it with --current), or it ignored SETUP_SIGNING"
            )
        return 1, f"{conn}: no answer under the new signing within {args.timeout:g} s"
    finally:
        link.close()


def run_cmd(args: argparse.Namespace) -> int:
    try:
        check_connection(args.connection)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if not args.timeout > 0:
        raise CliError(f"--timeout must be > 0 s, got {args.timeout}")
    if args.off and args.current is None:
        raise CliError("--off needs --current FILE: the vehicle takes it only signed")
    new = _key(args.key, "--key") if args.key is not None else None
    current = _key(args.current, "--current") if args.current is not None else None
    code, said = sign(args, new, current)
    if args.json:
        state = "off" if args.off else "on"
        doc = {"ok": code == 0, "signing": state if code == 0 else None, "said": said}
        sys.stdout.write(json.dumps(doc) + "\n")
    elif code == 0:
        print(said)
    if code != 0:
        print(f"zennav vehicle sign: {said}", file=sys.stderr)
    return code
