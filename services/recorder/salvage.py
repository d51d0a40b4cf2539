"""A complete MCAP file from one whose writer was killed (`zennav recover`).

A killed recorder leaves the header, its schemas and channels and every chunk it flushed, then
possibly a partial chunk, and no summary, index or metadata. :func:`salvage` reads the records
in order (chunk CRCs checked: a chunk is taken whole or not at all), stops at the first
incomplete or damaged record, and writes what it read into a new file with a summary and an
index. The per-key counts and gaps (``zennav.keys``) are computed again from the salvaged
messages' sequence numbers when the input has none. ``zennav.recovered`` says where it came
from and why reading stopped. The new file is then read back with the mcap reader and its
counts checked against what was written.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from services.recorder.accounting import KeyStats
from services.recorder.mcap_file import CHUNK_SIZE, PROFILE


class Unreadable(ValueError):
    """The input is not an MCAP file at all, or cannot be read (one line)."""


@dataclass
class Salvaged:
    """What :func:`salvage` wrote, as read back from the new file."""

    out: Path
    messages: int
    channels: int
    per_topic: dict[str, int] = field(default_factory=dict)
    start_s: float = 0.0  # [s] log time of the first message
    end_s: float = 0.0  # [s] of the last
    stopped: str = ""  # why reading the input stopped ("" = it was complete)
    bytes_read: int = 0
    bytes_total: int = 0


def salvage(src: Path, out: Path) -> Salvaged:
    """Write ``out`` from ``src``; Unreadable if ``src`` has no MCAP header or cannot be
    opened. ``out`` is complete whatever ``src``'s tail holds."""
    try:
        total = os.path.getsize(src)
        f = src.open("rb")
    except OSError as exc:
        raise Unreadable(f"{src}: cannot read: {exc.strerror or exc}") from None
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    metadata: list[Metadata] = []
    with f, out.open("wb") as g:
        w = Writer(g, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        sids: dict[int, int] = {}
        cids: dict[int, int] = {}
        stats: dict[str, KeyStats] = {}
        stopped = ""
        started = False
        records = StreamReader(f, validate_crcs=True).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as exc:  # the damaged tail: EOF, CRC, zstd, a bad length...
                if not started:
                    g.close()
                    out.unlink(missing_ok=True)
                    raise Unreadable(f"{src}: not an MCAP file ({type(exc).__name__})") from None
                stopped = f"{type(exc).__name__} at byte {f.tell()} of {total}"
                break
            if not started:
                w.start(profile=PROFILE, library="zennav recover")
                started = True
            if isinstance(record, Schema) and record.id not in sids:
                schemas[record.id] = record
                sids[record.id] = w.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel) and record.id not in cids:
                channels[record.id] = record
                cids[record.id] = w.register_channel(
                    record.topic,
                    record.message_encoding,
                    sids.get(record.schema_id, 0),
                    dict(record.metadata),
                )
            elif isinstance(record, Message) and record.channel_id in cids:
                w.add_message(
                    cids[record.channel_id],
                    record.log_time,
                    record.data,
                    record.publish_time,
                    record.sequence,
                )
                key = channels[record.channel_id].metadata.get("zenoh_key")
                if key:
                    stats.setdefault(key, KeyStats()).add(record.sequence)
            elif isinstance(record, Metadata):
                metadata.append(record)
        if not started:
            g.close()
            out.unlink(missing_ok=True)
            raise Unreadable(f"{src}: empty, not an MCAP file")
        names = {m.name for m in metadata}
        for m in metadata:
            w.add_metadata(m.name, dict(m.metadata))
        if "zennav.keys" not in names:
            w.add_metadata(
                "zennav.keys",
                {k: json.dumps(s.summary(), separators=(",", ":")) for k, s in stats.items()},
            )
        w.add_metadata(
            "zennav.recovered",
            {"from": str(src), "stopped": stopped, "bytes_read": str(f.tell())},
        )
        bytes_read = f.tell()
        w.finish()  # type: ignore[no-untyped-call]
    return _read_back(out, stopped, bytes_read, total)


def _read_back(out: Path, stopped: str, bytes_read: int, total: int) -> Salvaged:
    """The new file's own account of itself, through the mcap reader's summary and a full
    pass over its messages (the two must agree)."""
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise McapError(f"{out}: the recovered file has no summary")
        stats = summary.statistics
        per_topic: Counter[str] = Counter()
        for _, channel, _ in reader.iter_messages(log_time_order=False):
            per_topic[channel.topic] += 1
    n = sum(per_topic.values())
    if n != stats.message_count:
        raise McapError(f"{out}: {n} messages read back, the summary says {stats.message_count}")
    return Salvaged(
        out,
        n,
        len(summary.channels),
        dict(per_topic),
        stats.message_start_time / 1e9 if n else 0.0,
        stats.message_end_time / 1e9 if n else 0.0,
        stopped,
        bytes_read,
        total,
    )
