"""`zennav vehicle`: the MAVLink bridge's view of the vehicle, and why it will not move.

It joins the stack's bus as `zennav status` does (the runtime file `zennav up` writes, or
``--connect``), asks for the VehicleStatus the bridge serves (``vehicle``), and else
waits for the next one it publishes (every 0.5 s). Plain output is one ``key: value`` line
per field, the preflight's reasons one per line; ``--json`` prints one line ``{"link",
"link_age_s", "connection", "mode", "armed", "gps_fix", "battery_v", "battery_pct",
"commands": {"sent", "refused", "suppressed"}, "reconnects", "last_target": {"v", "w"},
"preflight": [...], "note", "stage"}`` (stage: where the bridge is with the vehicle,
services/mavlink_bridge/core.py's Stage). Exit 0 when the vehicle can be commanded (link up,
nothing in the preflight), 3 when something is in the way; nothing heard: one line on
stderr, exit 1. ``zennav vehicle sign`` (zennav/vehicle_sign.py) sets the vehicle's MAVLink
signing key.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from typing import Any

from common.bus import BusError
from common.messages import VehicleStatus
from common.topics import Topics
from zennav import vehicle_sign
from zennav.errors import CliError
from zennav.status_cmd import add_client, open_client, stack_endpoints, topics_of

NO_VEHICLE = "no vehicle status on the bus (is mavlink_bridge running?)"
BLOCKED = 3  # exit code: heard, but the vehicle will not move


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "vehicle",
        help="the MAVLink bridge's vehicle status and preflight",
        description=(
            "Show the vehicle as the MAVLink bridge sees it: link, mode, arming, GPS, "
            "battery, commands sent/refused/suppressed, and why it will not move."
        ),
    )
    add_client(p)
    p.add_argument("--timeout", type=float, default=3.0, help="[s] longest wait (default 3)")
    p.add_argument("--json", action="store_true", help="one JSON line on stdout")
    p.set_defaults(func=run_cmd)
    actions = p.add_subparsers(dest="action", metavar="{sign}", parser_class=type(p))
    vehicle_sign.add_parser(actions)


def fetch(
    topics: Topics, endpoints: list[str], timeout: float, args: argparse.Namespace
) -> VehicleStatus | None:
    """The served status, else the next published one, within ``timeout`` [s]."""
    got: list[VehicleStatus] = []
    arrived = threading.Event()

    def on_status(msg: VehicleStatus) -> None:
        got.append(msg)
        arrived.set()

    bus = open_client(endpoints, args)
    try:
        bus.subscribe(topics.vehicle, VehicleStatus, on_status)
        end = time.monotonic() + timeout
        # The session needs a moment to reach the mesh: ask again until the deadline.
        while time.monotonic() < end and not arrived.is_set():
            try:
                served = bus.get(topics.vehicle, VehicleStatus, timeout=min(0.5, timeout))
            except BusError:
                served = None
            if served is not None:
                return served
            arrived.wait(min(0.2, max(0.0, end - time.monotonic())))
    finally:
        bus.close()
    return got[-1] if got else None


def as_doc(st: VehicleStatus) -> dict[str, Any]:
    return {
        "link": st.link,
        "link_age_s": None if st.link_age is None else round(st.link_age, 3),
        "connection": st.connection,
        "mode": st.mode or None,
        "armed": bool(st.armed),
        "gps_fix": None if st.gps_fix < 0 else st.gps_fix,
        "battery_v": st.battery_voltage,
        "battery_pct": st.battery_remaining,
        "commands": {
            "sent": st.commands_sent,
            "refused": st.commands_refused,
            "suppressed": st.commands_suppressed,
        },
        "reconnects": st.reconnects,
        "last_target": {"v": st.v, "w": st.w},
        "preflight": [r for r in st.preflight.split("; ") if r],
        "note": st.note,
        "stage": st.stage or None,
    }


def _text(doc: dict[str, Any]) -> str:
    def show(value: Any, unit: str = "") -> str:
        return "-" if value is None else f"{value}{unit}"

    age = doc["link_age_s"]
    lines = [
        f"link:        {doc['link']} ({doc['connection']}"
        + (f", last heartbeat {age:.1f} s ago)" if age is not None else ")"),
        f"stage:       {show(doc['stage'])}",
        f"mode:        {show(doc['mode'])}",
        f"armed:       {'yes' if doc['armed'] else 'no'}",
        f"gps fix:     {show(doc['gps_fix'])}",
        f"battery:     {show(doc['battery_v'], ' V')}, {show(doc['battery_pct'], ' %')}",
        "commands:    {sent} sent, {refused} refused, {suppressed} suppressed".format(
            **doc["commands"]
        ),
        f"reconnects:  {doc['reconnects']}",
        f"last target: v {doc['last_target']['v']:.2f} m/s, w {doc['last_target']['w']:.2f} rad/s",
    ]
    if doc["note"]:
        lines.append(f"last event:  {doc['note']}")
    if doc["preflight"]:
        lines.append("will not move:")
        lines += [f"  - {r}" for r in doc["preflight"]]
    else:
        lines.append("preflight:   ok, nothing in the way")
    return "\n".join(lines)


def run_cmd(args: argparse.Namespace) -> int:
    topics = topics_of(args)
    if not 0 < args.timeout < math.inf:
        raise CliError(f"--timeout must be finite and > 0 s, got {args.timeout}")
    endpoints = stack_endpoints(args.robot, args.connect)
    st = fetch(topics, endpoints, args.timeout, args) if endpoints else None
    if st is None:
        print(NO_VEHICLE, file=sys.stderr)
        return 1
    doc = as_doc(st)
    if args.json:
        sys.stdout.write(json.dumps(doc) + "\n")
    else:
        print(_text(doc))
    return 0 if st.link == "up" and not doc["preflight"] else BLOCKED
