"""The stack's time base: what "now" means to a node, and so how old an input is.

``wall``: the node's own monotonic clock (on a vehicle; never compared with another host's).
``sim``: the world sim's clock, as its ``clock`` messages last said (every node, wherever it
runs, then judges ages in sim seconds, and a paused sim ages nothing). The lockstep runner
drives the same clock by the same messages.
"""

from __future__ import annotations

import threading
import time
from typing import Literal, Protocol, TypeAlias

TimeBase: TypeAlias = Literal["sim", "wall"]


class Clock(Protocol):
    def now(self) -> float:
        """[s] the current time on this clock."""
        ...


class WallClock:
    """The process's monotonic clock."""

    def now(self) -> float:
        return time.monotonic()


class SimClock:
    """Sim time as the newest ``clock`` message says; 0 before the first. It never runs
    backwards except when the sim restarts (a stamp far below the current one)."""

    RESTART = 1.0  # [s] a clock this far behind is a restarted sim, not a late message

    def __init__(self) -> None:
        self._t = 0.0
        self._lock = threading.Lock()

    def now(self) -> float:
        with self._lock:
            return self._t

    def advance(self, stamp: float) -> None:
        with self._lock:
            if stamp >= self._t or stamp < self._t - self.RESTART:
                self._t = stamp
