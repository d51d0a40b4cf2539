"""`zennav bench bus`: the control loop's latency through real Zenoh between two processes.

Why a dedicated harness and not the running services: the local_planner stamps its Twist with
the frame's sim time and its *own* header seq, so a command cannot be matched by seq to the
pose that caused it, and the world_sim's rate is the scenario's, not ours. So:

- process A (this one, sim-like) publishes a PoseStamped on ``zennav/<robot>/pose`` every
  1/--rate s (absolute schedule), header seq = cycle number, and moves the robot by the
  newest command it got (common.kinematics.step over one period), as the world_sim does;
- process B (``python -m zennav.lab.bench.bus --worker``, local-planner-like) runs the real
  :class:`services.local_planner.controller.LocalPlanner` on the paper scenario's known map
  (improved mode, the key points of an improved A* plan as targets, no scan, no movers) for
  each pose, with the same store-in-callback / work-in-main-thread pattern as the services,
  and publishes a Twist on ``cmd_vel`` whose header carries the pose's seq;
- A records pose->cmd as the time from its publish of seq n to its receipt of the Twist with
  seq n (one clock, no sync needed). A cycle is late if that exceeds one period or its command
  never arrives.

The two peers connect to each other over loopback TCP (multicast scouting off), as the stack
does. Progress goes to stderr; ``--json`` prints {"processes", "rate_hz", "duration_s",
"cycles", "lost", "pose_to_cmd_ms": {"median", "p99", "max"}, "late_fraction"}.

``--observers`` measures the same loop with and without the observers running as the stack
runs them (:data:`OBSERVERS`: the recorder and the rerun_sink, each its own process in its
own session as `zennav up` starts it, with its section's defaults, joined to both peers,
subscribed to every key it records or views), side by side in one run with
one worker: ``--blocks`` blocks of each in turn (--duration in all for each), the observers
started before and stopped after each observed block. The JSON's top-level figures are then
the blocks alone; "with_observers" has the same figures for the observed blocks, and
"worse_p99", "worse_median" are observed / alone - 1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from common.bus import ZenohBus
from common.kinematics import RobotParams, RobotState, step
from common.messages import Header, Pose2D, PoseStamped, Twist
from common.node import delivery
from common.topics import Topics
from zennav.errors import CliError
from zennav.lab.bench.process import stop
from zennav.stats import percentile

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper_fusion.yaml"
READY_TIMEOUT = 60.0  # [s] for the worker to load, warm up and subscribe
DRAIN = 0.5  # [s] after the last pose, for its command
REACH = 0.5  # [m] the worker moves on to the next key point within this


def add_parser(sub: Any) -> None:
    p = sub.add_parser("bus", help="pose -> cmd_vel latency through Zenoh between processes")
    p.add_argument("--rate", type=float, default=20.0, help="[Hz] pose rate (default 20)")
    p.add_argument("--duration", type=float, default=60.0, help="[s] measured (default 60)")
    p.add_argument(
        "--observers",
        action="store_true",
        help="measure again with the observers (recorder, rerun_sink) running, side by side",
    )
    p.add_argument(
        "--blocks",
        type=int,
        default=4,
        help="--observers: alternate this many blocks alone and observed (default 4)",
    )
    p.add_argument(
        "--observers-dir",
        default="out/bench_observers",
        help="where the observers write (their config, logs and .rrd)",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def _say(text: str) -> None:
    sys.stderr.write(f"zennav bench bus: {text}\n")
    sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    from common.stack import endpoint, free_port_base
    from sim.scenario import load_scenario

    rate, duration = float(args.rate), float(args.duration)
    if not (math.isfinite(rate) and 0 < rate <= 1000):
        raise CliError(f"--rate must be in (0, 1000] Hz, got {args.rate}")
    if not (math.isfinite(duration) and duration > 0):
        raise CliError(f"--duration must be > 0 s, got {args.duration}")
    period = 1.0 / rate
    n_cycles = max(1, round(duration * rate))
    sc = load_scenario(SCENARIO)
    robot = f"bench-{os.getpid()}"
    topics = Topics(robot)
    base = free_port_base(2 + len(OBSERVERS))
    mine, theirs = endpoint(base), endpoint(base + 1)
    loop = Loop()

    worker_argv = [sys.executable, "-m", "zennav.lab.bench.bus", "--worker", "--robot", robot]
    worker_argv += ["--listen", theirs, "--connect", mine]
    bus = ZenohBus.open([mine], [theirs], qos=delivery(topics))  # as the services publish
    proc: subprocess.Popen[bytes] | None = None
    observers: list[subprocess.Popen[bytes]] = []
    phases: list[dict[str, Any]] = []
    try:
        bus.subscribe(topics.cmd_vel, Twist, loop.on_cmd)
        proc = subprocess.Popen(worker_argv, stdin=subprocess.DEVNULL, start_new_session=True)
        _say(f"worker pid {proc.pid}; waiting for it to warm up")
        ready_by = time.monotonic() + READY_TIMEOUT
        while not (bus.alive(topics.alive_prefix, 0.2) and bus.has_subscribers(topics.pose)):
            if proc.poll() is not None:
                raise CliError(f"the bench worker exited with {proc.returncode}")
            if time.monotonic() > ready_by:
                raise CliError(f"the bench worker was not ready within {READY_TIMEOUT:.0f} s")
            time.sleep(0.05)
        state = RobotState(sc.start[0], sc.start[1], sc.start_yaw)
        if not args.observers:
            _say(f"{n_cycles} poses at {rate:g} Hz over {duration:g} s")
            state = loop.measure(bus, topics, state, 0, n_cycles, period)
            phases.append(loop.result([(0, n_cycles)], period))
        else:
            # Side by side: blocks alone and observed in turn, so that what else the machine
            # does weighs on both alike; the observers start and stop between blocks.
            blocks = max(1, int(args.blocks))
            per = max(1, n_cycles // blocks)
            ends = [endpoint(base + 2 + i) for i in range(len(OBSERVERS))]
            alone: list[tuple[int, int]] = []
            seen: list[tuple[int, int]] = []
            first = 0
            for b in range(blocks):
                _say(f"block {b + 1}/{blocks}: {per} poses alone")
                state = loop.measure(bus, topics, state, first, per, period)
                alone.append((first, per))
                first += per
                observers = start_observers(Path(args.observers_dir), robot, mine, theirs, ends)
                wait_observers(bus, topics, observers)
                _say(f"block {b + 1}/{blocks}: {per} poses with {', '.join(OBSERVERS)}")
                state = loop.measure(bus, topics, state, first, per, period)
                seen.append((first, per))
                first += per
                for p in observers:
                    stop(p)
                observers = []
            phases.append(loop.result(alone, period))
            phases.append(loop.result(seen, period))
    finally:
        bus.close()
        for p in [*observers, *([proc] if proc is not None else [])]:
            stop(p)
    doc: dict[str, Any] = {
        "processes": 2,
        "rate_hz": rate,
        "duration_s": duration,
        **phases[0],
    }
    if args.observers:
        with_obs = phases[1]
        doc["with_observers"] = {"observers": list(OBSERVERS), **with_obs}
        doc["worse_p99"] = round(
            with_obs["pose_to_cmd_ms"]["p99"] / phases[0]["pose_to_cmd_ms"]["p99"] - 1.0, 4
        )
        doc["worse_median"] = round(
            with_obs["pose_to_cmd_ms"]["median"] / phases[0]["pose_to_cmd_ms"]["median"] - 1.0, 4
        )
    if args.json:
        sys.stdout.write(json.dumps(doc) + "\n")
    else:
        for name, ph in [("alone", phases[0]), *([("observed", phases[1])] * bool(args.observers))]:
            m = ph["pose_to_cmd_ms"]
            print(
                f"{name}: pose -> cmd_vel over Zenoh, 2 processes, {rate:g} Hz for {duration:g} s:"
                f" median {m['median']:.3f} ms, p99 {m['p99']:.3f} ms, max {m['max']:.3f} ms;"
                f" {100 * ph['late_fraction']:.3f}% late (> {1e3 * period:.1f} ms),"
                f" {ph['lost']} lost"
            )
    return 0


OBSERVERS = ("recorder", "rerun_sink")  # what --observers runs beside the loop


class Loop:
    """The pose -> command loop's bookkeeping: when each pose went out, when its command came."""

    def __init__(self) -> None:
        self.sent: dict[int, float] = {}
        self.latency: dict[int, float] = {}
        self.lock = threading.Lock()
        self.cmd = [0.0, 0.0]

    def on_cmd(self, msg: Twist) -> None:
        now = time.perf_counter()
        with self.lock:
            t = self.sent.get(msg.header.seq)
            if t is not None and msg.header.seq not in self.latency:
                self.latency[msg.header.seq] = now - t
            self.cmd[0], self.cmd[1] = msg.v, msg.w

    def measure(
        self,
        bus: ZenohBus,
        topics: Topics,
        state: RobotState,
        first: int,
        n_cycles: int,
        period: float,
    ) -> RobotState:
        """Poses ``first`` .. ``first + n_cycles - 1`` at ``period``; the robot's state after."""
        params = RobotParams()  # the stack's default robot profile
        t0 = time.perf_counter()
        last_report = t0
        for k in range(n_cycles):
            i = first + k
            due = t0 + k * period
            delay = due - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            if i > 0:
                with self.lock:
                    v, w = self.cmd
                state = step(state, v, w, period, params)
            msg = PoseStamped(Header(i * period, i), Pose2D(state.x, state.y, state.yaw))
            with self.lock:
                self.sent[i] = time.perf_counter()
            bus.publish(topics.pose, msg)
            now = time.perf_counter()
            if now - last_report >= 5.0:
                last_report = now
                with self.lock:
                    done = sorted(v for s, v in self.latency.items() if s >= first)
                med = 1e3 * statistics.median(done) if done else math.nan
                _say(f"{k + 1}/{n_cycles} poses, {len(done)} commands, median {med:.2f} ms")
        time.sleep(DRAIN)
        return state

    def result(self, ranges: list[tuple[int, int]], period: float) -> dict[str, Any]:
        """The figures over the poses of ``ranges`` ((first seq, count) each)."""
        n_cycles = sum(n for _, n in ranges)
        with self.lock:
            lat_ms = sorted(
                1e3 * v for s, v in self.latency.items() if any(a <= s < a + n for a, n in ranges)
            )
        if not lat_ms:
            raise CliError("no command came back from the bench worker")
        lost = n_cycles - len(lat_ms)
        late = sum(1 for v in lat_ms if v > 1e3 * period) + lost
        return {
            "cycles": n_cycles,
            "lost": lost,
            "pose_to_cmd_ms": {
                "median": round(statistics.median(lat_ms), 4),
                "p99": round(percentile(lat_ms, 0.99), 4),
                "max": round(lat_ms[-1], 4),
            },
            "late_fraction": round(late / n_cycles, 6),
        }


def start_observers(
    folder: Path, robot: str, mine: str, theirs: str, ends: list[str]
) -> list[subprocess.Popen[bytes]]:
    """Each observer as the stack runs it, joined to the bench's two peers."""
    import yaml

    folder.mkdir(parents=True, exist_ok=True)
    cfg = folder / "observers.yaml"
    doc = {
        "namespace": robot,
        "time_base": "wall",
        "services": list(OBSERVERS),
        "robot": {},
        "recorder": {"out": str(folder / "bench.mcap")},
        "rerun_sink": {"rrd": str(folder / "bench.rrd")},
    }
    cfg.write_text(yaml.safe_dump(doc))
    procs = []
    for name, own in zip(OBSERVERS, ends, strict=True):
        argv = [sys.executable, "-m", f"services.{name}", "--config", str(cfg)]
        argv += ["--listen", own, "--connect", mine, "--connect", theirs, "--peer", name]
        log = (folder / f"{name}.log").open("ab")
        # its own session, as `zennav up` starts a service: with the kernel's autogroups the
        # session decides the CPU share, so sharing this one would measure another stack
        procs.append(
            subprocess.Popen(
                argv, stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True
            )
        )
        log.close()
    return procs


def wait_observers(bus: ZenohBus, topics: Topics, procs: list[subprocess.Popen[bytes]]) -> None:
    """Until every observer is ready (its subscriptions are declared before that)."""
    from common.messages import ServiceStatus

    ready: set[str] = set()
    lock = threading.Lock()

    def on_status(msg: ServiceStatus) -> None:
        if msg.state == "ready":
            with lock:
                ready.add(msg.name)

    sub = bus.subscribe(topics.status_all, ServiceStatus, on_status)
    try:
        end = time.monotonic() + READY_TIMEOUT
        while True:
            with lock:
                if ready >= set(OBSERVERS):
                    return
            for p in procs:
                if p.poll() is not None:
                    raise CliError(f"an observer exited with {p.returncode}")
            if time.monotonic() > end:
                raise CliError(f"the observers were not ready within {READY_TIMEOUT:.0f} s")
            time.sleep(0.05)
    finally:
        sub.undeclare()


# --- process B ---------------------------------------------------------------------------


def worker(argv: list[str] | None = None) -> int:
    """Process B: the real LocalPlanner on every pose, the pose's seq on its Twist."""
    import numpy as np

    from common.clearance import known_map_field
    from common.grid import OccupancyGrid
    from services.global_planner.planner import IMPROVED, GridPlanner
    from services.local_planner.config import ControllerConfig, DwaConfig, Evaluation
    from services.local_planner.controller import LocalPlanner
    from sim.scenario import load_scenario

    p = argparse.ArgumentParser(prog="python -m zennav.lab.bench.bus --worker")
    p.add_argument("--worker", action="store_true")
    p.add_argument("--robot", required=True)
    p.add_argument("--listen", action="append", required=True)
    p.add_argument("--connect", action="append", required=True)
    args = p.parse_args(argv)
    stop = threading.Event()
    wake = threading.Event()

    def on_signal(_signum: int, _frame: object) -> None:
        stop.set()
        wake.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    sc = load_scenario(SCENARIO)
    grid: OccupancyGrid = sc.grid
    # the defaults of the stack's robot profile and of local_planner's section
    robot, dwa, controller = RobotParams(), DwaConfig(), ControllerConfig()
    res = GridPlanner(grid).plan(
        grid.world_to_cell(*sc.start), grid.world_to_cell(*sc.goal), IMPROVED
    )
    targets = [grid.cell_to_world(float(x), float(y)) for x, y in res.key_points][1:]
    targets[-1] = sc.goal
    local = LocalPlanner(robot, known_map_field(grid), Evaluation.IMPROVED, dwa, controller)
    none = np.zeros((0, 2))
    # warm up: the compiled kernels load before we announce
    LocalPlanner(robot, local.known, Evaluation.IMPROVED, dwa).step(
        0.0, RobotState(sc.start[0], sc.start[1], sc.start_yaw), targets[0], none, []
    )
    topics = Topics(args.robot)
    latest: list[PoseStamped | None] = [None]
    lock = threading.Lock()

    def on_pose(msg: PoseStamped) -> None:
        with lock:
            latest[0] = msg
        wake.set()

    bus = ZenohBus.open(args.listen, args.connect, qos=delivery(topics))
    try:
        bus.subscribe(topics.pose, PoseStamped, on_pose)
        bus.announce(topics.alive("bench_worker"))
        k = 0
        v = w = 0.0
        while not stop.is_set():
            wake.wait(0.1)
            wake.clear()
            with lock:
                msg, latest[0] = latest[0], None
            if msg is None:
                continue
            pose = msg.pose
            while k < len(targets) - 1 and math.dist((pose.x, pose.y), targets[k]) <= REACH:
                k += 1
            state = RobotState(pose.x, pose.y, pose.yaw, v, w)
            out = local.step(msg.header.stamp, state, targets[k], none, [])
            v, w = out.v, out.w
            bus.publish(topics.cmd_vel, Twist(Header(msg.header.stamp, msg.header.seq), v, w))
    finally:
        bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(worker())
