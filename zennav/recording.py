"""Reading a recording back into our messages: one MCAP file, or a split set, in log_time order.

A recording is what services/recorder/mcap_file.py writes: a channel per key named after the
topic registry, the Zenoh key and the message type in the channel's metadata, JSON messages
(common/json_form.py). A split set is several such files of one run; they are merged by
log_time (a heap over the files' own log_time-ordered streams), so a message at a split is
neither lost nor out of order. The Foxglove view channels (schemas ``foxglove.*``) are views
of the same messages for other tools and are skipped.

``FILE`` may be one file, a folder (every ``*.mcap`` in it), or a split set: the recorder
writes ``NAME_0000.mcap``, ``NAME_0001.mcap``, ... for a recording asked for as ``NAME.mcap``,
and either name, or any member's, reads the whole set in order.
A file the mcap reader cannot read, or a message that is not a valid message of its type, is
a one-line :class:`RecordingError` naming the file (and the channel).
"""

from __future__ import annotations

import errno
import heapq
import json
import re
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mcap.exceptions import McapError
from mcap.reader import make_reader

from common.json_form import JsonFormError, from_json
from common.messages import MESSAGE_TYPES, Message
from common.topics import topic

FOXGLOVE_PREFIX = "foxglove."  # schema names of the recorder's view channels
_TYPES = {cls.__name__: cls for cls in MESSAGE_TYPES}
Keep = Callable[[str, str], bool]  # (topic name, Zenoh key) -> read this channel
_SPLIT = re.compile(r"^(?P<stem>.+)_(?P<n>\d{4,})$")  # the recorder's NAME_0000


class RecordingError(ValueError):
    """A recording cannot be read (one line: the file, and what is wrong)."""


MCAP_MAGIC = b"\x89MCAP0\r\n"  # the first 8 bytes of every MCAP file
RECOVER_HINT = "truncated or unfinished? `zennav recover {}` salvages what it can"


def check_magic(path: Path) -> None:
    """RecordingError unless ``path`` starts as an MCAP file does (one line, in words)."""
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(head) < len(MCAP_MAGIC):
        raise RecordingError(
            f"{path}: not an MCAP file ({len(head)} bytes, shorter than MCAP's 8-byte magic)"
        )
    if head != MCAP_MAGIC:
        raise RecordingError(f"{path}: not an MCAP file (it does not start with MCAP's magic)")


def unreadable(path: Path, exc: Exception) -> RecordingError:
    """The one line for an MCAP file its reader gave up on."""
    text = " ".join(str(exc).split())[:120]
    return RecordingError(
        f"{path}: not a readable MCAP file ({type(exc).__name__}: {text}); "
        + RECOVER_HINT.format(path)
    )


@dataclass(frozen=True)
class Recorded:
    """One message of a recording."""

    topic: str  # the registry's topic name (``pose``, ``status/local_planner``)
    key: str  # the Zenoh key it arrived on
    msg: Message
    log_time: int  # [ns] when the recorder received it
    publish_time: int  # [ns] the message's own stamp
    sequence: int  # the publisher's per-key sequence number
    data: bytes  # the JSON as recorded


def split_set(path: Path) -> list[Path]:
    """The files of the recording ``path`` names, in name order (see the module doc)."""
    if path.is_file() and path.suffix != ".mcap":
        return [path]  # a file by another name is read as it is (and told if not MCAP)
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if not files:
            raise RecordingError(f"{path}: no .mcap file in this folder")
        return files
    m = _SPLIT.match(path.stem)
    stem = m.group("stem") if m and path.exists() else path.stem
    siblings = []
    for p in path.parent.glob("*.mcap"):
        sm = _SPLIT.match(p.stem)
        if p == path or (sm is not None and sm.group("stem") == stem):
            siblings.append(p)
    if not siblings:
        raise RecordingError(f"{path}: no such file (nor a split set {stem}_<n>.mcap)")
    return sorted(siblings, key=_order)


def _order(p: Path) -> tuple[str, int]:
    m = _SPLIT.match(p.stem)
    return (m.group("stem"), int(m.group("n"))) if m else (p.stem, -1)


def message_type(path: Path, channel_topic: str, metadata: dict[str, str]) -> type[Message]:
    """The message class of a channel: its ``type`` metadata, else the registry's topic."""
    name = metadata.get("type", "")
    if name in _TYPES:
        return _TYPES[name]
    try:
        return topic(channel_topic.split("/")[0]).type
    except KeyError:
        raise RecordingError(
            f"{path}: channel {channel_topic!r}: unknown message type {name!r}"
        ) from None


def _read_one(path: Path, f: IO[bytes], keep: Keep | None) -> Iterator[Recorded]:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages(log_time_order=True):
        if schema is not None and schema.name.startswith(FOXGLOVE_PREFIX):
            continue
        key = channel.metadata.get("zenoh_key", channel.topic)
        if keep is not None and not keep(channel.topic, key):
            continue
        cls = message_type(path, channel.topic, dict(channel.metadata))
        try:
            msg = from_json(cls, json.loads(message.data))
        except (JsonFormError, ValueError) as exc:
            raise RecordingError(f"{path}: channel {channel.topic!r}: {exc}") from None
        yield Recorded(
            channel.topic,
            key,
            msg,
            message.log_time,
            message.publish_time,
            message.sequence,
            bytes(message.data),
        )


def _guarded(path: Path, keep: Keep | None) -> Iterator[Recorded]:
    check_magic(path)
    try:
        with path.open("rb") as f:
            yield from _read_one(path, f, keep)
    except OSError as exc:
        if exc.errno == errno.EINVAL:  # the reader sought before the start: a file cut short
            raise unreadable(path, exc) from None
        raise RecordingError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except RecordingError:
        raise
    except (McapError, EOFError, ValueError, KeyError, struct.error) as exc:  # a broken file
        raise unreadable(path, exc) from None


def read_recording(path: str | Path, keep: Keep | None = None) -> Iterator[Recorded]:
    """Every message of the recording at ``path`` (one file or a split set), in log_time order;
    ``keep(topic, key)`` says which channels to read (None: all but the view channels)."""
    files = split_set(Path(path))
    streams = [_guarded(p, keep) for p in files]
    # ties between files keep the files' order (a split writes the earlier file first)
    yield from heapq.merge(*streams, key=lambda r: r.log_time)
