"""recorder's config section."""

from __future__ import annotations

from dataclasses import dataclass

from common.config import require_positive
from common.cpu import CpuPolicy, CpuShare, check_cpu_share


@dataclass(frozen=True)
class RecorderConfig:
    """These defaults are the only defaults. ``out`` is relative to the working directory (a
    run's output, not an input beside the config); ``{time}`` in it is the UTC start time
    (20261215T041000Z). `zennav up --out DIR` records into DIR/recording.mcap instead."""

    keys: str | None = None  # [-] Zenoh key expression to record; None = every key of the robot
    out: str = "recordings/zennav-{time}.mcap"  # [-] the file, relative to the working dir
    queue: int = 200_000  # [messages] between the Zenoh callbacks and the writer thread
    flush_period: float = 1.0  # [s] wall, the open chunk is written at least this often
    batch_period: float = 0.05  # [s] wall, the writer takes what is queued this often
    chunk_size: int = 64 * 1024  # [bytes] zstd chunks close at this size too
    split_size: int = 0  # [bytes] a new file when one reaches this; 0 = never
    split_duration: float = 0.0  # [s] wall, a new file after this; 0 = never
    views: bool = True  # [-] Foxglove view channels (view/map, view/scan, ...) beside the data
    cpu_policy: CpuPolicy = "idle"  # [-] normal | nice | idle (SCHED_IDLE): common/cpu.py
    nice: int = 10  # [-] under nice: every thread's niceness + this; nice, idle: its session's

    def __post_init__(self) -> None:
        require_positive(self, "queue", "flush_period", "batch_period", "chunk_size")
        if self.batch_period > self.flush_period:
            raise ValueError("batch_period must be <= flush_period (the flush waits for it)")
        check_cpu_share(self.cpu_policy, self.nice)
        if self.split_size < 0 or self.split_duration < 0:
            raise ValueError("split_size and split_duration must be >= 0 (0 = never)")
        if not self.out.endswith(".mcap"):
            raise ValueError(f"out must name an .mcap file, got {self.out!r}")

    def cpu(self) -> CpuShare:
        """The process's CPU share: the recording waits, the robot does not."""
        return CpuShare(self.cpu_policy, self.nice)
