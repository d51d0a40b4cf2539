"""`zennav recover FILE [--out OUT]`: a complete MCAP file from one whose writer was killed.

It writes OUT (default ``FILE``'s name with ``-recovered`` before ``.mcap``), reads it back
and says what it salvaged: messages, channels, the time span, and where reading the input
stopped (services/recorder/salvage.py). An input that is not an MCAP file, or cannot be read,
is one line and exit 2 (never 0, never a traceback). ``--json`` prints {"file", "out",
"messages", "channels", "start_s", "end_s", "stopped", "bytes_read", "bytes_total",
"per_topic"}.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from services.recorder.salvage import Unreadable, salvage
from zennav.errors import CliError


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "recover",
        help="a complete recording from one whose writer was killed",
        description="Salvage every complete chunk of an MCAP file into a new, indexed file.",
    )
    p.add_argument("file", type=Path, metavar="FILE.mcap")
    p.add_argument("--out", type=Path, default=None, help="default: FILE-recovered.mcap")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=run_cmd)


def run_cmd(args: argparse.Namespace) -> int:
    src: Path = args.file
    out: Path = args.out if args.out is not None else src.with_name(f"{src.stem}-recovered.mcap")
    if out.resolve() == src.resolve():
        raise CliError(f"{out}: the output must not be the input")
    if not src.is_file():
        raise CliError(f"{src}: no such file")
    try:
        got = salvage(src, out)
    except Unreadable as exc:
        raise CliError(str(exc)) from None
    if args.json:
        doc = {"file": str(src), **asdict(got), "out": str(got.out)}
        sys.stdout.write(json.dumps(doc) + "\n")
        return 0
    span = got.end_s - got.start_s
    tail = f"; reading stopped at {got.stopped}" if got.stopped else "; the input was complete"
    print(
        f"{out}: salvaged {got.messages} messages on {got.channels} channels, {span:.3f} s "
        f"({got.bytes_read} of {got.bytes_total} bytes read{tail})"
    )
    for topic, n in sorted(got.per_topic.items()):
        print(f"  {topic}  {n}")
    return 0
