"""`zennav up --robots N`: a fleet of N simulated robots on one bus, in one shared world.

Each robot is a stack of its own under its own namespace (sim/fleet.py names them, from the
config's: robot0, robot1, ...), run and supervised by a `zennav up` of its own (a member:
restarts, hangs, the world's checkpoint and the goal, as for one robot), without the observers
(the recorder and the viewer follow one namespace; run them by hand for the robot you want).

The bus: every process of every robot is a client of one Zenoh router (`zennav router`,
started and supervised here on a free loopback port, or the one of ``--router``), so Zenoh's
routing carries everything and the links grow with the fleet, not with its square.

The shared world: every robot has its own world_sim on the same scenario, at the start and
goal sim/fleet.py gives it (robot0 keeps the scenario's), and each world_sim hears the others'
poses and odometry: the other robots are discs in its world, scanned, tracked as movers and
collided with (``robot:<name>``). The goals go out together once every member's robot is
ready (members are started two at a time, so that a big fleet's start-up does not starve
itself). Each member's run goes into ``--out``/<name>/ (its logs, summary.json, drive.png).

Progress goes to stderr once a second: robots reached, driving, collided. With --until-goal it
ends when every member has ended: exit 0 when every robot reached its goal. --json prints one
line: {"robots", "reached", "collisions": {"robot", "other"}, "real_time", "closest_m", "saw":
{name: robots it tracked}, "pose_to_cmd_ms": {"median", "p99", "samples"}, "not_started":
[members that ended before the fleet was ready], "router": {"restarts"} (null with
--router), "members": {name: its summary}}:

- "closest_m": the least distance between two robots' centres, as heard here;
- "real_time": the slowest robot's sim seconds per wall second over its drive, over the
  speedup (1.0: it kept real time);
- "pose_to_cmd_ms": from a pose to the command of the same stamp, both as this process hears
  them through the router, over every robot.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from common.bus import BusError, ZenohBus
from common.config import ConfigError
from common.messages import PoseStamped, SimOutcome, SimState, TrackedObstacles, Twist
from common.stack import LoadedStack, endpoint, free_port_base
from common.topics import Topics
from services.world_sim.node import PEER_ID
from sim.fleet import FleetError, Placement, fleet_names, place_fleet
from zennav.errors import CliError
from zennav.registry import WORLD_SIM
from zennav.stats import percentile
from zennav.up_cmd import FLEET_GO, STOP_GRACE, Child, stop_all, supervise_children, validate

STARTING_AT_ONCE = 2  # [-] members starting up at a time
MAX_ROBOTS = 64  # [-] a sanity bound: 64 robots are ~400 processes


@dataclass
class Robot:
    """What the fleet hears of one robot (on zenoh threads; guarded by ``lock``)."""

    place: Placement
    lock: threading.Lock = field(default_factory=threading.Lock)
    outcome: SimOutcome | None = None
    first_run: tuple[float, float] | None = None  # (sim stamp, wall) of its first running frame
    last_run: tuple[float, float] | None = None  # ... and of its newest
    pose_at: dict[float, float] = field(default_factory=dict)  # sim stamp -> wall arrival
    latency: list[float] = field(default_factory=list)  # [s] pose -> command of its stamp
    xy: tuple[float, float] | None = None  # [m] its newest pose
    saw: set[int] = field(default_factory=set)  # the other robots' tracker ids it tracked

    def on_outcome(self, msg: SimOutcome) -> None:
        now = time.monotonic()
        with self.lock:
            self.outcome = msg
            if msg.state is SimState.RUNNING:
                if self.first_run is None:
                    self.first_run = (msg.header.stamp, now)
                self.last_run = (msg.header.stamp, now)

    def on_obstacles(self, msg: TrackedObstacles) -> None:
        peers = {o.id for o in msg.obstacles if o.id >= PEER_ID}
        if peers:
            with self.lock:
                self.saw |= peers

    def on_pose(self, msg: PoseStamped) -> None:
        now = time.monotonic()
        with self.lock:
            self.xy = (msg.pose.x, msg.pose.y)
            self.pose_at[msg.header.stamp] = now
            if len(self.pose_at) > 200:  # keep the recent ones
                for k in sorted(self.pose_at)[:100]:
                    del self.pose_at[k]

    def on_cmd(self, msg: Twist) -> None:
        now = time.monotonic()
        with self.lock:
            t = self.pose_at.pop(msg.header.stamp, None)
            if (
                t is not None
                and self.outcome is not None
                and self.outcome.state is SimState.RUNNING
            ):
                self.latency.append(now - t)

    def real_time(self) -> float | None:
        """Sim seconds per wall second over its drive so far (None before two frames)."""
        with self.lock:
            a, b = self.first_run, self.last_run
        if a is None or b is None or b[1] - a[1] < 1.0:
            return None
        return (b[0] - a[0]) / (b[1] - a[1])


def run_fleet(args: argparse.Namespace, loaded: LoadedStack) -> int:
    n: int = args.robots
    if not 1 <= n <= MAX_ROBOTS:
        raise CliError(f"--robots must be 1..{MAX_ROBOTS}, got {n}")
    cfg = loaded.config
    if cfg.security.enabled:
        raise CliError("--robots: a fleet joins through a router; the secure profile is mesh-only")
    if args.start is not None or args.fleet or args.fleet_sync is not None:
        raise CliError("--robots places the robots itself (no --start, --fleet)")
    plan = validate(loaded)
    world = plan.section(WORLD_SIM)
    if plan.scenario is None or world is None:
        raise ConfigError(f"{loaded.path}: --robots needs world_sim here: it is the fleet's world")
    if args.goal is not None or cfg.goal is not None:
        raise CliError("--robots gives each robot its own goal (no goal: in the config, no --goal)")
    try:
        places = place_fleet(plan.scenario, cfg.robot, fleet_names(cfg.namespace, n), args.seed)
    except FleetError as exc:
        raise ConfigError(f"{loaded.path}: world_sim.scenario: {exc}") from None
    out: Path = args.out if args.out is not None else Path(tempfile.mkdtemp(prefix="zennav-fleet-"))
    (out / "logs").mkdir(parents=True, exist_ok=True)
    sync = out / "fleet-sync"
    sync.mkdir(exist_ok=True)
    for f in sync.iterdir():
        f.unlink()
    timeout = args.timeout if args.timeout is not None else cfg.timeout
    children: dict[str, Child] = {}
    router = args.router
    if router is None:  # our own, supervised like a service
        router = endpoint(free_port_base(1))
        argv = [sys.executable, "-m", "zennav", "router", "--listen", router]
        children["router"] = Child("router", argv, out / "logs" / "router.log")
    members: dict[str, Child] = {}
    for p in places:
        argv = [sys.executable, "-m", "zennav", "up", "--config", str(loaded.path)]
        argv += ["--headless", "--json", "--no-observers", "--out", str(out / p.name)]
        argv += ["--namespace", p.name, "--router", router, "--fleet-sync", str(sync)]
        argv += ["--goal", *map(repr, p.goal), "--start", *map(repr, p.start)]
        argv += [a for q in places if q is not p for a in ("--fleet", q.name)]
        # a member starting beside many running robots shares the CPU with them all
        ready = cfg.ready_timeout * max(1.0, n / 4)
        argv += ["--ready-timeout", repr(ready), "--timeout", repr(timeout + ready * n)]
        if args.until_goal:
            argv.append("--until-goal")
        (out / p.name).mkdir(exist_ok=True)
        members[p.name] = Child(p.name, argv, out / "logs" / f"{p.name}.up.log")
    robots = {p.name: Robot(p) for p in places}
    _say(
        f"{n} robots in {plan.scenario.name} through the router {router}: "
        + ", ".join(f"{p.name} ({p.start[0]:g}, {p.start[1]:g}) -> {p.goal}" for p in places)
    )
    fleet = Fleet(args, robots, members, children, sync, timeout, world.speedup)
    bus: ZenohBus | None = None

    def on_signal(_signum: int, _frame: object) -> None:
        fleet.stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for c in children.values():
            c.start()
        try:
            quiet = logging.getLogger("zennav.up.fleet.bus")  # the stop ends its links: no news
            quiet.setLevel(logging.ERROR)
            bus = ZenohBus.open([], [router], "client", logger=quiet)
        except BusError as exc:
            raise CliError(str(exc)) from None
        for name, r in robots.items():
            tp = Topics(name)
            bus.subscribe(tp.sim_outcome, SimOutcome, r.on_outcome)
            bus.subscribe(tp.pose, PoseStamped, r.on_pose)
            bus.subscribe(tp.cmd_vel, Twist, r.on_cmd)
            bus.subscribe(tp.obstacles, TrackedObstacles, r.on_obstacles)
        code = fleet.run()
    finally:
        stop_all(members, 3 * STOP_GRACE)  # a member stops its own services first
        stop_all(children)
        if bus is not None:
            bus.close()
        for c in (*members.values(), *children.values()):
            if c.log is not None:
                c.log.close()
        for sig, handler in old.items():
            signal.signal(sig, handler)
    summary = fleet.summary(out)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _say(
        f"{summary['reached']}/{n} robots reached their goals, "
        f"{summary['collisions']['robot']} collided with a robot, "
        f"{summary['collisions']['other']} with anything else; the run is in {out}"
    )
    if args.json:
        sys.stdout.write(json.dumps(summary) + "\n")
        sys.stdout.flush()
    return code


class Fleet:
    """The fleet's loop: start the members a few at a time, send the goals together, report."""

    def __init__(
        self,
        args: argparse.Namespace,
        robots: dict[str, Robot],
        members: dict[str, Child],
        children: dict[str, Child],
        sync: Path,
        timeout: float,
        speedup: float,  # [-] world_sim's
    ) -> None:
        self.args = args
        self.robots = robots
        self.members = members
        self.children = children
        self.sync = sync
        self.timeout = timeout
        self.speedup = speedup
        self.stop = threading.Event()  # Ctrl-C or SIGTERM: stop every member
        self.go_at = math.nan  # [s] monotonic, when the goals went out
        self.closest = math.inf  # [m] the closest two robots' centres came, as heard
        self.not_started: list[str] = []  # members that ended before the fleet was ready

    def nearest_pair(self) -> float:
        """[m] between the two nearest robots' newest poses now (inf with fewer than two)."""
        xy = []
        for r in self.robots.values():
            with r.lock:
                if r.xy is not None:
                    xy.append(r.xy)
        return min(
            (math.dist(a, b) for i, a in enumerate(xy) for b in xy[i + 1 :]), default=math.inf
        )

    def ready(self, name: str) -> bool:
        return (self.sync / f"{name}.ready").exists()

    def run(self) -> int:
        t0 = time.monotonic()
        waiting = list(self.members)
        last = -math.inf
        go = self.sync / FLEET_GO
        while not self.stop.wait(0.05):
            now = time.monotonic()
            supervise_children(self.children, now)  # the router
            starting = [
                m for m in self.members.values() if m.proc is not None and not self.ready(m.name)
            ]
            while waiting and len(starting) < STARTING_AT_ONCE:
                m = self.members[waiting.pop(0)]
                m.start()
                starting.append(m)
            ended = {n: m.proc.poll() for n, m in self.members.items() if m.proc is not None}
            if not go.exists() and all(self.ready(n) for n in self.members):
                go.touch()
                self.go_at = now
                _say(f"every robot ready in {now - t0:.1f} s: the goals go out")
            elif not go.exists() and any(c is not None for c in ended.values()):
                self.not_started = [n for n, c in ended.items() if c is not None]
                names = ", ".join(self.not_started)
                _say(f"{names} ended before the fleet was ready (see its log)")
                return 1
            self.closest = min(self.closest, self.nearest_pair())
            if now - last >= 1.0:
                last = now
                self.progress(now)
            done = len(ended) == len(self.members) and all(c is not None for c in ended.values())
            if self.args.until_goal and done:
                return 0 if all(c == 0 for c in ended.values()) else 1
            if not math.isnan(self.go_at) and now - self.go_at > self.timeout:
                _say(f"timeout after {self.timeout:g} s")
                return 1
        _say("stopped: stopping every robot")
        return 130 if self.args.until_goal else 0

    def states(self) -> dict[str, SimState | None]:
        out: dict[str, SimState | None] = {}
        for name, r in self.robots.items():
            with r.lock:
                out[name] = r.outcome.state if r.outcome is not None else None
        return out

    def progress(self, now: float) -> None:
        states = list(self.states().values())
        up = sum(1 for m in self.members.values() if m.proc is not None and m.proc.poll() is None)
        t = now - self.go_at if not math.isnan(self.go_at) else 0.0
        crashed = sum(1 for s in states if s is SimState.COLLISION)
        _say(
            f"t={t:6.1f} s  reached {states.count(SimState.REACHED)}/{len(states)}  "
            f"driving {states.count(SimState.RUNNING)}  collided {crashed}  members {up} running"
        )

    def summary(self, out: Path) -> dict[str, Any]:
        members: dict[str, Any] = {}
        for name in self.members:
            f = out / name / "summary.json"
            try:
                members[name] = json.loads(f.read_text())
            except (OSError, ValueError):
                members[name] = None
        hits: set[frozenset[str]] = set()
        other = 0
        latency: list[float] = []
        rates: list[float] = []
        for name, r in self.robots.items():
            with r.lock:
                o = r.outcome
                latency += r.latency
            rt = r.real_time()
            if rt is not None:
                rates.append(rt)
            if o is not None and o.state is SimState.COLLISION:
                if o.hit.startswith("robot:"):
                    hits.add(frozenset((name, o.hit.removeprefix("robot:"))))
                else:
                    other += 1
        reached = sum(1 for m in members.values() if m is not None and m.get("reached"))
        speedup = self.speedup
        lat_ms = sorted(1e3 * v for v in latency)
        return {
            "robots": len(self.robots),
            "reached": reached,
            "collisions": {"robot": len(hits), "other": other},
            "real_time": round(min(rates) / speedup, 3) if rates else None,
            "closest_m": round(self.closest, 3) if math.isfinite(self.closest) else None,
            "saw": {name: len(r.saw) for name, r in self.robots.items()},
            "pose_to_cmd_ms": {
                "median": round(statistics.median(lat_ms), 3) if lat_ms else None,
                "p99": round(percentile(lat_ms, 0.99), 3) if lat_ms else None,
                "samples": len(lat_ms),
            },
            "not_started": self.not_started,
            "router": {
                "restarts": self.children["router"].restarts if "router" in self.children else None
            },
            "members": members,
        }


def _say(text: str) -> None:
    sys.stderr.write(f"zennav up: fleet: {text}\n")
    sys.stderr.flush()
