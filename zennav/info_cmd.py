"""`zennav info FILE.mcap`: what a recording holds.

Per channel: the topic, the Zenoh key, the message type, the message count, the rate over the
recording, and what the publisher's sequence numbers say was missed (from the file's
``zennav.keys`` metadata, which the recorder writes on close; "-" when the file has none, as a
recovered file may not). Then the recording's start, end and duration (log times).
``--json`` prints {"file", "duration_s", "start_s", "end_s", "channels": [{"topic", "key",
"type", "count", "rate_hz", "missing", "gaps", "restarts"}]}. A file the mcap reader cannot
read is one line and exit 2.
"""

from __future__ import annotations

import argparse
import errno
import json
import struct
import sys
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader

from zennav.errors import CliError
from zennav.recording import RecordingError, check_magic, unreadable


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "info",
        help="what a recording holds: channels, counts, rates, duration, gaps",
        description="Summarise an MCAP recording: per channel count, rate and missed messages.",
    )
    p.add_argument("file", type=Path, metavar="FILE.mcap")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=run_cmd)


def summarise(path: Path) -> dict[str, Any]:
    """The recording's summary as --json prints it; CliError for an unreadable file."""
    try:
        check_magic(path)
        with path.open("rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise CliError(f"{path}: no summary section (an unfinished file? see recover)")
            stats = summary.statistics
            keys: dict[str, dict[str, str]] = {}
            for record in reader.iter_metadata():
                if record.name == "zennav.keys":
                    keys = {k: json.loads(v) for k, v in record.metadata.items()}
    except OSError as exc:
        if exc.errno == errno.EINVAL:  # the reader sought before the start: a file cut short
            raise CliError(str(unreadable(path, exc))) from None
        raise CliError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except RecordingError as exc:
        raise CliError(str(exc)) from None
    except (McapError, ValueError, EOFError, struct.error) as exc:
        raise CliError(str(unreadable(path, exc))) from None
    start, end = stats.message_start_time / 1e9, stats.message_end_time / 1e9
    duration = max(0.0, end - start)
    channels = []
    for cid, ch in sorted(summary.channels.items()):
        count = int(stats.channel_message_counts.get(cid, 0))
        key = ch.metadata.get("zenoh_key", "")
        acct = keys.get(key, {})
        channels.append(
            {
                "topic": ch.topic,
                "key": key,
                "type": ch.metadata.get("type", ""),
                "count": count,
                "rate_hz": round(count / duration, 3) if duration > 0 else None,
                "missing": int(acct["missing"]) if "missing" in acct else None,
                "gaps": acct.get("gaps"),
                "restarts": int(acct["restarts"]) if "restarts" in acct else None,
            }
        )
    return {
        "file": str(path),
        "start_s": start,
        "end_s": end,
        "duration_s": round(duration, 6),
        "channels": channels,
    }


def run_cmd(args: argparse.Namespace) -> int:
    doc = summarise(args.file)
    if args.json:
        json.dump(doc, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(f"{doc['file']}: {doc['duration_s']:.3f} s, {len(doc['channels'])} channels")
    head = ("TOPIC", "TYPE", "COUNT", "RATE [Hz]", "MISSED", "GAPS")
    table = [head]
    for c in doc["channels"]:
        rate = "-" if c["rate_hz"] is None else f"{c['rate_hz']:.2f}"
        missed = "-" if c["missing"] is None else str(c["missing"])
        table.append((c["topic"], c["type"], str(c["count"]), rate, missed, c["gaps"] or "-"))
    widths = [max(len(r[i]) for r in table) for i in range(len(head))]
    for r in table:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)).rstrip())
    return 0
