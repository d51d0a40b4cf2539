"""`zennav router`: a Zenoh router (a router-mode session, as zenohd runs) for the stacks that
join the bus as its clients (a stack config's ``router``, `zennav up --robots N`).

Zenoh's routing does the work: the router forwards data, liveliness and queries between its
clients and any peers or routers connected to it; zennav only configures it (the endpoints,
multicast scouting off, shared memory off, and a ``--zenoh-config`` JSON5 base for the rest).
It runs until Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from common.bus import BusError, open_router
from common.stack import ENDPOINT_PATTERN
from zennav.errors import CliError


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "router",
        help="run a Zenoh router that stacks join as clients",
        description="A Zenoh router (router-mode session) on the given endpoints, until stopped.",
    )
    p.add_argument(
        "--listen",
        action="append",
        required=True,
        metavar="ENDPOINT",
        help="where clients connect, e.g. tcp/0.0.0.0:7447 (repeat for several)",
    )
    p.add_argument(
        "--zenoh-config", type=Path, default=None, help="a Zenoh JSON5 file as the base config"
    )
    p.set_defaults(func=run_cmd)


def run_cmd(args: argparse.Namespace) -> int:
    for ep in args.listen:
        if re.fullmatch(ENDPOINT_PATTERN, ep) is None:
            raise CliError(f"--listen: {ep!r} is not a Zenoh endpoint like tcp/HOST:PORT")
    stop = threading.Event()

    def on_signal(_signum: int, _frame: object) -> None:
        stop.set()

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, on_signal)
    try:
        session = open_router(args.listen, config_file=args.zenoh_config)
    except BusError as exc:
        raise CliError(str(exc)) from None
    try:
        sys.stderr.write(f"zennav router: routing on {', '.join(args.listen)}\n")
        sys.stderr.flush()
        stop.wait()
    finally:
        session.close()  # type: ignore[no-untyped-call]
    return 0
