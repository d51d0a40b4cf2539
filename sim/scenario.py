"""The scenario file: one navigation run, written down so that it can be replayed and shared.

```yaml
# Either a map file (any format `zennav plan` reads, relative to this file) ...
map: maps/office.yaml
# ... or an inline grid: rows of '.' free and '@' (or '#') blocked, row 0 at the top.
grid: |
  ....@....
  ....@....
resolution: 1.0            # [m/cell], inline grids only
origin: [0.0, 0.0]         # [m] ENU of the bottom-left corner, inline grids only
start: [1.5, 1.5]          # [m] ENU
start_yaw: 0.0             # [rad] CCW from east
goal: [8.5, 7.5]           # [m] ENU
unknown_obstacles:         # blocked cells the planners do not know: x, y (top-left cell), w, h
  - {x: 4, y: 2, width: 1, height: 2}
moving_obstacles:
  - {id: 0, radius: 0.3, waypoints: [[3.0, 5.0], [6.0, 5.0]], speed: 0.4, loop: false}
  - {id: 1, radius: 0.3, start: [2.0, 8.0], velocity: [0.3, 0.0]}   # bounces off the map edge
timeout: 60.0              # [s] of simulated time; omitted: see default_timeout()
route_length: 42.0         # [m] optional: the shortest robot-sized route on the true map
goal_tolerance: 0.3        # [m] the sim calls the goal reached this near it
dt: 0.1                    # [s] world step
scanner: {beams: 180, max_range: 6.0, noise_std: 0.0, seed: 0}
```

A scenario is the world alone. The robot that drives in it is the stack config's robot
profile, and the planners' settings are their own sections (common/stack.py): the same
scenario can be driven by another robot or another tuning without editing it.

Unknown keys are errors, as are values the dataclasses reject; every error is one line naming
the file and the key.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from common.config import ConfigError, build, load_yaml
from common.grid import OccupancyGrid
from common.kinematics import Response, RobotParams, RobotState
from common.maps import load_map, parse_ascii_grid, save_ros_map, to_ascii
from common.maps.errors import MapFormatError
from common.messages import MAX_SCAN_BEAMS
from sim.obstacles import (
    ConstantVelocityMotion,
    MovingObstacle,
    UnknownObstacle,
    WaypointMotion,
    map_bounds,
)
from sim.sensors import RangeScanner
from sim.world import World

MAX_DT = 1.0  # [s] longest step: beyond it a robot or a mover jumps across whole cells
MAX_BEAMS = MAX_SCAN_BEAMS  # [-] what one Scan message carries


def _finite(**values: float | tuple[float, ...] | None) -> None:
    """ValueError naming the first value that is not a finite number (None passes)."""
    for name, value in values.items():
        numbers = value if isinstance(value, tuple) else (value,)
        if any(v is not None and not math.isfinite(v) for v in numbers):
            raise ValueError(f"{name} must be finite, got {value}")


@dataclass(frozen=True)
class MovingSpec:
    """A moving obstacle as written in the file: waypoints + speed, or start + velocity."""

    id: int
    radius: float  # [m]
    waypoints: tuple[tuple[float, float], ...] = ()  # [m] ENU; with speed
    speed: float = 0.0  # [m/s] along the waypoints
    loop: bool = False  # waypoints: loop instead of going back and forth
    start: tuple[float, float] | None = None  # [m] ENU; with velocity
    velocity: tuple[float, float] = (0.0, 0.0)  # [m/s] ENU, bouncing off the map's edge

    def __post_init__(self) -> None:
        if bool(self.waypoints) == (self.start is not None):
            raise ValueError(f"moving obstacle {self.id}: give either waypoints or start")
        try:
            _finite(radius=self.radius, speed=self.speed, start=self.start, velocity=self.velocity)
            for point in self.waypoints:
                _finite(waypoint=point)
        except ValueError as exc:
            raise ValueError(f"moving obstacle {self.id}: {exc}") from None
        if self.radius < 0 or self.speed < 0:
            raise ValueError(f"moving obstacle {self.id}: radius and speed must be >= 0")


@dataclass(frozen=True)
class UnknownSpec:
    x: int  # [cell] column of the top-left cell
    y: int  # [cell] row of the top-left cell
    width: int = 1  # [cells]
    height: int = 1  # [cells]


@dataclass(frozen=True)
class ScannerSpec:
    """The simulated range scanner (sim.sensors.RangeScanner)."""

    beams: int = 180  # [-] over the full circle
    max_range: float = 6.0  # [m]
    noise_std: float = 0.0  # [m] Gaussian range noise on hits; 0 = exact
    seed: int = 0  # [-] seeds the noise

    def __post_init__(self) -> None:
        if not 1 <= self.beams <= MAX_BEAMS:
            raise ValueError(f"beams must be 1..{MAX_BEAMS}, got {self.beams}")
        if not (math.isfinite(self.max_range) and self.max_range > 0.0):
            raise ValueError(f"max_range must be > 0 m, got {self.max_range}")
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ValueError(f"noise_std must be >= 0 m, got {self.noise_std}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")


@dataclass(frozen=True)
class ScenarioFile:
    """The file's schema; see the module docstring."""

    start: tuple[float, float]  # [m]
    goal: tuple[float, float]  # [m]
    map: str | None = None
    grid: str | None = None
    resolution: float = 1.0  # [m/cell]
    origin: tuple[float, float] = (0.0, 0.0)  # [m]
    start_yaw: float = 0.0  # [rad]
    unknown_obstacles: tuple[UnknownSpec, ...] = ()
    moving_obstacles: tuple[MovingSpec, ...] = ()
    timeout: float | None = None  # [s]
    # [m] the shortest route a robot of the default radius fits along on the true map (known
    # and unknown obstacles), as the random generator computes it; None: not known
    route_length: float | None = None
    goal_tolerance: float = 0.3  # [m] the sim's verdict "reached"
    dt: float = 0.1  # [s]
    name: str = ""
    scanner: ScannerSpec = field(default_factory=ScannerSpec)

    def __post_init__(self) -> None:
        _finite(
            start=self.start,
            goal=self.goal,
            resolution=self.resolution,
            origin=self.origin,
            start_yaw=self.start_yaw,
            timeout=self.timeout,
            goal_tolerance=self.goal_tolerance,
            dt=self.dt,
        )
        if not (self.goal_tolerance > 0 and 0 < self.dt <= MAX_DT):
            raise ValueError(f"goal_tolerance must be > 0 and dt 0..{MAX_DT} s")
        if self.timeout is not None and self.timeout <= 0:
            raise ValueError(f"timeout must be > 0 s, got {self.timeout}")
        if self.route_length is not None and not (
            math.isfinite(self.route_length) and self.route_length >= 0
        ):
            raise ValueError(f"route_length must be >= 0 m, got {self.route_length!r}")


@dataclass(frozen=True)
class Scenario:
    """A scenario ready to run: the map loaded, obstacles built."""

    name: str
    grid: OccupancyGrid  # the known map
    start: tuple[float, float]  # [m] ENU
    start_yaw: float  # [rad]
    goal: tuple[float, float]  # [m] ENU
    unknown: tuple[UnknownObstacle, ...]
    moving: tuple[MovingObstacle, ...]
    spec: ScenarioFile  # as read (or as made), for writing back out

    def timeout(self, robot: RobotParams) -> float:
        """[s] sim: the file's, or default_timeout for ``robot``."""
        return self.spec.timeout if self.spec.timeout is not None else default_timeout(self, robot)


def build_world(sc: Scenario, robot: RobotParams, response: Response | None = None) -> World:
    """The kinematic world the scenario describes, at t = 0, with ``robot`` driving in it
    (answering its commands as ``response`` says; None: at once)."""
    spec = sc.spec
    return World(
        sc.grid,
        sc.unknown,
        sc.moving,
        robot=robot,
        start=RobotState(sc.start[0], sc.start[1], sc.start_yaw),
        dt=spec.dt,
        scanner=RangeScanner(
            spec.scanner.beams,
            spec.scanner.max_range,
            noise_std=spec.scanner.noise_std,
            seed=spec.scanner.seed,
        ),
        response=response,
    )


def default_timeout(sc: Scenario, robot: RobotParams) -> float:
    """[s] 30 s plus four times the time the route takes at full speed: the file's
    ``route_length`` when it gives one, else the straight line.

    Why the route: behind a door or an aisle that an unknown obstacle closes, the shortest way
    round can be twice the straight line or more (the indoor classes), and a budget from the
    straight line then fails a robot that drives it well."""
    d = math.dist(sc.start, sc.goal)
    if sc.spec.route_length is not None:
        d = max(d, sc.spec.route_length)
    return 30.0 + 4.0 * d / robot.max_speed


def _moving(spec: MovingSpec, grid: OccupancyGrid) -> MovingObstacle:
    if spec.waypoints:
        return MovingObstacle(
            spec.id, spec.radius, WaypointMotion(spec.waypoints, spec.speed, spec.loop)
        )
    assert spec.start is not None
    bounds = map_bounds(grid, spec.radius)
    return MovingObstacle(
        spec.id, spec.radius, ConstantVelocityMotion(spec.start, spec.velocity, bounds)
    )


def from_file_spec(spec: ScenarioFile, base: Path, where: str) -> Scenario:
    if (spec.map is None) == (spec.grid is None):
        raise ConfigError(f"{where}: give exactly one of 'map' and 'grid'")
    try:
        if spec.map is not None:
            grid = load_map(base / spec.map)
        else:
            assert spec.grid is not None
            grid = parse_ascii_grid(
                spec.grid, source=f"{where}:grid", resolution=spec.resolution, origin=spec.origin
            ).grid
    except MapFormatError:
        raise
    except ValueError as exc:  # the grid's own checks (GridError)
        raise ConfigError(f"{where}: {exc}") from None
    try:
        unknown = tuple(
            UnknownObstacle(u.x, u.y, u.width, u.height) for u in spec.unknown_obstacles
        )
        moving = tuple(_moving(m, grid) for m in spec.moving_obstacles)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    for i, u in enumerate(unknown):
        if u.x < 0 or u.y < 0 or u.x + u.width > grid.width or u.y + u.height > grid.height:
            raise ConfigError(
                f"{where}: unknown_obstacles[{i}] ({u.x}, {u.y}, {u.width} x {u.height}) "
                f"reaches off the {grid.width} x {grid.height} map"
            )
    for label, p in (("start", spec.start), ("goal", spec.goal)):
        if grid.is_blocked(*grid.world_to_cell(*p)):
            raise ConfigError(f"{where}: {label} {p} is in a blocked cell or off the map")
    name = spec.name or Path(where).stem
    return Scenario(name, grid, spec.start, spec.start_yaw, spec.goal, unknown, moving, spec)


MOVED = ("robot", "dwa", "controller", "keypoints")  # sections of the stack config since 0.2


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    p = Path(path)
    data = load_yaml(p)
    for key in MOVED:
        if key in data:
            raise ConfigError(
                f"{p}: {key!r} is not part of a scenario: the robot profile and the planners' "
                "settings are in the stack config (see common/stack.py)"
            )
    spec = build(ScenarioFile, data, where=str(p))
    return from_file_spec(spec, p.parent, str(p))


def save_known_map(sc: Scenario, yaml_path: str | os.PathLike[str]) -> Path:
    """The scenario's known map as a map file for map_server (which serves map files only):
    a ROS map_server YAML with its PGM beside it; returns the image's path."""
    return save_ros_map(sc.grid, yaml_path)


def _plain(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, str):  # StrEnum values too
        return str(value)
    return value


def to_yaml(sc: Scenario) -> str:
    """The scenario as a self-contained file (the grid inline), minimal: defaults left out."""
    spec = sc.spec
    doc: dict[str, Any] = {"name": sc.name}
    doc["grid"] = "\n".join(to_ascii(sc.grid.blocked)) + "\n"
    doc["resolution"] = sc.grid.resolution
    doc["origin"] = list(sc.grid.origin)
    doc["start"] = list(spec.start)
    doc["start_yaw"] = spec.start_yaw
    doc["goal"] = list(spec.goal)
    doc["unknown_obstacles"] = [asdict(u) for u in spec.unknown_obstacles]
    moving = []
    for m in spec.moving_obstacles:
        entry: dict[str, Any] = {"id": m.id, "radius": m.radius}
        if m.waypoints:
            entry.update(waypoints=_plain(m.waypoints), speed=m.speed, loop=m.loop)
        else:
            entry.update(start=_plain(m.start), velocity=_plain(m.velocity))
        moving.append(entry)
    doc["moving_obstacles"] = moving
    if spec.timeout is not None:
        doc["timeout"] = spec.timeout
    if spec.route_length is not None:
        doc["route_length"] = spec.route_length
    doc["goal_tolerance"] = spec.goal_tolerance
    doc["dt"] = spec.dt
    for key, default in (("scanner", ScannerSpec()),):
        ours, theirs = asdict(getattr(spec, key)), asdict(default)
        diff = {k: _plain(v) for k, v in ours.items() if v != theirs[k]}
        if diff:
            doc[key] = diff
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=100)


class _Dumper(yaml.SafeDumper):
    """Writes multi-line strings (the grid) as literal blocks, readable as a picture."""


def _str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    style = "|" if "\n" in value else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_Dumper.add_representer(str, _str)


def save_scenario(sc: Scenario, path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(to_yaml(sc))
    return p
