"""The stack's configuration: which services `zennav up` starts, on which ports, over which
scenario, and each service's own section.

```yaml
robot: robot0                 # the bus namespace zennav/<robot>
scenario: ../zennav/scenarios/paper_fusion.yaml   # relative to this file
services: [map_server, global_planner, keypoint_manager, local_planner, world_sim]
speedup: 1.0                  # world_sim: sim seconds per wall second
ports_base: 0                 # 0: pick free loopback ports; else up = base, service i = base+1+i
timeout: 300.0                # [s] wall, `zennav up --until-goal` gives up after this
ready_timeout: 60.0           # [s] wall, for every service to report ready
goal: null                    # [m] ENU; null = the scenario's goal
world_sim: {stale_after: 0.5}
```

Networking (one rule, used by `zennav up` and by the services): Zenoh peers on loopback,
multicast scouting off, an explicit full mesh. `zennav up` listens on ``tcp/127.0.0.1:base``,
the i-th service of ``services`` on ``base+1+i``; every process connects to every other's
listen endpoint, so no data depends on gossip or on one hub staying up.
"""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass, field
from pathlib import Path

from common.config import ConfigError, build, load_yaml
from common.topics import TopicError, check_name
from services.global_planner.node import GlobalPlannerConfig
from services.keypoint_manager.node import KeypointManagerConfig
from services.local_planner.node import LocalPlannerConfig
from services.map_server.node import MapServerConfig
from services.world_sim.node import WorldSimConfig

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "stack.yaml"
DEFAULT_SERVICES = (
    "map_server",
    "global_planner",
    "keypoint_manager",
    "local_planner",
    "world_sim",
)
HOST = "127.0.0.1"


@dataclass(frozen=True)
class StackConfig:
    """These defaults are the only defaults."""

    robot: str = "robot0"  # bus namespace zennav/<robot>
    scenario: str = "../zennav/scenarios/paper_fusion.yaml"  # relative to the config file
    services: tuple[str, ...] = DEFAULT_SERVICES  # each runs as `python -m services.<name>`
    speedup: float = 1.0  # [-] sim seconds per wall second
    ports_base: int = 0  # 0 = free ports picked at start; else up = base, service i = base+1+i
    timeout: float = 300.0  # [s] wall, --until-goal gives up after this
    ready_timeout: float = 60.0  # [s] wall, for all services to report ready
    goal: tuple[float, float] | None = None  # [m] ENU; None = the scenario's goal
    world_sim: WorldSimConfig = field(default_factory=WorldSimConfig)
    map_server: MapServerConfig = field(default_factory=MapServerConfig)
    global_planner: GlobalPlannerConfig = field(default_factory=GlobalPlannerConfig)
    keypoint_manager: KeypointManagerConfig = field(default_factory=KeypointManagerConfig)
    local_planner: LocalPlannerConfig = field(default_factory=LocalPlannerConfig)

    def __post_init__(self) -> None:
        try:
            check_name("robot", self.robot)
            for s in self.services:
                check_name("service", s)
        except TopicError as exc:
            raise ValueError(str(exc)) from None
        if not self.services:
            raise ValueError("services must list at least one service")
        if len(set(self.services)) != len(self.services):
            raise ValueError(f"services must be distinct, got {list(self.services)}")
        if not self.speedup > 0:
            raise ValueError(f"speedup must be > 0, got {self.speedup}")
        if not (self.ports_base == 0 or 1024 <= self.ports_base <= 65535 - len(self.services)):
            raise ValueError(f"ports_base must be 0 or 1024..65535-services, got {self.ports_base}")
        if not (self.timeout > 0 and self.ready_timeout > 0):
            raise ValueError("timeout and ready_timeout must be > 0 s")


@dataclass(frozen=True)
class LoadedConfig:
    """A StackConfig with the file it came from (relative paths resolve against its folder)."""

    config: StackConfig
    path: Path | None

    @property
    def scenario_path(self) -> Path:
        p = Path(self.config.scenario)
        if p.is_absolute() or self.path is None:
            return p
        return self.path.parent / p


def load_stack_config(path: str | os.PathLike[str] | None = None) -> LoadedConfig:
    """The config in ``path`` (default: configs/stack.yaml); ConfigError in one line."""
    p = Path(path) if path is not None else DEFAULT_CONFIG
    cfg = build(StackConfig, load_yaml(p), where=str(p))
    return LoadedConfig(cfg, p.resolve())


def endpoint(port: int) -> str:
    return f"tcp/{HOST}:{port}"


def free_port_base(count: int, attempts: int = 50) -> int:
    """A port p with p..p+count-1 all free on loopback now (a best effort: nothing holds them)."""
    for _ in range(attempts):
        with socket.socket() as s:
            s.bind((HOST, 0))
            base = int(s.getsockname()[1])
        if base + count > 65535:
            continue
        ok = True
        for port in range(base, base + count):
            with socket.socket() as s:
                try:
                    s.bind((HOST, port))
                except OSError:
                    ok = False
                    break
        if ok:
            return base
    raise ConfigError(f"no {count} consecutive free loopback ports found")


def mesh(base: int, services: tuple[str, ...]) -> dict[str, tuple[list[str], list[str]]]:
    """(listen, connect) endpoints of ``"up"`` and of each service: the explicit full mesh."""
    ports = {"up": base} | {name: base + 1 + i for i, name in enumerate(services)}
    return {
        name: ([endpoint(port)], [endpoint(p) for n, p in ports.items() if n != name])
        for name, port in ports.items()
    }
