"""rerun_sink: logs the bus to Rerun (an .rrd file, a served viewer or a spawned one).

The bus callbacks only offer each message to a bounded queue (a per-topic throttle on the
messages' stamps, then drop-oldest, both counted: services/rerun_sink/flow.py); the node's
own loop takes at most ``batch`` messages a tick, turns them into shapes (scene.py) and logs
them (rr_log.py). So a slow or unreachable viewer slows only this loop, never a publisher,
and memory stays bounded by the queue (and the served viewer's ``memory_limit``).

rerun-sdk is optional (``pip install 'zennav[viz]'``): without it the service says so once,
logs nothing and still reports ready, so the stack runs. ``--sink`` and ``--rrd`` override
the section (what `zennav up` passes: ``--headless`` writes the .rrd into its --out).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

from common.messages import Message
from common.node import Node, NodeContext
from common.topics import topic
from services.rerun_sink.config import RerunSinkConfig
from services.rerun_sink.flow import DropOldest, Throttle
from services.rerun_sink.scene import Scene

VIEWED = (
    "map",
    "path",
    "pose",
    "scan",
    "obstacles",
    "candidates",
    "keypoint",
    "goal",
    "cmd_vel",
    "plan_result",
    "sim_outcome",
)
"""The registry's topics the view draws."""

REPORT_PERIOD = 10.0  # [s] wall, between log lines with the counts
DETAIL_PERIOD = 1.0  # [s] wall, between updates of the counts in the status detail
NO_RERUN = "rerun-sdk is not installed (pip install 'zennav[viz]'): logging nothing"


class SinkFailed(RuntimeError):
    """The configured sink (a served or spawned viewer, an .rrd) could not be started."""


Item = tuple[str, Message, float]  # (topic, message, received [s] on the monotonic clock)


def load_rr_log() -> ModuleType:
    """services.rerun_sink.rr_log (ImportError without rerun-sdk)."""
    from services.rerun_sink import rr_log

    return rr_log


class RerunSinkNode(Node):
    tick_period = 0.1  # [s] a viewer needs no more; fewer wake-ups beside the control loop

    def __init__(
        self, ctx: NodeContext[RerunSinkConfig], loader: Callable[[], ModuleType] = load_rr_log
    ) -> None:
        super().__init__(ctx)
        self.cfg: RerunSinkConfig = ctx.config
        throttle = Throttle(dataclasses.asdict(self.cfg.throttle))
        self.queue: DropOldest[Item] = DropOldest(self.cfg.queue, throttle)
        self.throttle = throttle
        self.scene = Scene(ctx.robot.radius, self.cfg.trail, self.cfg.max_trails)
        self._loader = loader
        self.rr: ModuleType | None = None
        self.rec: Any = None  # rerun.RecordingStream
        self.where: str | None = None  # what a user opens: the .rrd path or the viewer's URL
        self.logged = 0
        self.last_report = self.last_detail = time.monotonic()

    def start(self) -> None:
        try:
            rr = self._loader()
        except ImportError:
            self.log.warning(NO_RERUN)  # once: the service stays up and idle
            self.detail = "idle: rerun-sdk is not installed"
            return
        c = self.cfg
        self.rr, self.rec = rr, rr.new_stream()
        rrd = Path(c.rrd) if c.sink == "rrd" else None
        try:
            self.where = rr.connect(self.rec, c.sink, rrd, c.grpc_port, c.memory_limit, c.bind)
        except Exception as exc:  # no viewer binary, no display, a port taken
            # an error in the status, never a quiet .rrd in place of the viewer asked for
            raise SinkFailed(f"cannot start the {c.sink} sink: {exc}") from exc
        self.log.info("logging the bus to %s", self.where)
        self.detail = f"logging to {self.where}"
        for name in VIEWED:
            spec = topic(name)
            self.subscribe(self.topics.key(name), spec.type, self._offer(name))

    def _offer(self, name: str) -> Callable[[Message], None]:
        def on_msg(msg: Message) -> None:
            header = getattr(msg, "header", None)
            received = time.monotonic()
            stamp = float(header.stamp) if header is not None else received
            self.queue.offer(name, stamp, (name, msg, received))

        return on_msg

    def tick(self) -> None:
        if self.rr is None:
            return
        self.drain(self.cfg.batch)
        now = time.monotonic()
        if now - self.last_detail >= DETAIL_PERIOD:  # `zennav status` shows the counts
            self.last_detail = now
            c = self.queue.counts
            self.detail = f"logging to {self.where}: {self.logged} logged, {c.dropped} dropped"
        if now - self.last_report >= REPORT_PERIOD:
            self.last_report = now
            self.report()

    def drain(self, most: int) -> int:
        """Log up to ``most`` queued messages; how many were taken."""
        assert self.rr is not None
        items = self.queue.take(most)
        for name, msg, received in items:
            frame = self.scene.frame(name, msg, received)
            if frame is not None:
                self.rr.log_frame(self.rec, frame)
                self.logged += 1
        return len(items)

    def report(self) -> None:
        c = self.queue.counts
        self.log.info(
            "logged %d, throttled %d, dropped %d (queue full), waiting %d",
            self.logged,
            c.throttled,
            c.dropped,
            len(self.queue),
        )

    def close(self) -> None:
        super().close()  # no more arrivals
        if self.rr is None:
            return
        deadline = time.monotonic() + 2.0  # [s] what is queued goes out, within reason
        while self.drain(self.cfg.batch) and time.monotonic() < deadline:
            pass
        self.report()
        self.rec.flush(timeout_sec=2.0)
        self.rec.disconnect()
