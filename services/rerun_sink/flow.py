"""How the sink keeps off the robot's back, on plain data: a per-topic throttle on the
messages' own stamps, and a bounded queue that drops the oldest and counts what it dropped.

The bus callbacks only ``offer``: a throttle check and an append, never a wait, so the bus
feels no back-pressure whatever the viewer does; the sink's own loop ``take``s and logs.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Generic, TypeVar

T = TypeVar("T")


class Throttle:
    """At most one message per ``period`` [s] of its stamps, per topic (0: all of them). A
    stamp that goes back (a restarted sender) lets the message through and starts over."""

    def __init__(self, periods: Mapping[str, float]) -> None:
        self._periods = dict(periods)
        self._last: dict[str, float] = {}
        self.throttled: dict[str, int] = {}  # per topic, messages let go

    def keep(self, topic: str, stamp: float) -> bool:
        period = self._periods.get(topic, 0.0)
        last = self._last.get(topic)
        # (a stamp a rounding error short of the period counts as a full period)
        if period > 0 and last is not None and last <= stamp < last + period * (1 - 1e-9):
            self.throttled[topic] = self.throttled.get(topic, 0) + 1
            return False
        self._last[topic] = stamp
        return True


@dataclass
class FlowCounts:
    offered: int = 0
    throttled: int = 0
    dropped: int = 0  # the queue was full: the oldest went
    taken: int = 0


class DropOldest(Generic[T]):
    """A bounded FIFO shared by the bus callbacks (``offer``) and one consumer (``take``)."""

    def __init__(self, capacity: int, throttle: Throttle) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self._q: deque[T] = deque()
        self._cap = capacity
        self._throttle = throttle
        self._lock = threading.Lock()
        self.counts = FlowCounts()

    def offer(self, topic: str, stamp: float, item: T) -> None:
        with self._lock:
            self.counts.offered += 1
            if not self._throttle.keep(topic, stamp):
                self.counts.throttled += 1
                return
            if len(self._q) >= self._cap:
                self._q.popleft()
                self.counts.dropped += 1
            self._q.append(item)

    def take(self, most: int) -> list[T]:
        """Up to ``most`` items, oldest first."""
        with self._lock:
            n = min(most, len(self._q))
            out = [self._q.popleft() for _ in range(n)]
            self.counts.taken += n
            return out

    def __len__(self) -> int:
        with self._lock:
            return len(self._q)
