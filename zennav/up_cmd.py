"""`zennav up`: the whole stack, one process per service, over Zenoh on loopback.

It reads the stack config (zennav/stack_config.py; a bad one stops it with one line, exit 2,
before anything starts), starts every listed service as ``python -m services.<name>`` in its
own process (an explicit full mesh of loopback endpoints, multicast scouting off), waits until
every one holds its liveliness token and reports ``ready``, sends the goal, and supervises:
a service that dies is restarted with a doubling backoff (and the goal is sent again once it is
ready, so the pipeline picks up from where the robot stands). Progress goes to stderr once a
second; Ctrl-C (or SIGTERM) stops every child.

With --until-goal it ends when the world_sim reports the robot at the goal (exit 0), a
collision, the scenario's timeout or --timeout wall seconds (exit 1). --json prints one line
{"reached", "collisions", "time_s", "services": {name: {"pid", "restarts"}}, "recording",
"rerun"} at the end (no recorder or viewer yet: both null). While it runs, its endpoints are in
a runtime file (zennav/status_cmd.py), where `zennav status` and `zennav goal` find the mesh.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import math
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from common.bus import ZenohBus
from common.messages import Goal, Header, KeyPoint, PlanResult, ServiceStatus
from common.topics import Topics
from zennav.errors import CliError
from zennav.scenario import load_scenario
from zennav.stack_config import free_port_base, load_stack_config, mesh
from zennav.status_cmd import remove_runtime, write_runtime

BACKOFF_FIRST = 0.5  # [s] before the first restart of a service
BACKOFF_MAX = 10.0  # [s]
STABLE_AFTER = 30.0  # [s] up this long: the backoff starts over
STOP_GRACE = 5.0  # [s] for the children to exit on SIGTERM before they are killed
GOAL_RESEND = 1.0  # [s] wall, the goal again until a plan result shows it arrived


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "up",
        help="run the whole stack, one process per service",
        description="Start every service of the stack config, send the goal, supervise.",
    )
    p.add_argument("--config", type=Path, default=None, help="stack YAML (default: built in)")
    p.add_argument("--headless", action="store_true", help="no viewer (there is none yet)")
    p.add_argument("--until-goal", action="store_true", help="exit when the run is over")
    p.add_argument("--timeout", type=float, default=None, help="[s] wall (default: config's)")
    p.add_argument("--out", type=Path, default=None, help="folder for logs and summary.json")
    p.add_argument("--json", action="store_true", help="one JSON line on stdout at the end")
    p.set_defaults(func=run_cmd)


@dataclass
class Child:
    name: str
    argv: list[str]
    log_path: Path | None
    proc: subprocess.Popen[bytes] | None = None
    log: IO[bytes] | None = None
    restarts: int = 0
    started: float = 0.0
    backoff: float = BACKOFF_FIRST
    restart_at: float | None = None
    ready: bool = False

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
        self.ready = False

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None


@dataclass
class Watch:
    """What up hears on the bus (callbacks on zenoh threads; guarded by lock)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    alive: set[str] = field(default_factory=set)
    status: dict[str, ServiceStatus] = field(default_factory=dict)
    outcome: KeyPoint | None = None
    plan_results: int = 0
    last_plan: str = ""


def _check_services(services: tuple[str, ...]) -> None:
    for name in services:
        try:
            spec = importlib.util.find_spec(f"services.{name}.__main__")
        except ModuleNotFoundError:
            spec = None
        if spec is None:
            raise CliError(f"service {name!r}: no module services.{name} to run")


def run_cmd(args: argparse.Namespace) -> int:
    loaded = load_stack_config(args.config)  # ConfigError: one line, exit 2 (cli.main)
    cfg = loaded.config
    scenario = load_scenario(loaded.scenario_path)
    _check_services(cfg.services)
    timeout = args.timeout if args.timeout is not None else cfg.timeout
    if not timeout > 0:
        raise CliError(f"--timeout must be > 0 s, got {timeout}")
    goal_xy = cfg.goal if cfg.goal is not None else scenario.goal
    if scenario.grid.is_blocked(*scenario.grid.world_to_cell(*goal_xy)):
        raise CliError(f"goal {goal_xy} is in a blocked cell or off the map")
    out: Path | None = args.out
    if out is not None:
        (out / "logs").mkdir(parents=True, exist_ok=True)

    base = cfg.ports_base or free_port_base(len(cfg.services) + 1)
    endpoints = mesh(base, cfg.services)
    topics = Topics(cfg.robot)
    assert loaded.path is not None
    children: dict[str, Child] = {}
    for name in cfg.services:
        listen, connect = endpoints[name]
        argv = [sys.executable, "-m", f"services.{name}", "--config", str(loaded.path)]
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
    watch = Watch()
    bus = ZenohBus.open(*endpoints["up"])
    # where `zennav status` / `zennav goal` find this stack's mesh (ports may be picked now)
    runtime = write_runtime(cfg.robot, [ep for lc in endpoints.values() for ep in lc[0]])
    summary: dict[str, Any] = {}
    code = 1
    try:
        _listen(bus, topics, watch)
        for c in children.values():
            c.start()
        code, summary = _supervise(args, cfg, topics, bus, watch, children, goal_xy, timeout, stop)
        if interrupted.is_set():
            code = 130 if args.until_goal else 0
    finally:
        remove_runtime(runtime)
        _stop_all(children)
        bus.close()
        for s, h in old.items():
            signal.signal(s, h)
        for c in children.values():
            if c.log is not None:
                c.log.close()
    summary["services"] = {n: {"pid": c.pid, "restarts": c.restarts} for n, c in children.items()}
    summary |= {"recording": None, "rerun": None}
    if out is not None:
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if args.json:
        sys.stdout.write(json.dumps(summary) + "\n")
        sys.stdout.flush()
    return code


def _listen(bus: ZenohBus, topics: Topics, watch: Watch) -> None:
    def on_alive(key: str, alive: bool) -> None:
        with contextlib.suppress(ValueError):
            name = topics.service_of(key)
            with watch.lock:
                (watch.alive.add if alive else watch.alive.discard)(name)

    def on_status(msg: ServiceStatus) -> None:
        with watch.lock:
            watch.status[msg.name] = msg

    def on_outcome(msg: KeyPoint) -> None:
        with watch.lock:
            watch.outcome = msg

    def on_plan(msg: PlanResult) -> None:
        with watch.lock:
            watch.plan_results += 1
            watch.last_plan = msg.status

    bus.watch_alive(topics.alive_prefix, on_alive)
    bus.subscribe(topics.status_all, ServiceStatus, on_status)
    bus.subscribe(topics.sim_outcome, KeyPoint, on_outcome)
    bus.subscribe(topics.plan_result, PlanResult, on_plan)


def _supervise(
    args: argparse.Namespace,
    cfg: Any,
    topics: Topics,
    bus: ZenohBus,
    watch: Watch,
    children: dict[str, Child],
    goal_xy: tuple[float, float],
    timeout: float,
    stop: threading.Event,
) -> tuple[int, dict[str, Any]]:
    t0 = time.monotonic()
    ready_deadline = t0 + cfg.ready_timeout
    deadline = t0 + timeout if (args.until_goal or args.timeout is not None) else math.inf
    goal_sent_at: float | None = None
    plans_at_goal = 0
    all_ready_once = False
    last_progress = -math.inf
    speed_ref: tuple[float, float, float] | None = None
    speed = 0.0
    t_goal = 0.0
    goal_seq = 0

    def send_goal() -> None:
        nonlocal goal_sent_at, plans_at_goal, goal_seq
        with watch.lock:
            plans_at_goal = watch.plan_results
            stamp = watch.outcome.header.stamp if watch.outcome is not None else 0.0
        goal_seq += 1
        bus.publish(topics.goal, Goal(Header(stamp, goal_seq), goal_xy[0], goal_xy[1]))
        goal_sent_at = time.monotonic()

    def result(reached: bool, collisions: int) -> dict[str, Any]:
        with watch.lock:
            o = watch.outcome
        t_end = o.header.stamp if o is not None else 0.0
        return {
            "reached": reached,
            "collisions": collisions,
            "time_s": round(max(0.0, t_end - t_goal), 3),
        }

    while not stop.wait(0.05):
        now = time.monotonic()
        # supervision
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
                c.ready = False
        # readiness
        with watch.lock:
            alive = set(watch.alive)
            status = dict(watch.status)
            outcome = watch.outcome
            plans = watch.plan_results
        newly_ready = False
        for c in children.values():
            st = status.get(c.name)
            ok = c.name in alive and st is not None and st.pid == c.pid and st.state == "ready"
            if ok and not c.ready:
                newly_ready = True
                if all_ready_once:
                    _say(f"{c.name} is ready again (pid {c.pid})")
            c.ready = ok
        n_ready = sum(c.ready for c in children.values())
        if not all_ready_once:
            if n_ready == len(children):
                all_ready_once = True
                _say(f"all {n_ready} services ready in {now - t0:.1f} s; goal {goal_xy}")
                t_goal = outcome.header.stamp if outcome is not None else 0.0
                send_goal()
            elif now > ready_deadline:
                missing = [c.name for c in children.values() if not c.ready]
                _say(f"not ready after {cfg.ready_timeout:.0f} s: {', '.join(missing)}")
                return 1, result(False, 0)
            continue
        # A restarted service: start the pipeline over from here. No plan result yet: again.
        unheard = plans == plans_at_goal and goal_sent_at is not None
        if newly_ready or (unheard and now - (goal_sent_at or now) > GOAL_RESEND):
            send_goal()
        # outcome and progress
        state = outcome.state if outcome is not None else "?"
        if outcome is not None:
            if speed_ref is None or outcome.header.stamp < speed_ref[0]:
                speed_ref = (outcome.header.stamp, outcome.x, outcome.y)
            elif outcome.header.stamp - speed_ref[0] >= 0.5:
                dt = outcome.header.stamp - speed_ref[0]
                speed = math.dist((outcome.x, outcome.y), speed_ref[1:]) / dt
                speed_ref = (outcome.header.stamp, outcome.x, outcome.y)
        if now - last_progress >= 1.0:
            last_progress = now
            t = outcome.header.stamp if outcome is not None else 0.0
            dist = outcome.remaining if outcome is not None else math.nan
            restarts = sum(c.restarts for c in children.values())
            _say(
                f"t={t:6.1f} s  dist {dist:5.2f} m  speed {speed:4.2f} m/s  {state}  "
                f"services {n_ready}/{len(children)} ready, {restarts} restarts"
            )
        if args.until_goal and state == "reached":
            _say("the robot reached the goal")
            return 0, result(True, 0)
        if args.until_goal and state.startswith("collision"):
            _say(f"collision ({state.partition(':')[2]})")
            return 1, result(False, 1)
        if args.until_goal and state == "timeout":
            _say("the scenario's timeout passed")
            return 1, result(False, 0)
        if now > deadline:
            _say(f"timeout after {timeout:.0f} s")
            return (1 if args.until_goal else 0), result(state == "reached", 0)
    reached = watch.outcome is not None and watch.outcome.state == "reached"
    collided = watch.outcome is not None and watch.outcome.state.startswith("collision")
    return 0, result(reached, int(collided))


def _stop_all(children: dict[str, Child]) -> None:
    """SIGTERM every child, wait STOP_GRACE for all, SIGKILL what is left."""
    procs = [c.proc for c in children.values() if c.proc is not None and c.proc.poll() is None]
    for p in procs:
        with contextlib.suppress(ProcessLookupError):
            p.send_signal(signal.SIGTERM)
    end = time.monotonic() + STOP_GRACE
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


def _say(text: str) -> None:
    sys.stderr.write(f"zennav up: {text}\n")
    sys.stderr.flush()
