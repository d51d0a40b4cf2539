"""recorder: every key of the robot (or the section's key expression) into MCAP.

It must never slow the control loop, so the Zenoh callback only appends the raw payload and
its receipt time to a bounded queue; one writer thread, woken every ``batch_period`` (not by
each message: fewer wake-ups beside the loop), decodes, converts to JSON and writes what is
queued (services/recorder/mcap_file.py). A payload the queue has no room for is dropped and counted
(per key, in the status and in the file's ``zennav.recorder`` metadata), never silently; a
payload that does not decode is dropped and counted as every service counts bad messages
(ServiceStatus.dropped); a key outside the topic registry is counted as ``unknown``.

The writer flushes the open chunk every ``flush_period`` (1 s), so a SIGKILLed recorder leaves
a file `zennav recover` turns into a complete one with all but the last second. On
SIGINT/SIGTERM the queue is drained and the file finished (summary, index, per-key counts and
gaps). ``log_time`` is the receipt time on the recorder's wall clock (Unix time), whatever
the stack's time base: replay keeps the original timing from it.

``python -m services.recorder --config FILE [--out FILE.mcap]``: ``--out`` (what `zennav up`
passes) overrides the section's ``out``.
"""

from __future__ import annotations

import functools
import json
import queue
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

from common.node import STATUS_PERIOD, Node, NodeContext
from services.recorder.config import RecorderConfig
from services.recorder.foxglove import VIEWS, schema_stub
from services.recorder.mcap_file import RecordingSet, RecordingWriter, header_of

Item = tuple[str, bytes, float]  # (key, payload, receipt time [s] Unix)


def out_path(template: str, now: float | None = None) -> Path:
    """The section's ``out`` with ``{time}`` as the UTC start time."""
    t = datetime.fromtimestamp(time.time() if now is None else now, tz=UTC)
    return Path(template.format(time=t.strftime("%Y%m%dT%H%M%SZ")))


class RecorderNode(Node):
    tick_period = 0.2

    def __init__(self, ctx: NodeContext[RecorderConfig], out: Path | None = None) -> None:
        super().__init__(ctx)
        self.cfg: RecorderConfig = ctx.config
        self.expr = self.cfg.keys if self.cfg.keys is not None else ctx.topics.everything
        self.requested = out if out is not None else out_path(self.cfg.out)
        self.queue: queue.Queue[Item] = queue.Queue(maxsize=self.cfg.queue)
        self.counts_lock = threading.Lock()
        self.dropped: dict[str, int] = {}  # queue full, per key
        self.unknown = 0  # keys outside the registry
        self.failed = 0  # writes that raised (a full disk): counted, logged
        self.written = 0  # bus messages written
        self._dropped_in_file = 0  # the drop total when the current file opened
        self.set: RecordingSet | None = None
        self._writer = threading.Thread(target=self._run, name="recorder-writer", daemon=True)
        self._stop_writer = threading.Event()
        self._cpu0, self._wall0 = time.process_time(), time.monotonic()
        self._last_detail = -float("inf")
        self._root = f"{ctx.topics.root}/"

    @property
    def path(self) -> Path:
        """The first file of the recording (before start: the one asked for)."""
        return self.set.first_path if self.set is not None else self.requested

    @property
    def dropped_total(self) -> int:
        with self.counts_lock:
            return sum(self.dropped.values())

    def start(self) -> None:
        c = self.cfg
        self.set = RecordingSet(
            self.requested, c.split_size, c.split_duration, c.chunk_size, self._file_metadata
        )
        self.log.info("recording %s to %s", self.expr, self.set.first_path)
        self._writer.start()
        # Raw payloads: decoding waits for the writer thread, off the Zenoh callback.
        self._subs.append(self.bus.transport.declare_subscriber(self.expr, self._on_payload))

    def _on_payload(self, key: str, payload: bytes) -> None:
        try:
            self.queue.put_nowait((key, payload, time.time()))
        except queue.Full:
            with self.counts_lock:
                self.dropped[key] = self.dropped.get(key, 0) + 1

    # -- the writer thread ---------------------------------------------------------------

    def _run(self) -> None:
        period = self.cfg.flush_period
        next_flush = time.monotonic() + period
        while True:
            stopping = self._stop_writer.wait(self.cfg.batch_period)
            self._drain()
            if stopping:
                return  # what was queued before the stop is written
            if time.monotonic() >= next_flush:
                self._flush()
                next_flush = time.monotonic() + period

    def _drain(self) -> None:
        """Write everything queued now."""
        while True:
            try:
                item = self.queue.get_nowait()
            except queue.Empty:
                return
            self._write(*item)

    def _flush(self) -> None:
        assert self.set is not None
        try:
            self.set.writer.flush()
        except Exception:
            self.failed += 1
            self.log.exception("flushing %s failed", self.set.files[-1])

    def _write(self, key: str, payload: bytes, received: float) -> None:
        assert self.set is not None
        spec = self.topics.spec_of(key)
        if spec is None:
            self.unknown += 1
            return
        msg = self.bus.decode(key, payload, spec.type)
        if msg is None:
            return  # counted by the bus, in ServiceStatus.dropped
        topic = key[len(self._root) :] if spec.name == "status" else spec.name
        try:
            self.set.write(topic, key, msg, received)
            self.written += 1
            views = VIEWS.get(spec.name, ()) if self.cfg.views else ()
            header = header_of(msg)
            if views and header is not None:
                for v in views:
                    doc = v.convert(msg, self.ctx.robot.radius)
                    self.set.writer.write_view(
                        v.channel,
                        v.schema,
                        functools.partial(schema_stub, v.schema),
                        key,
                        doc,
                        received,
                        header.stamp,
                        header.seq,
                    )
        except Exception:
            self.failed += 1
            if self.failed == 1 or self.failed % 1000 == 0:
                self.log.exception("writing a message of %s failed (%d so far)", key, self.failed)

    def _file_metadata(self, writer: RecordingWriter) -> None:
        """What the recorder could not record while this file was open, and its CPU."""
        with self.counts_lock:
            dropped = dict(self.dropped)
        total = sum(dropped.values())
        writer.metadata["zennav.recorder"] = {
            "keys": self.expr,
            "dropped": str(total - self._dropped_in_file),  # queue full, in this file's time
            "dropped_total": str(total),
            "dropped_by_key": json.dumps(dropped, separators=(",", ":")),
            "undecodable": str(self.bus.dropped_total),
            "unknown_keys": str(self.unknown),
            "failed_writes": str(self.failed),
            "cpu_s": f"{time.process_time() - self._cpu0:.3f}",
            "wall_s": f"{time.monotonic() - self._wall0:.3f}",
        }
        self._dropped_in_file = total

    # -- the node ------------------------------------------------------------------------

    def missing(self) -> int:
        """Messages the publishers' sequence numbers say never arrived, over the recording."""
        if self.set is None:
            return 0
        return sum(s.missing for s in list(self.set.stats.values()))

    def tick(self) -> None:
        now = time.monotonic()
        if now - self._last_detail < STATUS_PERIOD:
            return  # the counts change all the time: one status line a second is enough
        self._last_detail = now
        problems = f", {self.failed} failed writes" if self.failed else ""
        problems += f", {self.unknown} unknown keys" if self.unknown else ""
        self.detail = (
            f"{self.written} msgs, {self.dropped_total} dropped, {self.missing()} missed, "
            f"queue {self.queue.qsize()}{problems}; {self.path}"
        )

    def close(self) -> None:
        """Stop receiving, write what is queued, finish the file(s)."""
        super().close()  # no callback puts after this
        if self._writer.is_alive():
            self._stop_writer.set()
            self._writer.join()
        if self.set is not None:
            self.set.close()
            self.log.info(
                "recorded %d messages (%d dropped, %d missed) in %s",
                self.written,
                self.dropped_total,
                self.missing(),
                ", ".join(str(p) for p in self.set.files),
            )
