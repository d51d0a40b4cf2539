"""The launch-level stack config: which services run here, where every service listens, the
time base and the robot profile. Each service's own section is its own business.

```yaml
namespace: robot0          # the bus namespace zennav/<namespace>
time_base: sim             # sim: world_sim's clock; wall: each host's own clock (a vehicle)
services: [map_server, global_planner, keypoint_manager, local_planner, world_sim]  # run here
endpoints:                 # every service of the stack, here or on another host; "up" is
  up: tcp/127.0.0.1:7447   # the supervisor and the command-line tools. Omitted: loopback,
  map_server: tcp/127.0.0.1:7448   # free ports picked by `zennav up`
router: null               # instead of endpoints: a Zenoh router every process is a client of
zenoh_config: null         # a Zenoh JSON5 file (timeouts, ...), relative to here
security: {enabled: false} # the secure profile (common/security.py): TLS, auth, access control
goal: null                 # [m] ENU, what `zennav up` sends; null = the scenario's goal
timeout: 300.0             # [s] wall, `zennav up --until-goal` gives up after this
ready_timeout: 60.0        # [s] wall, for every service to report ready
hang_after: 3.0            # [s] wall, no heartbeat this long: the service is hung (up restarts it)
stuck_after: 10.0          # [s] wall, its loop in one piece of work this long: hung too
observer_hang_after: 30.0  # [s] wall, both for an observer (it runs on idle CPU only)
robot: {radius: 0.25, max_speed: 1.0}   # the robot profile every planner reads
vehicle: null              # a simulated vehicle `zennav up` runs too: {module: sim.X, args: [...]}
map_server: {map: maps/office.yaml}      # one section per service listed in `services`
```

A ``vehicle`` is not a service: it is not on the bus and has no section; it is what a bridge
talks to (configs/rover-emulator.yaml: the MAVLink rover emulator, `python -m
sim.rover_emulator ARGS`). `zennav up` starts it before the services, restarts it like one
if it dies, and stops it with them. A real vehicle (or a SITL started by hand) needs none.

Networking (one rule, for `zennav up` and for a service started by hand): every process
listens on its own endpoint and connects to every other one's, an explicit full mesh with
multicast scouting off, so no data depends on gossip or on one hub staying up. With
``router`` instead, every process is a client of that Zenoh router (`zennav router`, or
zenohd) and Zenoh's routing carries everything: the way for a fleet, whose robots would
otherwise need a mesh of every service of every robot, and for hosts that reach one another
only through a router (:func:`links`).

A key that is neither a launch key nor a service of ``services`` is an error, and so is a
listed service without its section: a rover config that forgets a section must not run on
defaults meant for the sim.
"""

from __future__ import annotations

import math
import os
import random
import re
import socket
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from common.clock import TimeBase
from common.config import ConfigError, build, load_yaml
from common.kinematics import RobotParams
from common.security import KeyFolder, SecurityConfig
from common.topics import TopicError, check_name

UP = "up"  # the endpoint name of the supervisor and the command-line tools
HOST = "127.0.0.1"
ENDPOINT_PATTERN = r"(tcp|udp|tls|quic)/\S+:\d{1,5}"


@dataclass(frozen=True)
class VehicleProcess:
    """A simulated vehicle `zennav up` runs beside the services: ``python -m MODULE ARGS``."""

    module: str  # [-] a module of the sim package, e.g. sim.rover_emulator
    args: tuple[str, ...] = ()  # [-] its command-line arguments

    def __post_init__(self) -> None:
        if re.fullmatch(r"sim(\.[A-Za-z_][A-Za-z0-9_]*)+", self.module) is None:
            raise ValueError(
                f"module must be a module of the sim package (a simulated vehicle), "
                f"got {self.module!r}"
            )


@dataclass(frozen=True)
class StackConfig:
    """These defaults are the only defaults; services, time_base and robot are required."""

    services: tuple[str, ...]  # [-] run on this host, each as `python -m services.<name>`
    time_base: TimeBase  # [-] sim: world_sim's clock; wall: each host's monotonic clock
    robot: RobotParams  # the robot profile every planner (and the sim's robot) uses
    namespace: str = "robot0"  # [-] bus namespace zennav/<namespace>
    endpoints: dict[str, str] = field(default_factory=dict)  # [-] name: endpoint; {} = local
    router: str | None = None  # [-] a Zenoh router's endpoint: all are its clients; None: mesh
    zenoh_config: str | None = None  # [-] Zenoh JSON5 file, relative to the config file
    security: SecurityConfig = field(default_factory=SecurityConfig)  # the secure profile
    goal: tuple[float, float] | None = None  # [m] ENU; None = the scenario's goal
    timeout: float = 300.0  # [s] wall, --until-goal gives up after this
    ready_timeout: float = 60.0  # [s] wall, for all services to report ready
    # A service's heartbeat comes once a second from its own loop; none for this long and it is
    # hung (stopped, or stuck in its work): `zennav status` says so and `zennav up` restarts it.
    hang_after: float = 3.0  # [s] wall
    # Its loop in one piece of work this long (its heartbeat says how long): hung too. Longer,
    # since a loaded machine stretches honest work (a first compile, a big map) in wall time.
    stuck_after: float = 10.0  # [s] wall
    # Both for an observer (a recorder, a viewer): it runs on idle CPU only, so under load it may
    # be starved that long without being hung; and it never gates the robot.
    observer_hang_after: float = 30.0  # [s] wall
    vehicle: VehicleProcess | None = None  # [-] a simulated vehicle up runs; None: none

    def __post_init__(self) -> None:
        try:
            check_name("namespace", self.namespace)
            for s in (*self.services, *self.endpoints):
                check_name("service", s)
        except TopicError as exc:
            raise ValueError(str(exc)) from None
        if not self.services:
            raise ValueError("services must list at least one service")
        if len(set(self.services)) != len(self.services):
            raise ValueError(f"services must be distinct, got {list(self.services)}")
        if UP in self.services:
            raise ValueError(f"{UP!r} names the supervisor's endpoint, not a service")
        for name, ep in self.endpoints.items():
            if re.fullmatch(ENDPOINT_PATTERN, ep) is None:
                raise ValueError(
                    f"endpoints.{name}: {ep!r} is not a Zenoh endpoint like tcp/HOST:PORT"
                )
        if self.router is not None:
            if re.fullmatch(ENDPOINT_PATTERN, self.router) is None:
                raise ValueError(
                    f"router: {self.router!r} is not a Zenoh endpoint like tcp/HOST:PORT"
                )
            if self.endpoints:
                raise ValueError("router and endpoints are two ways to connect: give one")
            if self.security.enabled:
                raise ValueError("router: the secure profile runs on the mesh of endpoints only")
        if self.endpoints:
            missing = [s for s in self.services if s not in self.endpoints]
            if missing:
                raise ValueError(f"endpoints: no endpoint for {missing[0]!r}")
        if not (0 < self.timeout < math.inf and 0 < self.ready_timeout < math.inf):
            raise ValueError(
                f"timeout and ready_timeout must be finite and > 0 s, got {self.timeout} "
                f"and {self.ready_timeout}"
            )
        if self.goal is not None and not all(math.isfinite(v) for v in self.goal):
            raise ValueError(f"goal must be finite, got {list(self.goal)}")
        for key in ("hang_after", "stuck_after", "observer_hang_after"):
            if not 2.0 <= getattr(self, key) < math.inf:  # one late heartbeat is no hang
                raise ValueError(f"{key} must be finite and >= 2 s, got {getattr(self, key)!r}")
        if self.security.enabled:
            self._check_secure()

    def _check_secure(self) -> None:
        if self.zenoh_config is not None:
            raise ValueError("security generates the Zenoh config: drop zenoh_config")
        for name, ep in self.endpoints.items():
            if not ep.startswith("tls/"):
                raise ValueError(f"endpoints.{name}: {ep!r}: the secure profile needs tls/")
        taken = {UP, *self.stack_services}
        clash = [c for c in self.security.clients if c in taken]
        if clash:
            raise ValueError(f"security.clients: {clash[0]!r} names a service or the supervisor")

    @property
    def stack_services(self) -> tuple[str, ...]:
        """Every service of the stack: those run here, then the remote ones in endpoints."""
        remote = tuple(n for n in self.endpoints if n != UP and n not in self.services)
        return (*self.services, *remote)


@dataclass(frozen=True)
class LoadedStack:
    """A StackConfig, the raw section of each service it runs, and the file it came from."""

    config: StackConfig
    sections: Mapping[str, Mapping[str, Any]]
    path: Path

    def resolve(self, relative: str) -> Path:
        """A path written in the config file, relative to the file's folder."""
        p = Path(relative)
        return p if p.is_absolute() else self.path.parent / p

    def where(self, service: str) -> str:
        """The prefix of a config error in ``service``'s section."""
        return f"{self.path}: {service}"

    @property
    def zenoh_config_path(self) -> Path | None:
        z = self.config.zenoh_config
        return None if z is None else self.resolve(z)

    @property
    def keys(self) -> KeyFolder:
        """The secure profile's folder of keys, certificates and generated Zenoh configs."""
        return KeyFolder(self.resolve(self.config.security.dir))

    def zenoh_config_for(self, name: str) -> Path | None:
        """The Zenoh config file ``name`` (a service, ``up`` or a client) opens its session
        with: its generated one under the secure profile, else ``zenoh_config``."""
        if self.config.security.enabled:
            return self.keys.zenoh_config(name)
        return self.zenoh_config_path


def parse_stack(data: Mapping[str, Any], path: Path) -> LoadedStack:
    """The launch keys into a StackConfig, the services' sections kept raw; one-line errors."""
    where = str(path)
    listed = data.get("services")
    services = [s for s in listed if isinstance(s, str)] if isinstance(listed, list | tuple) else []
    launch = {k: v for k, v in data.items() if k not in services}
    sections: dict[str, Mapping[str, Any]] = {}
    for name in services:
        if name not in data:
            raise ConfigError(
                f"{where}: services lists {name!r} but the file has no {name}: section"
            )
        section = data[name] if data[name] is not None else {}
        if not isinstance(section, Mapping):
            raise ConfigError(f"{where}: {name}: expected a mapping, got {type(section).__name__}")
        sections[name] = section
    try:
        cfg = build(StackConfig, launch, where=where)
    except ConfigError as exc:
        text = str(exc)
        if "unknown key" in text:
            text += "; a service's section needs the service in `services`"
        raise ConfigError(text) from None
    return LoadedStack(cfg, sections, path.resolve())


def load_stack(path: str | os.PathLike[str]) -> LoadedStack:
    """The stack config in ``path``; ConfigError in one line naming the file and the key."""
    p = Path(path)
    return parse_stack(load_yaml(p), p)


def endpoint(port: int, host: str = HOST, scheme: str = "tcp") -> str:
    return f"{scheme}/{host}:{port}"


def _ephemeral_range() -> tuple[int, int]:
    """The kernel's range of ports for outgoing connections (Linux; a common default else)."""
    try:
        lo, hi = Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()
        return int(lo), int(hi)
    except (OSError, ValueError):
        return 32768, 60999


def free_port_base(count: int, attempts: int = 200) -> int:
    """A port p with p..p+count-1 all free on loopback now (a best effort: nothing holds them).

    The ports come from below the kernel's ephemeral range: a peer that connects to a port in
    that range before its listener is up can be given that very port as its own source port
    (a TCP self-connection on loopback), and the listener then cannot bind it.
    """
    lo, hi = _ephemeral_range()
    top = lo - count if lo - count > 10000 else 65535 - count
    bottom = 10000 if top < lo else hi + 1
    rng = random.Random()
    for _ in range(attempts):
        base = rng.randrange(bottom, top)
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


def local_endpoints(services: tuple[str, ...], scheme: str = "tcp") -> dict[str, str]:
    """Loopback endpoints on free ports for ``up`` and each service (what `zennav up` picks
    when the config gives none); ``scheme`` tls for the secure profile."""
    base = free_port_base(len(services) + 1)
    ends = {UP: endpoint(base, scheme=scheme)}
    return ends | {n: endpoint(base + 1 + i, scheme=scheme) for i, n in enumerate(services)}


@dataclass(frozen=True)
class Links:
    """How one process joins the bus: its Zenoh mode and endpoints."""

    mode: str  # [-] peer (the mesh) or client (of a router)
    listen: list[str]
    connect: list[str]


def links(endpoints: Mapping[str, str], router: str | None, name: str) -> Links:
    """``name``'s links: a client of ``router`` when there is one, else its place in the mesh."""
    if router is not None:
        return Links("client", [], [router])
    return Links("peer", *mesh(endpoints, name))


def mesh(endpoints: Mapping[str, str], name: str) -> tuple[list[str], list[str]]:
    """(listen, connect) of ``name`` in the full mesh: its own endpoint, and all the others."""
    own = endpoints.get(name)
    listen = [own] if own is not None else []
    connect = [ep for n, ep in endpoints.items() if n != name]
    return listen, connect
