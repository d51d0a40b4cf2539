"""An MCAP file of bus messages: one channel per key, JSON messages with JSON Schemas.

The channel's topic is the topic registry's name (``pose``, ``status/local_planner``), its
metadata holds the Zenoh key and the message type; each type's schema is generated from the
message definitions (common/json_form.py), registered once. ``log_time`` is when the message
was received (the recorder's wall clock, Unix time), ``publish_time`` its own stamp,
``sequence`` the publisher's per-key sequence number. Chunks are small and zstd-compressed,
and :meth:`RecordingWriter.flush` (the recorder calls it every ``flush_period``, 1 s) closes
the open chunk, so a writer killed mid-run loses at most what arrived since the last flush. On
close the per-key counts and gaps (from the sequence numbers) go into the file's metadata
``zennav.keys``, and what the recorder itself could not record into ``zennav.recorder``.

View channels (``view/...``) carry the same data in Foxglove's well-known schemas
(services/recorder/foxglove.py); their metadata holds ``view_of`` (the Zenoh key they show).

Split recordings (:class:`RecordingSet`), the naming a reader relies on:

- no split configured: the recording is exactly the file ``DIR/NAME.mcap`` it was asked for;
- split by size or duration: ``DIR/NAME_0000.mcap``, ``DIR/NAME_0001.mcap``, ... (the index
  zero-padded to at least 4 digits, from 0, in recording order), and never ``DIR/NAME.mcap``
  itself. Every message is in exactly one file, in receipt order: file k+1 starts with the
  message that followed file k's last, so log times never overlap and nothing is lost at a
  split. Each file is a complete recording (summary, index, ``zennav.keys`` for its own
  messages) and carries the metadata ``zennav.split`` = {"set": NAME, "index": "k"}.
  :func:`recording_files` lists a set in order from ``DIR/NAME.mcap`` or any of its members.
- a recorder never overwrites: if ``DIR/NAME.mcap`` or a member of its set exists, NAME
  becomes ``NAME-2`` (then ``NAME-3``, ...) for the whole recording (a restarted recorder
  starts a new recording beside the old one).
"""

from __future__ import annotations

import json
import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from common.json_form import json_schema, schema_name, to_json
from common.messages import Header, Message
from services.recorder.accounting import KeyStats

CHUNK_SIZE = 64 * 1024  # [bytes] small: a killed writer loses at most the last chunk
PROFILE = ""  # not ros1/ros2: JSON with JSON Schemas, which the Foxglove app reads
SPLIT_DIGITS = 4  # [-] at least this many digits in a split file's index
_MEMBER = re.compile(r"^(?P<set>.+)_(?P<index>\d{4,})\.mcap$")


def _ns(t: float) -> int:
    return max(0, round(t * 1e9))


def header_of(msg: Message) -> Header | None:
    """A message's header: its ``header``, or the message itself for a bare Header (the
    ``clock`` key); None for a part without one."""
    if isinstance(msg, Header):
        return msg
    header = getattr(msg, "header", None)
    return header if isinstance(header, Header) else None


def split_name(out: Path, index: int) -> Path:
    """The ``index``-th file of the split set of ``out`` (``DIR/NAME.mcap``)."""
    return out.with_name(f"{out.stem}_{index:0{SPLIT_DIGITS}d}.mcap")


def recording_files(path: str | os.PathLike[str]) -> list[Path]:
    """The files of a recording in order: ``[path]`` for a plain file, else the split set that
    ``path`` (``DIR/NAME.mcap`` or a member ``DIR/NAME_0003.mcap``) names; [] if none exists."""
    p = Path(path)
    m = _MEMBER.match(p.name)
    stem = m.group("set") if m is not None else p.stem
    members = []
    if p.parent.is_dir():
        for q in p.parent.iterdir():
            mm = _MEMBER.match(q.name)
            if mm is not None and mm.group("set") == stem:
                members.append((int(mm.group("index")), q))
    if m is None and p.is_file():
        return [p]
    return [q for _, q in sorted(members)]


def fresh_out(out: Path) -> Path:
    """``out``, or ``NAME-2.mcap``, ``NAME-3.mcap``, ... : the first whose recording (plain or
    split) does not exist yet."""
    candidate, n = out, 1
    while candidate.exists() or recording_files(candidate):
        n += 1
        candidate = out.with_name(f"{out.stem}-{n}{out.suffix}")
    return candidate


class RecordingWriter:
    """Writes bus messages (and view messages) to one MCAP file."""

    def __init__(
        self, out: str | os.PathLike[str] | IO[bytes], chunk_size: int = CHUNK_SIZE
    ) -> None:
        if isinstance(out, str | os.PathLike):
            self._f: IO[bytes] = open(out, "wb")  # noqa: SIM115  # closed by close()
            self._own = True
        else:
            self._f, self._own = out, False
        self._w = Writer(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile=PROFILE, library="zennav")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.stats: dict[str, KeyStats] = {}
        self.metadata: dict[str, dict[str, str]] = {}  # more metadata records, written on close
        self.messages = 0  # written so far, views included
        self.first_log_time: float | None = None  # [s] of the first message written
        self._closed = False

    def _schema(self, name: str, make: Callable[[], dict[str, Any]]) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            data = json.dumps(make()).encode()
            sid = self._w.register_schema(name, "jsonschema", data)
            self._schemas[name] = sid
        return sid

    def _channel(self, topic: str, schema: int, meta: dict[str, str]) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            cid = self._w.register_channel(topic, "json", schema, meta)
            self._channels[topic] = cid
        return cid

    def _add(self, cid: int, received: float, data: bytes, stamp: float, seq: int) -> None:
        self._w.add_message(cid, _ns(received), data, _ns(stamp), seq & 0xFFFFFFFF)
        self.messages += 1
        if self.first_log_time is None:
            self.first_log_time = received

    def write(self, topic: str, key: str, msg: Message, received: float) -> None:
        """One message that arrived on ``key`` at ``received`` [s] (the receiver's clock)."""
        cls = type(msg)
        header = header_of(msg)
        stamp = header.stamp if header is not None else received
        seq = int(header.seq) if header is not None else 0
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schema(schema_name(cls), lambda: json_schema(cls))
            cid = self._channel(topic, sid, {"zenoh_key": key, "type": cls.__name__})
        data = json.dumps(to_json(msg), separators=(",", ":")).encode()
        self._add(cid, received, data, stamp, seq)
        self.stats.setdefault(key, KeyStats()).add(seq)

    def write_view(
        self,
        topic: str,
        schema: str,
        schema_doc: Callable[[], dict[str, Any]],
        view_of: str,
        doc: dict[str, Any],
        received: float,
        stamp: float,
        seq: int,
    ) -> None:
        """A view message ``doc`` (a Foxglove well-known type named ``schema``) on ``topic``."""
        cid = self._channels.get(topic)
        if cid is None:
            cid = self._channel(topic, self._schema(schema, schema_doc), {"view_of": view_of})
        self._add(cid, received, json.dumps(doc, separators=(",", ":")).encode(), stamp, seq)

    def flush(self) -> None:
        """Close the open chunk and write everything out: a kill after this loses nothing
        written before it."""
        if not self._closed:
            self._w.flush()  # type: ignore[no-untyped-call]

    @property
    def size(self) -> int:
        """[bytes] written to the file so far (the open chunk not counted)."""
        return self._f.tell()

    def close(self) -> None:
        """Write the summary, the index and the per-key accounting; the file is complete."""
        if self._closed:
            return
        self._closed = True
        keys = {k: json.dumps(s.summary(), separators=(",", ":")) for k, s in self.stats.items()}
        self._w.add_metadata("zennav.keys", keys)
        for name, record in self.metadata.items():
            self._w.add_metadata(name, record)
        self._w.finish()  # type: ignore[no-untyped-call]
        if self._own:
            self._f.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


class RecordingSet:
    """A recording that may be split by size or duration into numbered files (see the module
    docstring for the naming). ``split_size`` [bytes] / ``split_duration`` [s] of 0: never.
    The split happens before a message, never inside one, so each message lands in exactly
    one file. ``on_close(writer)`` runs before each file is finished (to add its metadata)."""

    def __init__(
        self,
        out: Path,
        split_size: int = 0,
        split_duration: float = 0.0,
        chunk_size: int = CHUNK_SIZE,
        on_close: Callable[[RecordingWriter], None] | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.out = fresh_out(out)
        self.split = split_size > 0 or split_duration > 0
        self._size, self._duration = split_size, split_duration
        self._chunk = chunk_size
        self._on_close = on_close
        self._clock = clock
        self.index = 0
        self.files: list[Path] = []
        self.stats: dict[str, KeyStats] = {}  # over the whole set
        self.writer = self._open()

    @property
    def first_path(self) -> Path:
        """The file a user opens first: ``out`` itself, or the set's file 0."""
        return split_name(self.out, 0) if self.split else self.out

    def _open(self) -> RecordingWriter:
        path = split_name(self.out, self.index) if self.split else self.out
        path.parent.mkdir(parents=True, exist_ok=True)
        w = RecordingWriter(path, chunk_size=self._chunk)
        if self.split:
            w.metadata["zennav.split"] = {"set": self.out.stem, "index": str(self.index)}
        self.files.append(path)
        self._opened = self._clock()
        return w

    def _close_file(self) -> None:
        if self._on_close is not None:
            self._on_close(self.writer)
        self.writer.close()

    def rotate_if_due(self, now: float) -> bool:
        """Start the next file if the current one is full or old enough (and holds a
        message); True if it did."""
        if not self.split or self.writer.messages == 0:
            return False
        w = self.writer
        full = self._size > 0 and w.size >= self._size
        old = self._duration > 0 and now - self._opened >= self._duration
        if not (full or old):
            return False
        self._close_file()
        self.index += 1
        self.writer = self._open()
        return True

    def write(self, topic: str, key: str, msg: Message, received: float) -> None:
        self.rotate_if_due(received)
        self.writer.write(topic, key, msg, received)
        header = header_of(msg)
        self.stats.setdefault(key, KeyStats()).add(int(header.seq) if header is not None else 0)

    def close(self) -> None:
        self._close_file()
