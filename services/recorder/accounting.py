"""Per-key message accounting from the publishers' sequence numbers, pure.

Every publisher numbers its messages 1, 2, 3, ... per key (common.messages.Header), so a
recorder can tell what it never received: a jump in the sequence is a gap. A sequence that
goes back is a restarted publisher: counting starts over, the restart is counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class KeyStats:
    """What arrived on one key."""

    count: int = 0  # messages received
    missing: int = 0  # sequence numbers skipped (lost or dropped before us)
    restarts: int = 0  # times the sequence went back (a publisher started over)
    first_seq: int | None = None
    last_seq: int | None = None
    gaps: list[tuple[int, int]] = field(default_factory=list)  # (first, last) missing, inclusive

    def add(self, seq: int) -> None:
        if self.last_seq is not None and seq <= self.last_seq:
            self.restarts += 1
        elif self.last_seq is not None and seq > self.last_seq + 1:
            self.missing += seq - self.last_seq - 1
            self.gaps.append((self.last_seq + 1, seq - 1))
        if self.first_seq is None:
            self.first_seq = seq
        self.last_seq = seq
        self.count += 1

    def summary(self, max_gaps: int = 20) -> dict[str, str]:
        """Flat strings, as MCAP metadata holds them."""
        shown = ",".join(f"{a}-{b}" if a != b else str(a) for a, b in self.gaps[:max_gaps])
        more = f",+{len(self.gaps) - max_gaps} more" if len(self.gaps) > max_gaps else ""
        return {
            "count": str(self.count),
            "missing": str(self.missing),
            "restarts": str(self.restarts),
            "first_seq": "" if self.first_seq is None else str(self.first_seq),
            "last_seq": "" if self.last_seq is None else str(self.last_seq),
            "gaps": shown + more,
        }
