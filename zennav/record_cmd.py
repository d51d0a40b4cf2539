"""`zennav record [--keys EXPR] [--out FILE] [--duration S]`: record a running stack's bus.

It joins the stack as one more peer of its mesh (the endpoints of the running `zennav up`, or
``--connect``; zennav/status_cmd.py), runs the recorder's node (services/recorder/node.py: the
same queue, writer thread, flushes, views and accounting as the service) until --duration
seconds have passed or Ctrl-C / SIGTERM, finishes the file and prints where it is and what it
holds. ``--keys`` is a Zenoh key expression (default: every key of the robot). The node gets
the robot profile of the stack's config: ``--config``, else the file the running `zennav up`
runs (its runtime file), else RobotParams' defaults.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from common.clock import WallClock
from common.config import ConfigError, build
from common.cpu import apply_cpu_policy
from common.kinematics import RobotParams
from common.node import NodeContext
from common.stack import load_stack
from services.recorder.config import RecorderConfig
from services.recorder.node import RecorderNode, out_path
from zennav.errors import CliError
from zennav.status_cmd import add_client, open_client, stack_config, stack_endpoints, topics_of


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "record",
        help="record a running stack's bus into MCAP",
        description="Record every key of the robot (or --keys) into an MCAP file.",
    )
    add_client(p)
    p.add_argument("--keys", default=None, metavar="EXPR", help="Zenoh key expression")
    p.add_argument("--out", type=Path, default=None, help="FILE.mcap (default: the section's)")
    p.add_argument("--duration", type=float, default=None, help="[s] wall; default: until Ctrl-C")
    p.set_defaults(func=run_cmd)


def _say(text: str) -> None:
    sys.stderr.write(f"zennav record: {text}\n")
    sys.stderr.flush()


def stack_robot(robot: str, config: Path | None) -> RobotParams:
    """The robot profile of the stack config in use: ``config``, else the running `zennav up`
    of ``robot``'s, else the defaults (a bad file: ConfigError, one line)."""
    path = config if config is not None else stack_config(robot)
    return load_stack(path).config.robot if path is not None else RobotParams()


def run_cmd(args: argparse.Namespace) -> int:
    topics = topics_of(args)
    duration = math.inf if args.duration is None else float(args.duration)
    if not duration > 0 or (args.duration is not None and math.isinf(duration)):
        raise CliError(
            f"--duration must be finite and > 0 s (leave it out: until Ctrl-C), got {args.duration}"
        )
    section: dict[str, Any] = {}
    if args.keys is not None:
        section["keys"] = args.keys
    if args.out is not None:
        section["out"] = str(args.out)
    try:
        config = build(RecorderConfig, section, where="zennav record")
    except ConfigError as exc:
        raise CliError(str(exc).removeprefix("zennav record: ")) from None
    endpoints = stack_endpoints(topics.robot, args.connect)
    if not endpoints:
        raise CliError(f"no running zennav up for robot {topics.robot!r} (give --connect)")
    robot = stack_robot(topics.robot, args.config)
    log = logging.getLogger("zennav.record")
    # as the recorder service does: before the session, so that its threads inherit it
    log.info("cpu: %s", apply_cpu_policy(config.cpu()))
    bus = open_client(endpoints, args)
    stop = threading.Event()

    def on_signal(_signum: int, _frame: object) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    ctx = NodeContext("record", bus, topics, WallClock(), config, robot, "wall", log=log)
    try:
        node = RecorderNode(ctx, out=out_path(config.out))
        try:
            node.start()
        except ValueError as exc:  # a key expression zenoh rejects
            node.close()
            raise CliError(f"--keys: {exc}") from None
        _say(f"recording {node.expr} to {node.path} (Ctrl-C to stop)")
        end = time.monotonic() + duration
        while not stop.wait(min(0.2, max(0.0, end - time.monotonic()))):
            if time.monotonic() >= end:
                break
            node.tick()
        node.close()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        bus.close()
    files = node.set.files if node.set is not None else []
    _say(
        f"recorded {node.written} messages ({node.dropped_total} dropped by the recorder, "
        f"{node.missing()} missed by the bus) in {', '.join(str(f) for f in files)}"
    )
    print(node.path)
    return 0
