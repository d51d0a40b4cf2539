"""`zennav up`: the services of a stack config that run on this host, one process each, over
Zenoh, supervised.

Before anything starts it validates the stack config (common/stack.py): every service listed
in ``services`` must be one of zennav/registry.py, its section must build into that service's
config class, pass its spec's check and the files it names must load (the spec's ``files``);
the goal comes from ``goal:``, else from the scenario of world_sim's section. A bad config
stops it with one line naming the file and the key, exit 2, with nothing started.
``--check`` stops there: it prints ``ok: FILE`` and exits 0.

Networking: with no ``endpoints`` in the config, it picks free loopback ports for itself and
every service (``local_endpoints``) and passes each child its ``--listen``/``--connect`` of the
full mesh. With ``endpoints``, the children read theirs from the config file (it passes
nothing), and ``up`` listens on the ``up`` endpoint if there is one (else it only connects).

A ``vehicle`` (common/stack.py: a simulated vehicle such as the MAVLink rover emulator) is
started first as ``python -m MODULE ARGS`` and supervised like a service, but it is not one:
nothing waits for it on the bus.

It starts every service of ``services`` as ``python -m services.<name> --config FILE``, each
with a ``--peer`` for every service whose outputs it consumes (zennav/registry.py's
``producers``: its readiness waits for those only), waits until every service of the stack
(``stack_services``: these and the remote ones of ``endpoints``) but the observers holds its
liveliness token and reports ``ready`` (an observer, a recorder or a viewer, never gates the
robot), then sends the goal with a random 31-bit id and follows that goal's GoalStatus
(keypoint_manager holds the goal). A service that dies is restarted with a doubling backoff;
one whose heartbeat is over ``hang_after`` late, or that says its loop has been in one piece
of work over ``stuck_after`` (both ``observer_hang_after`` for an observer, which runs on idle
CPU only), is hung: it is killed and restarted the same way. A restarted service counts as
back when its own status says ready, with its new pid. world_sim gets a checkpoint file of
the run's own (in --out, else a scratch folder), so a restarted world resumes the run. The
goal is sent again only when the service holding goals does not have it: a keypoint_manager
that restarted (the goal then gets a new id) or never heard the goal, and whose served
``goal_status`` is not ours (zennav/goal_client.py). Progress goes to stderr once a second;
Ctrl-C (or SIGTERM) stops every child.

With --until-goal it ends: exit 0 when the goal status is ``succeeded`` (or world_sim reports
``reached``), 1 when it is ``aborted`` (the reason is printed), on a sim collision or timeout,
or after --timeout wall seconds. --json prints one line {"reached", "collisions", "time_s",
"goal": {"id", "state", "reason"}, "services": {name: {"pid", "restarts", "hangs", "state"}},
"cross_track", "vehicle", "recording", "rerun"} at the end ("cross_track": the robot's
largest, 95th percentile and mean distance from the planned path, {"max_m", "p95_m",
"mean_m"}, null before a pose on a path; "vehicle", with a mavlink_bridge: its start-up in
seconds since up started, {"heard_s", "driving_s", "first_motion_s"}, else null;
"recording": the recorder's first file when it runs here, else null; "rerun": the
rerun_sink's .rrd, or its viewer's address; null without one). The
recorder writes into ``--out``'s ``recording.mcap`` (else its section's ``out``); `up` says
where at the start and the end. While it runs, its endpoints are in a runtime file
(zennav/status_cmd.py), where `zennav status` and `zennav goal` find the mesh.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import json
import logging
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, TypeVar

from common.bus import BusError, ZenohBus, zenoh_config
from common.config import ConfigError
from common.maps import load_map
from common.maps.errors import MapFormatError
from common.messages import (
    GoalStatus,
    KeyPoint,
    PathMsg,
    PoseStamped,
    SimOutcome,
    SimState,
    TrackedObstacles,
    VehicleStatus,
)
from common.node import ServiceSpec, service_config
from common.stack import UP, LoadedStack, links, load_stack, local_endpoints, mesh
from common.topics import Topics
from services.recorder.mcap_file import fresh_out, split_name
from services.recorder.node import out_path
from services.rerun_sink.config import RerunSinkConfig
from sim.scenario import Scenario, load_scenario
from zennav.drive_figure import DriveTrace, draw_drive
from zennav.errors import CliError
from zennav.goal_client import GOAL_HOLDER, GoalClient, Heard, Resent, listen
from zennav.registry import (
    BY_NAME,
    RECORDER,
    RERUN_SINK,
    SPECS,
    WORLD_SIM,
    deadline,
    of_the_robot,
    producers,
)
from zennav.status_cmd import remove_runtime, write_runtime

T = TypeVar("T")
C = TypeVar("C")

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "stack.yaml"

RRD_NAME = "rerun.rrd"  # in --out
CHECKPOINT = "world_sim.checkpoint.json"  # in --out (else in a folder of the run's own)

BACKOFF_FIRST = 0.5  # [s] before the first restart of a service
BACKOFF_MAX = 10.0  # [s]
STABLE_AFTER = 30.0  # [s] up this long: the backoff starts over
STOP_GRACE = 5.0  # [s] for the children to exit on SIGTERM before they are killed
GOAL_ACK = 3.0  # [s] wall, no status of our goal this long: ask the holder whether it has it
PROGRESS = 1.0  # [s] wall, between progress lines
FLEET_GO = "go"  # in a fleet's --fleet-sync folder: every member is ready, send the goals


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "up",
        help="run this host's services of a stack config, one process each",
        description=(
            "Validate the stack config, start the services it runs on this host, wait for "
            "every service of the stack to be ready, send the goal, supervise."
        ),
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help=f"stack YAML (default: {DEFAULT_CONFIG.parent.name}/{DEFAULT_CONFIG.name})",
    )
    p.add_argument(
        "--headless",
        action="store_true",
        help="no viewer: the rerun_sink writes an .rrd (into --out); without it, a viewer is "
        "spawned where a display exists",
    )
    p.add_argument(
        "--until-goal", action="store_true", help="exit when the goal succeeded or failed"
    )
    p.add_argument(
        "--timeout", type=float, default=None, help="[s] wall, in all (default: the config's)"
    )
    p.add_argument(
        "--ready-timeout",
        type=float,
        default=None,
        help="[s] wall, for every service to be ready (default: the config's ready_timeout)",
    )
    p.add_argument("--out", type=Path, default=None, help="folder for logs and summary.json")
    p.add_argument("--check", action="store_true", help="validate the config only, start nothing")
    p.add_argument("--json", action="store_true", help="one JSON line on stdout at the end")
    p.add_argument(
        "--namespace", default=None, help="the robot's namespace (default: the config's)"
    )
    p.add_argument(
        "--router",
        default=None,
        metavar="ENDPOINT",
        help="every process joins the bus as a client of this Zenoh router (zennav router), "
        "instead of the config's endpoints",
    )
    p.add_argument(
        "--goal",
        nargs=2,
        type=float,
        default=None,
        metavar=("X", "Y"),
        help="[m] ENU, the goal to send (default: the config's, else the scenario's)",
    )
    p.add_argument(
        "--robots",
        type=int,
        default=None,
        metavar="N",
        help="a fleet: N robots, each its own stack and namespace, in one shared world "
        "through a Zenoh router (zennav/fleet.py)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="with --robots: the seed of the robots' places"
    )
    p.add_argument(
        "--start",
        nargs=3,
        type=float,
        default=None,
        metavar=("X", "Y", "YAW"),
        help="[m, m, rad] ENU, where world_sim starts this robot (a fleet's member; default: "
        "the scenario's start)",
    )
    p.add_argument(
        "--fleet",
        action="append",
        default=[],
        metavar="ROBOT",
        help="another robot's namespace in the same world: world_sim makes it an obstacle "
        "where its world says it is (repeat for each; a fleet over several machines)",
    )
    # A member of `up --robots` (zennav/fleet.py passes these): no observers, a shared start.
    p.add_argument("--no-observers", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--fleet-sync", type=Path, default=None, help=argparse.SUPPRESS)
    p.set_defaults(func=run_cmd)


# --- validation ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plan:
    """A validated stack: the config, each local service's built section, the goal."""

    loaded: LoadedStack
    sections: dict[str, Any]  # name -> its config dataclass
    scenario: Scenario | None  # world_sim's, when it runs here
    goal: tuple[float, float] | None  # [m] ENU

    def section(self, spec: ServiceSpec[C]) -> C | None:
        """The built section of the service of ``spec``, None when it does not run here."""
        section = self.sections.get(spec.name)
        return section if isinstance(section, spec.config) else None


def validate(loaded: LoadedStack) -> Plan:
    """Every local service exists and its section builds; ConfigError naming file and key."""
    where = str(loaded.path)
    cfg = loaded.config
    sections: dict[str, Any] = {}
    for name in cfg.services:
        spec = BY_NAME.get(name)
        if spec is None:
            known = ", ".join(BY_NAME)
            raise ConfigError(f"{where}: services: unknown service {name!r} (known: {known})")
        sections[name] = service_config(loaded, name, spec.config)
    if cfg.vehicle is not None:
        try:
            found = importlib.util.find_spec(cfg.vehicle.module) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            raise ConfigError(f"{where}: vehicle.module: no module {cfg.vehicle.module!r}")
    z = loaded.zenoh_config_path
    if z is not None:  # read as the sessions will read it, before any is opened
        try:
            zenoh_config([], [], config_file=z)
        except BusError as exc:
            raise ConfigError(f"{where}: zenoh_config: {exc}") from None
    scenario: Scenario | None = None
    for name, section in sections.items():  # the checks of each spec, the files it names
        spec = BY_NAME[name]
        if spec.check is not None:
            spec.check(section, cfg.time_base, f"{where}: {name}")
        for f in spec.files:
            relative = getattr(section, f.key)
            if relative is None:
                continue
            key = f"{name}.{f.key}"
            if f.kind == "map":
                _load(loaded, key, relative, load_map)
                continue
            named = _load(loaded, key, relative, load_scenario)
            if f.goal:
                scenario = named
    goal = cfg.goal if cfg.goal is not None else scenario.goal if scenario is not None else None
    if goal is not None and scenario is not None:
        grid = scenario.grid
        if grid.is_blocked(*grid.world_to_cell(*goal)):
            raise ConfigError(f"{where}: goal: {goal} is in a blocked cell or off the map")
    return Plan(loaded, sections, scenario, goal)


def with_flags(loaded: LoadedStack, args: argparse.Namespace) -> LoadedStack:
    """The stack config as up's flags change it: the namespace, a router instead of the
    endpoints, the goal, and a fleet's member without the observers."""
    cfg = loaded.config
    changes: dict[str, Any] = {}
    if args.namespace is not None:
        changes["namespace"] = args.namespace
    if args.router is not None:
        changes.update(router=args.router, endpoints={})
    if args.goal is not None:
        changes["goal"] = tuple(args.goal)
    if args.ready_timeout is not None:
        changes["ready_timeout"] = args.ready_timeout
    if args.no_observers:
        changes["services"] = tuple(n for n in cfg.services if of_the_robot(n))
    if not changes:
        return loaded
    try:
        cfg = dataclasses.replace(cfg, **changes)
    except ValueError as exc:
        raise CliError(f"{loaded.path}: with the command line's flags: {exc}") from None
    sections = {n: v for n, v in loaded.sections.items() if n in cfg.services}
    return dataclasses.replace(loaded, config=cfg, sections=sections)


def _load(loaded: LoadedStack, key: str, relative: str, loader: Callable[[Path], T]) -> T:
    """A file a section names, loaded; its error in one line naming the config and the key."""
    path = loaded.resolve(relative)
    if not path.exists():  # the rule is the config file's folder, not the working directory
        raise ConfigError(
            f"{loaded.path}: {key}: {relative!r} is {path}, which does not exist (paths in a "
            f"config are relative to the config file's folder, {loaded.path.parent})"
        )
    try:
        return loader(path)
    except (ConfigError, MapFormatError) as exc:
        raise ConfigError(f"{loaded.path}: {key}: {exc}") from None


@dataclass(frozen=True)
class Recording:
    """Where the recorder of a run writes: the path it is given, and its first file."""

    requested: Path
    first: Path


def recording_path(plan: Plan, out: Path | None) -> Recording | None:
    """The recorder's file when it runs here: ``OUT/recording.mcap`` with --out, else its
    section's ``out`` (absolute, never an existing recording's name); None without it."""
    section = plan.section(RECORDER)
    if section is None:
        return None
    wanted = out / "recording.mcap" if out is not None else out_path(section.out)
    path = fresh_out(wanted.absolute())
    split = section.split_size > 0 or section.split_duration > 0
    return Recording(path, split_name(path, 0) if split else path)


def stack_goal(loaded: LoadedStack) -> tuple[float, float] | None:
    """The goal `zennav up` sends: ``goal:``, else that of the scenario a section names for
    it (world_sim's)."""
    if loaded.config.goal is not None:
        return loaded.config.goal
    for spec in SPECS:
        section = loaded.sections.get(spec.name, {})
        for f in spec.files:
            if f.goal and isinstance(section.get(f.key), str):
                return load_scenario(loaded.resolve(section[f.key])).goal
    return None


def has_display() -> bool:
    """Whether a viewer window could open here (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_args(
    headless: bool, section: RerunSinkConfig, out: Path | None
) -> tuple[dict[str, str], str]:
    """The rerun_sink's section keys for this run (its --sink/--rrd), and where the view will
    be: --headless writes an .rrd (into --out if given, else the section's file); otherwise a
    section that serves a viewer serves it, and where a display exists a viewer is spawned."""
    url = f"rerun+http://127.0.0.1:{section.grpc_port}/proxy"
    if not headless and section.sink == "serve":
        return {"sink": "serve"}, url
    if not headless and has_display():
        return {"sink": "spawn"}, f"viewer at {url}"
    rrd = (out / RRD_NAME) if out is not None else Path(section.rrd)
    return {"sink": "rrd", "rrd": str(rrd)}, str(rrd.resolve())


def rerun_seen(where: str | None) -> str | None:
    """What --json reports as "rerun": the .rrd if it was written (rerun-sdk may be missing),
    the viewer's address, or None without a rerun_sink."""
    if where is None or where.startswith(("viewer", "rerun+")):
        return where
    return where if Path(where).is_file() else None


# --- children --------------------------------------------------------------------------------


@dataclass
class Child:
    name: str
    argv: list[str]
    log_path: Path | None
    proc: subprocess.Popen[bytes] | None = None
    log: IO[bytes] | None = None
    restarts: int = 0
    hangs: int = 0  # times it was killed for a late heartbeat
    started: float = 0.0
    backoff: float = BACKOFF_FIRST
    restart_at: float | None = None

    def start(self) -> None:
        if self.log_path is not None and self.log is None:
            self.log = self.log_path.open("ab")
        self.proc = subprocess.Popen(
            self.argv,
            stdin=subprocess.DEVNULL,
            stdout=self.log if self.log is not None else subprocess.DEVNULL,
            stderr=self.log if self.log is not None else None,
            start_new_session=True,  # we forward the stop; a terminal's Ctrl-C reaches us only
        )
        self.started = time.monotonic()

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None


def supervise_children(children: Mapping[str, Child], now: float) -> None:
    """Restart what died, with a doubling backoff."""
    for c in children.values():
        assert c.proc is not None
        if c.restart_at is not None:
            if now >= c.restart_at:
                c.restart_at = None
                c.restarts += 1
                _say(f"restarting {c.name} (restart {c.restarts})")
                c.start()
            continue
        rc = c.proc.poll()
        if rc is not None:
            if now - c.started >= STABLE_AFTER:
                c.backoff = BACKOFF_FIRST
            _say(f"{c.name} (pid {c.proc.pid}) exited with {rc}; restart in {c.backoff:.1f} s")
            c.restart_at = now + c.backoff
            c.backoff = min(BACKOFF_MAX, 2 * c.backoff)


def stop_all(children: Mapping[str, Child], grace: float = STOP_GRACE) -> None:
    """SIGTERM every child, wait ``grace`` [s] for all, SIGKILL what is left."""
    procs = [c.proc for c in children.values() if c.proc is not None and c.proc.poll() is None]
    for p in procs:
        with contextlib.suppress(ProcessLookupError):
            p.send_signal(signal.SIGTERM)
    end = time.monotonic() + grace
    for p in procs:
        try:
            p.wait(max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            _say(f"pid {p.pid} did not stop; killing it")
            p.kill()
            p.wait()
    for c in children.values():
        if c.proc is not None and c.proc.poll() is None:
            c.proc.kill()
            c.proc.wait()


# --- what up hears ---------------------------------------------------------------------------


MOVED = 0.05  # [m] from the first pose: the robot has moved (the start-up's "first motion")


@dataclass
class StartUp:
    """A vehicle's start-up as up saw it, in seconds since up started: the bridge's first
    word from it, its first "driving" (GUIDED and armed), and the robot's first motion."""

    t0: float  # [s] monotonic, when up started
    heard: float | None = None  # [s] the first VehicleStatus with the vehicle's heartbeat
    driving: float | None = None  # [s] the first one in the driving stage
    moved: float | None = None  # [s] the first pose MOVED from the first
    first_pose: tuple[float, float] | None = None  # [m]

    def on_vehicle(self, msg: VehicleStatus, now: float) -> None:
        if self.heard is None and msg.link == "up":
            self.heard = now - self.t0
        if self.driving is None and msg.stage == "driving":
            self.driving = now - self.t0

    def on_pose(self, x: float, y: float, now: float) -> None:
        if self.first_pose is None:
            self.first_pose = (x, y)
        elif self.moved is None and math.dist(self.first_pose, (x, y)) > MOVED:
            self.moved = now - self.t0

    def summary(self) -> dict[str, float | None]:
        def r(t: float | None) -> float | None:
            return round(t, 2) if t is not None else None

        return {
            "heard_s": r(self.heard),
            "driving_s": r(self.driving),
            "first_motion_s": r(self.moved),
        }


def listen_stack(bus: ZenohBus, topics: Topics, heard: Heard, trace: RunTrace) -> None:
    """What up hears: the stack's services and goals (``heard``), and the run's trace."""
    listen(bus, topics, heard)

    def on_pose(msg: PoseStamped) -> None:
        with heard.lock:
            trace.start_up.on_pose(msg.pose.x, msg.pose.y, time.monotonic())

    def on_vehicle(msg: VehicleStatus) -> None:
        with heard.lock:
            trace.start_up.on_vehicle(msg, time.monotonic())

    bus.subscribe(topics.vehicle, VehicleStatus, on_vehicle)
    bus.subscribe(topics.pose, PoseStamped, on_pose)
    bus.subscribe(topics.pose, PoseStamped, trace.drive.on_pose)
    bus.subscribe(topics.path, PathMsg, trace.drive.on_path)
    bus.subscribe(topics.obstacles, TrackedObstacles, trace.drive.on_obstacles)


@dataclass
class RunTrace:
    """The run for its summary and figure: the vehicle's start-up (guarded by the Heard's
    lock) and the drive (its own)."""

    start_up: StartUp
    drive: DriveTrace = field(default_factory=DriveTrace)


# --- up --------------------------------------------------------------------------------------


def run_cmd(args: argparse.Namespace) -> int:
    started = time.monotonic()  # the start-up's times count from here
    path: Path = args.config if args.config is not None else DEFAULT_CONFIG
    loaded = with_flags(load_stack(path), args)  # ConfigError: one line, exit 2 (cli.main)
    if args.robots is not None:
        from zennav.fleet import run_fleet

        return run_fleet(args, loaded)
    plan = validate(loaded)
    if loaded.config.security.enabled:
        from common.identity import check_identity  # cryptography: the secure profile's only

        for name in (*loaded.config.services, UP):  # SecurityError: one line, exit 2
            check_identity(loaded.keys, name)
    if args.check:
        print(f"ok: {loaded.path}")
        return 0
    cfg = loaded.config
    timeout = args.timeout if args.timeout is not None else cfg.timeout
    if not (math.isfinite(timeout) and timeout > 0):
        raise CliError(f"--timeout must be > 0 s, got {timeout}")
    if args.until_goal and plan.goal is None:
        raise ConfigError(
            f"{loaded.path}: goal: --until-goal needs a goal (no world_sim scenario to take "
            "it from)"
        )
    out: Path | None = args.out
    if out is not None:
        (out / "logs").mkdir(parents=True, exist_ok=True)

    rerun_where: str | None = None
    if cfg.security.enabled:  # each process's Zenoh config, from this config and the specs
        from zennav.security import write_configs

        write_configs(loaded, (*cfg.services, UP))  # SecurityError: one line, exit 2
    picked = not cfg.endpoints and cfg.router is None
    scheme = "tls" if cfg.security.enabled else "tcp"
    endpoints = local_endpoints(cfg.services, scheme) if picked else dict(cfg.endpoints)
    up_links = links(endpoints, cfg.router, UP)
    topics = Topics(cfg.namespace)
    recording = recording_path(plan, out)
    children: dict[str, Child] = {}
    if cfg.vehicle is not None:  # first: the bridge connects to it
        log_path = out / "logs" / "vehicle.log" if out is not None else None
        argv = [sys.executable, "-m", cfg.vehicle.module, *cfg.vehicle.args]
        children["vehicle"] = Child("vehicle", argv, log_path)
    overrides: dict[str, dict[str, str]] = {}  # service: {section key: text}, by its flags
    if recording is not None:
        overrides[RECORDER.name] = {"out": str(recording.requested)}
    # The world's checkpoint: this run's own, so a restart resumes this run and never another.
    scratch = Path(tempfile.mkdtemp(prefix="zennav-up-"))
    if plan.section(WORLD_SIM) is not None:
        where = out if out is not None else scratch
        overrides[WORLD_SIM.name] = {"checkpoint": str((where / CHECKPOINT).absolute())}
        (where / CHECKPOINT).unlink(missing_ok=True)
        if args.start is not None:  # a fleet's member: its place in the shared world
            overrides[WORLD_SIM.name]["start"] = json.dumps(args.start)
            assert plan.goal is not None
            overrides[WORLD_SIM.name]["goal"] = json.dumps(list(plan.goal))
        if args.fleet:
            overrides[WORLD_SIM.name]["fleet"] = json.dumps(args.fleet)
    rerun = plan.section(RERUN_SINK)
    if rerun is not None:
        overrides[RERUN_SINK.name], rerun_where = rerun_args(args.headless, rerun, out)
    for name in cfg.services:
        argv = [sys.executable, "-m", f"services.{name}", "--config", str(loaded.path)]
        argv += BY_NAME[name].argv(overrides.get(name, {}))
        argv += [a for p in producers(name, cfg.stack_services) for a in ("--peer", p)]
        if args.namespace is not None:
            argv += ["--namespace", cfg.namespace]
        if args.router is not None:
            argv += ["--router", args.router]
        if picked:
            listen, connect = mesh(endpoints, name)
            argv += [a for ep in listen for a in ("--listen", ep)]
            argv += [a for ep in connect for a in ("--connect", ep)]
        log_path = out / "logs" / f"{name}.log" if out is not None else None
        children[name] = Child(name, argv, log_path)

    stop = threading.Event()
    interrupted = threading.Event()

    def on_signal(_signum: int, _frame: object) -> None:
        interrupted.set()
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    heard = Heard()
    trace = RunTrace(StartUp(started))
    sup = Supervisor(args, plan, topics, heard, trace, children, timeout, stop)
    sup.recording = recording.first if recording is not None else None
    if recording is not None:
        _say(f"recording to {recording.first}")
    runtime: Path | None = None
    bus: ZenohBus | None = None
    code = 1
    summary: dict[str, Any] | None = None
    try:
        try:
            # Its own link events are no news (the services' stop ends them all): errors only.
            quiet = logging.getLogger("zennav.up.bus")
            quiet.setLevel(logging.ERROR)
            bus = ZenohBus.open(
                up_links.listen,
                up_links.connect,
                up_links.mode,
                logger=quiet,
                config_file=loaded.zenoh_config_for(UP),
            )
        except BusError as exc:
            raise CliError(str(exc)) from None
        # where `zennav status` / `zennav goal` find this stack's mesh (ports may be picked now)
        reach = [cfg.router] if cfg.router is not None else list(endpoints.values())
        runtime = write_runtime(cfg.namespace, reach, loaded.path)
        listen_stack(bus, topics, heard, trace)
        for c in children.values():
            c.start()
        code = sup.run(bus)
        if interrupted.is_set():
            code = 130 if args.until_goal else 0
        summary = sup.summary()  # the services' states before they are stopped
    finally:
        remove_runtime(runtime)
        stop_all(children)
        shutil.rmtree(scratch, ignore_errors=True)
        if bus is not None:
            bus.close()
        for s, h in old.items():
            signal.signal(s, h)
        for c in children.values():
            if c.log is not None:
                c.log.close()
    if summary is None:
        summary = sup.summary()
    summary["rerun"] = rerun_seen(rerun_where)
    if recording is not None and out is None:  # with --out the lines below say it
        _say(f"the recording: {recording.first} (zennav info {recording.first})")
    if out is not None:
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        figure = out / "drive.png"
        if plan.scenario is not None and trace.drive.poses:
            state = "reached" if summary["reached"] else "not reached"
            title = f"{plan.scenario.name}: {state} at {summary['time_s']:.1f} s"
            if sup.plan_goal != plan.goal:  # a goal sent by hand: that one, not the scenario's
                title = f"{plan.scenario.name}, goal {sup.plan_goal}: {state}"
            draw_drive(figure, plan.scenario, trace.drive, title, sup.plan_goal)
        _say(f"the run is in {out}:")
        _say(f"  recording  {summary['recording'] or '- (no recorder in this stack)'}")
        rrd = summary["rerun"]
        _say(f"  rerun      {f'{rrd} (open: {viewer()} {rrd})' if rrd else '- (no rerun_sink)'}")
        _say(f"  figure     {figure if figure.is_file() else '- (no sim pose heard)'}")
    if args.json:
        sys.stdout.write(json.dumps(summary) + "\n")
        sys.stdout.flush()
    return code


class Supervisor:
    """The main loop of `zennav up`: readiness, the goal, progress and the end of the run."""

    def __init__(
        self,
        args: argparse.Namespace,
        plan: Plan,
        topics: Topics,
        heard: Heard,
        trace: RunTrace,
        children: dict[str, Child],
        timeout: float,
        stop: threading.Event,
    ) -> None:
        self.args = args
        self.plan = plan
        self.cfg = plan.loaded.config
        self.services = self.cfg.stack_services
        self.topics = topics
        self.heard = heard
        self.trace = trace
        self.children = children
        self.timeout = timeout
        self.stop = stop
        self.goals: GoalClient | None = None  # once the bus is open
        self.t_goal_sim = 0.0  # [s] sim, when the goal went out
        self.t_goal_wall = math.nan  # [s] wall
        self.t_end_wall = math.nan
        self.reached = False
        self.collisions = 0
        self.last_state = ""
        self.recording: Path | None = None  # the recorder's first file
        self.plan_goal = plan.goal  # [m] the goal the run is following, for its figure
        self.back: dict[str, int | None] = {}  # the restarted process said to be back, by name
        self.deadlines = {n: deadline(self.cfg, n) for n in self.services}  # [s] by role
        self.hold_goal: Path | None = None  # a fleet's member: the goal waits for this file
        self.cut_off = False  # every heartbeat missing at once (said once)
        self.linked_since: float | None = time.monotonic()  # [s] this bus linked since; None: cut

    # -- the goal ----------------------------------------------------------------------------

    @property
    def goal_id(self) -> int | None:
        return self.goals.goal_id if self.goals is not None else None

    def stamp(self) -> float:
        """[s] a Goal's stamp: the sim's time when a world_sim is heard, else 0."""
        with self.heard.lock:
            o = self.heard.outcome
        return o.header.stamp if o is not None else 0.0

    def send_goal(self, bus: ZenohBus) -> None:
        assert self.plan.goal is not None
        x, y = self.plan.goal
        self.goals = GoalClient(bus, self.topics, self.heard, GOAL_ACK, self.stamp)
        gid = self.goals.send(x, y)
        self.t_goal_sim, self.t_goal_wall = self.goals.sent_stamp, time.monotonic()
        _say(f"goal {gid} ({x:g}, {y:g}) sent")

    def goal_status(self) -> GoalStatus | None:
        return self.goals.status() if self.goals is not None else None

    def check_holder(self, ready: set[str]) -> None:
        """Follow a newer goal another client sent; send ours again when the holder
        restarted, or never confirmed it, and its served goal status is not ours."""
        if self.goals is None or GOAL_HOLDER not in ready:
            return
        newest = self.goals.replaced_by()
        if newest is not None:
            self.follow(newest)
        confirmed = self.goals.confirm()
        if isinstance(confirmed, GoalStatus):
            self.follow(confirmed)
        elif isinstance(confirmed, Resent):
            x, y, _ = self.goals.target
            _say(
                f"goal {self.goals.goal_id} ({x:g}, {y:g}) sent again: {GOAL_HOLDER} "
                f"{confirmed.why} and does not hold goal {confirmed.old_id}"
            )

    def follow(self, other: GoalStatus) -> None:
        """Another client's goal came to the holder: the run is that goal's now (ours was
        replaced while open, or it had ended and this is the next one)."""
        assert self.goals is not None
        ours = self.goal_status()
        where = f"goal {other.id} ({other.x:g}, {other.y:g})"
        if ours is not None and not ours.open:
            _say(f"a new {where} after goal {self.goal_id} {ours.state}")
        else:
            _say(f"goal {self.goal_id} was replaced by {where}")
        self.goals.adopt(other)
        self.plan_goal = (other.x, other.y)

    # -- the loop ----------------------------------------------------------------------------

    def pids(self) -> dict[str, int | None]:
        return {n: c.pid for n, c in self.children.items()}

    def kill_hung(self) -> None:
        """SIGKILL a child whose heartbeat misses its deadline (stopped, or stuck in its
        work); the supervision restarts it as any that died. Not while every heartbeat is
        missing at once: then it is this process that hears nothing (a router restarting, a
        link cut), and killing the services would only lose their state."""
        if self.linked_since is None or time.monotonic() - self.linked_since < self.cfg.hang_after:
            return  # silence is evidence only once this process has heard the bus that long
        silent = self.heard.all_silent(self.cfg.hang_after)
        if silent is not None:
            if not self.cut_off:
                _say(
                    f"no heartbeat from any service for {silent:.1f} s: cut off from the bus "
                    "(no service is judged hung until they are heard again)"
                )
            self.cut_off = True
            return
        if self.cut_off:
            self.cut_off = False
            _say("the services are heard again")
        for name, c in self.children.items():
            if c.proc is None or c.restart_at is not None or c.proc.poll() is not None:
                continue
            if name not in self.deadlines:
                continue  # a vehicle: it has no heartbeat on the bus
            why = self.heard.hung(name, c.pid, self.deadlines[name])
            if why is not None:
                _say(f"{name} (pid {c.pid}) hung: {why}; killing it")
                c.hangs += 1
                c.proc.kill()
                c.proc.wait()

    def say_back(self, ready: set[str], now: float) -> None:
        """Say when a restarted service is ready again: by its own status, of its new pid."""
        for name in ready:
            c = self.children.get(name)
            if c is not None and c.restarts > 0 and self.back.get(name) != c.pid:
                self.back[name] = c.pid
                _say(f"{name} is back: ready (pid {c.pid}) {now - c.started:.1f} s after its start")

    def not_ready_text(self, ready: set[str]) -> str:
        with self.heard.lock:
            status = dict(self.heard.status)
            alive = set(self.heard.alive)
        parts = []
        for name in self.services:
            if name in ready:
                continue
            st = status.get(name)
            if name not in alive or st is None:
                parts.append(f"{name}: not on the bus")
            else:
                parts.append(f"{name}: {st.state}{f' ({st.detail})' if st.detail else ''}")
        return "; ".join(parts)

    def run(self, bus: ZenohBus) -> int:
        args = self.args
        t0 = time.monotonic()
        ready_deadline = t0 + self.cfg.ready_timeout
        deadline = t0 + self.timeout if (args.until_goal or args.timeout is not None) else math.inf
        all_ready_once = False
        last_progress = -math.inf
        # The robot's services gate the goal; the observers (a recorder, a viewer) never do.
        gating = {n for n in self.services if of_the_robot(n)}
        n = len(gating)
        while not self.stop.wait(0.05):
            now = time.monotonic()
            if bus.health.isolated:
                if self.linked_since is not None:
                    _say("cut off from the bus: every link is down")
                self.linked_since = None
            elif self.linked_since is None:
                self.linked_since = now
            self.kill_hung()
            supervise_children(self.children, now)
            ready = self.heard.ready(self.services, self.pids(), self.deadlines)
            self.say_back(ready, now)
            if not all_ready_once:
                if gating <= ready:
                    all_ready_once = True
                    others = len(self.services) - n
                    but = f" ({len(ready) - n} of {others} observers)" if others else ""
                    _say(f"the robot's {n} services ready in {now - t0:.1f} s{but}")
                    if self.plan.goal is None:
                        _say("no goal in the config: send one with `zennav goal X Y`")
                    elif args.fleet_sync is None:
                        self.send_goal(bus)
                    else:  # a fleet's member: the goal goes when the whole fleet is ready
                        sync: Path = args.fleet_sync
                        (sync / f"{self.cfg.namespace}.ready").touch()
                        self.hold_goal = sync / FLEET_GO
                elif now > ready_deadline:
                    _say(
                        f"not ready after {self.cfg.ready_timeout:g} s: "
                        f"{self.not_ready_text(ready)}"
                    )
                    self.t_end_wall = now
                    return 1
                elif now - last_progress >= PROGRESS:
                    last_progress = now
                    _say(
                        f"services {len(ready)}/{len(self.services)} ready; "
                        f"{self.not_ready_text(ready)}"
                    )
                continue
            if self.hold_goal is not None and self.hold_goal.exists():
                self.hold_goal = None
                self.send_goal(bus)
            self.check_holder(ready)
            gs = self.goal_status()
            with self.heard.lock:
                outcome = self.heard.outcome
                kp = self.heard.keypoint
            if gs is not None and gs.state != self.last_state:
                self.last_state = gs.state
                _say(f"goal {gs.id} {gs.state}{f': {gs.reason}' if gs.reason else ''}")
            if now - last_progress >= PROGRESS:
                last_progress = now
                self.progress(now, ready, gs, outcome, kp)
            sim_state = outcome.state if outcome is not None and self.goal_id is not None else None
            if args.until_goal:
                end = self.verdict(gs, outcome, sim_state)
                if end is not None:
                    self.t_end_wall = now
                    return end
            if now > deadline:
                _say(f"timeout after {self.timeout:g} s")
                self.t_end_wall = now
                return 1 if args.until_goal else 0
        self.t_end_wall = time.monotonic()
        gs = self.goal_status()
        with self.heard.lock:
            outcome = self.heard.outcome
        self.reached = (gs is not None and gs.state == "succeeded") or (
            outcome is not None and outcome.state is SimState.REACHED
        )
        self.collisions = int(outcome is not None and outcome.state is SimState.COLLISION)
        return 0

    def verdict(
        self, gs: GoalStatus | None, outcome: SimOutcome | None, sim: SimState | None
    ) -> int | None:
        """The exit code once the run is over, else None."""
        if (gs is not None and gs.state == "succeeded") or sim is SimState.REACHED:
            self.reached = True
            who = f"goal {gs.id} succeeded" if gs is not None and gs.state == "succeeded" else ""
            _say(f"the robot reached the goal{f' ({who})' if who else ''}")
            return 0
        if gs is not None and gs.state == "aborted":
            _say(f"goal {gs.id} aborted: {gs.reason or 'no reason given'}")
            return 1
        if sim is SimState.COLLISION:
            assert outcome is not None
            self.collisions = 1
            _say(f"collision with {outcome.hit or 'an obstacle'}")
            return 1
        if sim is SimState.TIMEOUT:
            _say("the scenario's timeout passed")
            return 1
        if sim is SimState.LOST:
            assert outcome is not None
            _say(f"the run is lost: {outcome.reason}")
            return 1
        return None

    def progress(
        self,
        now: float,
        ready: set[str],
        gs: GoalStatus | None,
        outcome: SimOutcome | None,
        kp: KeyPoint | None,
    ) -> None:
        if outcome is not None:
            t = outcome.header.stamp - self.t_goal_sim
            dist = outcome.distance_to_goal
        else:
            t = now - self.t_goal_wall if self.goal_id is not None else 0.0
            dist = kp.remaining if kp is not None else math.nan
        restarts = sum(c.restarts for c in self.children.values())
        v = self.heard.speed()
        speed = f"{v:4.2f} m/s" if v is not None else "   - m/s"
        goal = f"goal {gs.state}" if gs is not None else "goal -"
        sim = f"  sim {outcome.state}" if outcome is not None else ""
        line = (
            f"t={t:6.1f} s  dist {dist:5.2f} m  speed {speed}  {goal}{sim}"
            f"  services {len(ready)}/{len(self.services)} ready, {restarts} restarts"
        )
        missing = self.not_ready_text(ready)
        _say(line + (f"; {missing}" if missing else ""))

    def summary(self) -> dict[str, Any]:
        with self.heard.lock:
            outcome = self.heard.outcome
            status = dict(self.heard.status)
            start_up = self.trace.start_up.summary()
        if self.goal_id is None:
            time_s = 0.0
        elif outcome is not None:
            time_s = outcome.header.stamp - self.t_goal_sim
        else:
            time_s = self.t_end_wall - self.t_goal_wall
        gs = self.goal_status()
        services: dict[str, Any] = {}
        for name in self.services:
            c = self.children.get(name)
            st = status.get(name)
            services[name] = {
                "pid": c.pid if c is not None else (st.pid if st is not None else None),
                "restarts": c.restarts if c is not None else None,
                "hangs": c.hangs if c is not None else None,
                "state": st.state if st is not None else None,
            }
        return {
            "reached": self.reached,
            "collisions": self.collisions,
            "time_s": round(max(0.0, time_s), 3) if math.isfinite(time_s) else 0.0,
            "goal": {
                "id": self.goal_id,
                "state": gs.state if gs is not None else None,
                "reason": gs.reason if gs is not None else "",
            },
            "services": services,
            "cross_track": self.trace.drive.cross_track(),
            "vehicle": start_up if "mavlink_bridge" in self.services else None,
            "recording": str(self.recording) if self.recording is not None else None,
            "rerun": None,
        }


def viewer() -> str:
    """How to run Rerun's viewer from any shell: the one beside this interpreter (a venv
    not activated has it off PATH), else plain ``rerun``."""
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.is_file() else "rerun"


def _say(text: str) -> None:
    sys.stderr.write(f"zennav up: {text}\n")
    sys.stderr.flush()
