"""Progress for long work, on stderr so that stdout stays clean for --json."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """A one-line bar on a terminal, a line every ~10% (and at the end) elsewhere."""

    def __init__(
        self, label: str, total: int, *, enabled: bool = True, stream: TextIO | None = None
    ):
        self.label = label
        self.total = max(total, 1)
        self.count = 0
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty()
        self.t0 = time.monotonic()
        self._last_tenth = -1

    def step(self, note: str = "") -> None:
        self.count += 1
        if not self.enabled:
            return
        frac = self.count / self.total
        elapsed = time.monotonic() - self.t0
        if self.tty:
            filled = int(30 * frac)
            bar = "#" * filled + "-" * (30 - filled)
            msg = f"\r{self.label} [{bar}] {self.count}/{self.total} {elapsed:5.1f}s {note}"
            self.stream.write(msg[:120].ljust(80))
            self.stream.flush()
            return
        tenth = int(10 * frac)
        if tenth != self._last_tenth or note:
            self._last_tenth = tenth
            extra = f" {note}" if note else ""
            self.stream.write(f"{self.label}: {self.count}/{self.total} ({elapsed:.1f}s){extra}\n")
            self.stream.flush()

    def done(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()
