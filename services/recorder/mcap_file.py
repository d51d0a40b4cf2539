"""An MCAP file of bus messages: one channel per key, JSON messages with JSON Schemas.

The channel's topic is the topic registry's name (``pose``, ``status/local_planner``), its
metadata holds the Zenoh key and the message type; each type's schema is generated from the
message definitions (common/json_form.py), registered once. ``log_time`` is when the message
was received, ``publish_time`` its own stamp, ``sequence`` the publisher's per-key sequence
number. Chunks are small and zstd-compressed, so a writer killed mid-run loses little; on
close the per-key counts and gaps (from the sequence numbers) go into the file's metadata
``zennav.keys``.
"""

from __future__ import annotations

import json
import os
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from common.json_form import json_schema, schema_name, to_json
from common.messages import Message
from services.recorder.accounting import KeyStats

CHUNK_SIZE = 64 * 1024  # [bytes] small: a killed writer loses at most the last chunk
PROFILE = ""  # not ros1/ros2: JSON with JSON Schemas, which the Foxglove app reads


def _ns(t: float) -> int:
    return max(0, round(t * 1e9))


class RecordingWriter:
    """Writes bus messages to one MCAP file."""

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
        self._schemas: dict[type[Message], int] = {}
        self._channels: dict[str, int] = {}
        self.stats: dict[str, KeyStats] = {}
        self._closed = False

    def _schema(self, cls: type[Message]) -> int:
        sid = self._schemas.get(cls)
        if sid is None:
            data = json.dumps(json_schema(cls)).encode()
            sid = self._w.register_schema(schema_name(cls), "jsonschema", data)
            self._schemas[cls] = sid
        return sid

    def _channel(self, topic: str, key: str, cls: type[Message]) -> int:
        cid = self._channels.get(key)
        if cid is None:
            meta = {"zenoh_key": key, "type": cls.__name__}
            cid = self._w.register_channel(topic, "json", self._schema(cls), meta)
            self._channels[key] = cid
        return cid

    def write(self, topic: str, key: str, msg: Message, received: float) -> None:
        """One message that arrived on ``key`` at ``received`` [s] (the receiver's clock)."""
        header: Any = getattr(msg, "header", None)
        stamp = header.stamp if header is not None else received
        seq = int(header.seq) if header is not None else 0
        cid = self._channel(topic, key, type(msg))
        data = json.dumps(to_json(msg), separators=(",", ":")).encode()
        self._w.add_message(cid, _ns(received), data, _ns(stamp), seq & 0xFFFFFFFF)
        self.stats.setdefault(key, KeyStats()).add(seq)

    def close(self) -> None:
        """Write the summary, the index and the per-key accounting; the file is complete."""
        if self._closed:
            return
        self._closed = True
        keys = {k: json.dumps(s.summary(), separators=(",", ":")) for k, s in self.stats.items()}
        self._w.add_metadata("zennav.keys", keys)
        self._w.finish()  # type: ignore[no-untyped-call]
        if self._own:
            self._f.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
