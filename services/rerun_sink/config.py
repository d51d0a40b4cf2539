"""rerun_sink's config section."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from common.config import require_positive
from common.cpu import CpuPolicy, CpuShare, check_cpu_share


@dataclass(frozen=True)
class ThrottleConfig:
    """Per topic, at most one message per period of its stamps reaches the viewer (0: all)."""

    pose: float = 0.05  # [s] the robot's disc and heading
    scan: float = 0.1  # [s] the scan's hits
    obstacles: float = 0.1  # [s] the movers and their trails
    cmd_vel: float = 0.05  # [s] the v, w and loop-latency plots
    sim_outcome: float = 0.1  # [s] the distance-to-goal plot
    keypoint: float = 0.1  # [s] the key point ahead
    map: float = 0.5  # [s] the occupancy grid
    candidates: float = 0.0  # [s] DWA rollouts (the planner sends them every 0.5 s already)

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0 s, got {value!r}")


@dataclass(frozen=True)
class RerunSinkConfig:
    """These defaults are the only defaults."""

    sink: Literal["rrd", "serve", "spawn"] = "rrd"  # [-] an .rrd file, a served or spawned viewer
    rrd: str = "out/rerun_sink.rrd"  # [-] the .rrd file (sink rrd), relative to the working folder
    grpc_port: int = 9876  # [-] the served (or spawned) viewer's gRPC port
    bind: str = "127.0.0.1"  # [-] the served viewer's address (0.0.0.0: other machines too)
    memory_limit: str = "256MB"  # [-] most a served viewer's buffer holds (the oldest goes)
    cpu_policy: CpuPolicy = "idle"  # [-] normal | nice | idle (SCHED_IDLE): common/cpu.py
    nice: int = 10  # [-] under nice: every thread's niceness + this; nice, idle: its session's
    queue: int = 2000  # [messages] waiting to be logged at most; beyond, the oldest is dropped
    batch: int = 500  # [messages] logged per 0.1 s tick at most (the heartbeat keeps going)
    trail: int = 50  # [points] of each mover's trail
    max_trails: int = 32  # [-] movers whose trails are kept at once
    throttle: ThrottleConfig = field(default_factory=ThrottleConfig)

    def __post_init__(self) -> None:
        require_positive(self, "queue", "batch", "trail", "max_trails")
        check_cpu_share(self.cpu_policy, self.nice)
        if not 0 < self.grpc_port < 65536:
            raise ValueError(f"grpc_port must be 1..65535, got {self.grpc_port}")

    def cpu(self) -> CpuShare:
        """The process's CPU share: a viewer waits, the robot does not."""
        return CpuShare(self.cpu_policy, self.nice)
