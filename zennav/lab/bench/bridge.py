"""`zennav bench bridge`: the MAVLink bridge's latency and command rate against the emulator.

The rover emulator (sim/rover_emulator.py) runs in this process on a loopback TCP port, the
real bridge (``python -m services.mavlink_bridge``) in its own, and this process joins the
bridge's Zenoh mesh. Once the vehicle is GUIDED and armed it publishes a velocity command at
20 Hz (a circle, so that every position differs) for ``--duration`` s, and measures:

- vehicle message -> pose on the bus: from the emulator's send of a LOCAL_POSITION_NED to the
  receipt here of the PoseStamped the bridge made of it (one clock; matched by the position
  itself, which the bridge passes through unchanged with the map origin at 0 and heading 0:
  x = east, y = north, exactly the float32 values sent);
- the command rate's jitter: the intervals between SET_POSITION_TARGET_LOCAL_NED arrivals at
  the emulator, against the period 1/command_rate.

With ``--vehicle CONNECTION --tap CONNECTION`` the bridge drives a real vehicle or a SITL
instead (ArduPilot's Rover SITL: ``--vehicle tcp:127.0.0.1:5760 --tap tcp:127.0.0.1:5762``):
the tap, a second client on another of its serial ports, asks for LOCAL_POSITION_NED at the
same rate, and when it hears each stands in for when the vehicle sent it (both ports are
written in the same scheduler pass). A vehicle does not say when a target arrived, so the
command figures are null there.

Progress goes to stderr; ``--json`` prints {"vehicle", "processes", "duration_s",
"telemetry_rate_hz", "command_rate_hz", "poses", "matched", "vehicle_to_pose_ms":
{"median", "p99", "max"}, "command_interval_ms": {"median", "p99", "max"},
"command_jitter_ms": {"p99", "max"}}.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import yaml

from common.bus import ZenohBus
from common.messages import Header, PoseStamped, Twist, VehicleStatus
from common.node import delivery
from common.stack import UP, endpoint, free_port_base, mesh
from common.topics import Topics
from services.mavlink_bridge import protocol as p
from services.mavlink_bridge.core import RequestInterval
from services.mavlink_bridge.link import LinkError, MavLink, open_transport
from services.mavlink_bridge.node import encode
from sim.rover_emulator import EmulatorConfig, EmulatorServer, RoverModel
from zennav.errors import CliError
from zennav.lab.bench.process import stop
from zennav.stats import percentile

READY_TIMEOUT = 60.0  # [s] for the bridge to start and the vehicle to be GUIDED and armed
TAP_TIMEOUT = 10.0  # [s] for the tap's port to accept
SITL_READY = 180.0  # [s] the same for a real vehicle or a SITL (which arms ~45 s after boot)
CMD_PERIOD = 0.05  # [s] between the bench's velocity commands


def add_parser(sub: Any) -> None:
    p = sub.add_parser("bridge", help="MAVLink bridge: vehicle message -> pose, command jitter")
    p.add_argument("--duration", type=float, default=20.0, help="[s] measured (default 20)")
    p.add_argument("--telemetry-rate", type=float, default=20.0, help="[Hz] LOCAL_POSITION_NED")
    p.add_argument("--command-rate", type=float, default=10.0, help="[Hz] the bridge's targets")
    p.add_argument(
        "--vehicle",
        metavar="CONNECTION",
        help="a real vehicle or SITL (tcp:HOST:PORT) instead of the emulator; needs --tap",
    )
    p.add_argument(
        "--tap",
        metavar="CONNECTION",
        help="a second MAVLink port of that vehicle (a SITL's SERIAL1, tcp:...:5762): when it"
        " hears each LOCAL_POSITION_NED stands in for when the vehicle sent it",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


class Tap:
    """A second client of the vehicle that notes when each LOCAL_POSITION_NED arrives."""

    def __init__(self, connection: str, rate: float, on_sent: Any) -> None:
        deadline = time.monotonic() + TAP_TIMEOUT  # a vehicle still starting: try again
        while True:
            try:
                self.link = MavLink(open_transport(connection, 115200), 255, 190)
                break
            except LinkError as exc:
                if time.monotonic() > deadline:
                    raise CliError(f"--tap {connection}: {exc}") from None
                time.sleep(0.2)
        self.rate, self.on_sent = rate, on_sent
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="tap", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        mav = self.link.mav
        last = -math.inf
        while not self.stop.is_set():
            now = time.monotonic()
            if now - last >= 1.0:  # stay an active channel, and keep asking for the stream
                last = now
                self.link.send(
                    mav.heartbeat_encode(
                        p.MAV_TYPE_GCS, p.MAV_AUTOPILOT_INVALID, 0, 0, p.MAV_STATE_ACTIVE
                    )
                )
                ask = RequestInterval(p.MSG_LOCAL_POSITION_NED, round(1e6 / self.rate))
                self.link.send(encode(mav, ask, 1, 1, 0))
            try:
                msgs = self.link.receive(0.01)
            except LinkError:
                return
            at = time.monotonic()
            for msg in msgs:
                self.on_sent(msg, at)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=2.0)
        self.link.close()


def _say(text: str) -> None:
    sys.stderr.write(f"zennav bench bridge: {text}\n")
    sys.stderr.flush()


def _f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def _stats(values: list[float]) -> dict[str, float]:
    s = sorted(values)
    return {
        "median": round(statistics.median(s), 4),
        "p99": round(percentile(s, 0.99), 4),
        "max": round(s[-1], 4),
    }


def run(args: argparse.Namespace) -> int:
    duration, tel, cmd_rate = float(args.duration), float(args.telemetry_rate), args.command_rate
    if not (math.isfinite(duration) and duration > 0):
        raise CliError(f"--duration must be > 0 s, got {args.duration}")
    if not (math.isfinite(tel) and 0 < tel <= 500):
        raise CliError(f"--telemetry-rate must be in (0, 500] Hz, got {args.telemetry_rate}")
    if not (math.isfinite(cmd_rate) and 5 <= cmd_rate <= 100):
        raise CliError(f"--command-rate must be in [5, 100] Hz, got {args.command_rate}")
    robot = f"bench-bridge-{os.getpid()}"
    topics = Topics(robot)
    base = free_port_base(3)
    endpoints = {UP: endpoint(base), "mavlink_bridge": endpoint(base + 1)}
    vehicle_port = base + 2

    lock = threading.Lock()
    sent: dict[tuple[float, float], float] = {}  # (east, north) -> when the LPN went out
    received: dict[tuple[float, float], float] = {}  # the same position as a pose, arrival
    targets: list[float] = []  # arrival times of the velocity targets at the vehicle
    measuring = threading.Event()
    statuses: list[VehicleStatus] = []

    def on_sent(msg: Any, at: float) -> None:
        if msg.get_type() == "LOCAL_POSITION_NED" and measuring.is_set():
            with lock:
                sent[(_f32(msg.y), _f32(msg.x))] = at

    def on_received(msg: Any, at: float) -> None:
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and measuring.is_set():
            with lock:
                targets.append(at)

    def on_pose(msg: PoseStamped) -> None:
        at = time.monotonic()
        if measuring.is_set():
            with lock:
                received.setdefault((msg.pose.x, msg.pose.y), at)

    def on_status(msg: VehicleStatus) -> None:
        with lock:
            statuses.append(msg)

    if (args.vehicle is None) != (args.tap is None):
        raise CliError("--vehicle and --tap go together")
    server: EmulatorServer | None = None
    tap: Tap | None = None
    connection = f"tcp:127.0.0.1:{vehicle_port}"
    if args.vehicle is None:
        server = EmulatorServer(
            RoverModel(EmulatorConfig(arm_delay=0.0, origin_delay=0.0)),
            ("127.0.0.1", vehicle_port),
            None,
        )
        server.on_sent, server.on_received = on_sent, on_received
        vehicle = threading.Thread(target=server.run, name="emulator", daemon=True)
        vehicle.start()
    else:
        connection = args.vehicle  # the tap opens once the bridge has: a SITL's SERIAL1
        # listens only after a client took SERIAL0
    proc: subprocess.Popen[bytes] | None = None
    listen, connect = mesh(endpoints, UP)
    bus = ZenohBus.open(listen, connect, qos=delivery(topics))
    with tempfile.TemporaryDirectory(prefix="zennav-bench-bridge-") as tmp:
        cfg = Path(tmp) / "stack.yaml"
        doc = {
            "namespace": robot,
            "time_base": "wall",
            "services": ["mavlink_bridge"],
            "endpoints": endpoints,
            "robot": {},
            "mavlink_bridge": {
                "connection": connection,
                "arm": True,
                "telemetry_rate": tel,
                "command_rate": cmd_rate,
            },
        }
        cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
        try:
            bus.subscribe(topics.pose, PoseStamped, on_pose)
            bus.subscribe(topics.vehicle, VehicleStatus, on_status)
            argv = [sys.executable, "-m", "services.mavlink_bridge", "--config", str(cfg)]
            proc = subprocess.Popen(
                argv, stdin=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
            )
            if args.tap is not None:
                tap = Tap(args.tap, tel, on_sent)
            _say(f"bridge pid {proc.pid}; waiting for a GUIDED, armed vehicle")
            ready_by = time.monotonic() + (READY_TIMEOUT if server is not None else SITL_READY)
            while True:
                with lock:
                    st = statuses[-1] if statuses else None
                if st is not None and st.mode == "GUIDED" and st.armed and not st.preflight:
                    break
                if proc.poll() is not None:
                    raise CliError(f"the bridge exited with {proc.returncode}")
                if time.monotonic() > ready_by:
                    why = st.preflight if st is not None else "no vehicle status"
                    raise CliError(f"the vehicle was not ready in time: {why}")
                time.sleep(0.05)
            _say(f"commanding a circle for {duration:g} s")
            measuring.set()
            t0 = time.monotonic()
            i = 0
            while time.monotonic() - t0 < duration:
                i += 1
                bus.publish(topics.cmd_vel, Twist(Header(time.monotonic(), i), 0.5, 0.3))
                due = t0 + i * CMD_PERIOD
                time.sleep(max(0.0, due - time.monotonic()))
            measuring.clear()
            time.sleep(0.2)  # the last poses on their way
        finally:
            bus.close()
            if proc is not None:
                stop(proc)
            if server is not None:
                server.stop = True
                vehicle.join(timeout=2.0)
                server.close()
            if tap is not None:
                tap.close()
    with lock:
        lat_ms = [1e3 * (received[k] - sent[k]) for k in received if k in sent]
        arrivals = list(targets)
        n_poses = len(received)
    if not lat_ms:
        raise CliError(
            f"no pose on the bus matched a LOCAL_POSITION_NED the vehicle sent ({n_poses} "
            f"poses, {len(sent)} vehicle positions)"
        )
    intervals = [1e3 * (b - a) for a, b in itertools.pairwise(arrivals)]
    if not intervals and server is not None:
        raise CliError("no velocity targets reached the vehicle")
    period_ms = 1e3 / cmd_rate
    jitter = sorted(abs(x - period_ms) for x in intervals)
    out: dict[str, Any] = {
        "vehicle": "emulator" if server is not None else args.vehicle,
        "processes": 2,
        "duration_s": duration,
        "telemetry_rate_hz": tel,
        "command_rate_hz": cmd_rate,
        "poses": n_poses,
        "matched": len(lat_ms),
        "vehicle_to_pose_ms": _stats(lat_ms),
        # a real vehicle does not say when a target arrived: measured at the emulator only
        "command_interval_ms": _stats(intervals) if intervals else None,
        "command_jitter_ms": {
            "p99": round(percentile(jitter, 0.99), 4),
            "max": round(jitter[-1], 4),
        }
        if jitter
        else None,
    }
    if args.json:
        sys.stdout.write(json.dumps(out) + "\n")
    else:
        lat, j = out["vehicle_to_pose_ms"], out["command_jitter_ms"]
        commands = "commands: not observable at a real vehicle"
        if j is not None:
            commands = (
                f"commands at {cmd_rate:g} Hz: interval median "
                f"{out['command_interval_ms']['median']:.2f} ms, jitter p99 {j['p99']:.2f} ms, "
                f"max {j['max']:.2f} ms"
            )
        print(
            f"vehicle LOCAL_POSITION_NED -> pose on the bus ({out['matched']} matched): median "
            f"{lat['median']:.3f} ms, p99 {lat['p99']:.3f} ms, max {lat['max']:.3f} ms; "
            f"{commands}"
        )
    return 0
