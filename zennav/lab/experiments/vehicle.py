"""`zennav experiment vehicle`: how a MAVLink rover really answers a velocity command.

It takes the vehicle as the bridge does (services/mavlink_bridge: the same core, the same
start-up, GUIDED and armed), then drives a plan of steps, each held for a while: a speed
step from rest, turns at full yaw rate at two speeds (the turning radius), a smaller yaw-rate
step, and a stop. Commands go at the bridge's command rate; every LOCAL_POSITION_NED is
recorded with the yaw and yaw rate of the newest ATTITUDE, on one monotonic clock.

For each step it reports, from the recorded response (:func:`analyse`):

- the steady state (mean over the step's last ``SETTLE`` s) of speed [m/s] and yaw rate
  [rad/s], and for a turn the turning radius v / |w| [m];
- the dead time (first 10% of the change) and the 63% rise time [s] of the quantity the
  step changed, and its overshoot [%] past the steady state.

``--json`` prints them; ``--out DIR`` writes response.json (the samples too) and
response.png (command against response over time). Against ArduPilot's Rover SITL this is
where the car's turning radius and acceleration of configs/sitl.yaml come from; against the
emulator (sim/rover_emulator.py) it is how the two are compared (tests/integration).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.kinematics import RobotParams
from services.mavlink_bridge import core as c
from services.mavlink_bridge.config import MavlinkBridgeConfig
from services.mavlink_bridge.link import LinkError, MavLink, open_transport
from services.mavlink_bridge.node import encode, feed, status_text
from zennav.errors import CliError
from zennav.figure import save

READY_TIMEOUT = 180.0  # [s] for the vehicle to be GUIDED and armed (a SITL takes ~45 s)
SETTLE = 1.5  # [s] at the end of a step over which the steady state is taken
TICK = 0.01  # [s] longest read wait

# (name, duration [s], v [m/s], w [rad/s] CCW): what `zennav experiment vehicle` drives.
PLAN: tuple[tuple[str, float, float, float], ...] = (
    ("rest", 3.0, 0.0, 0.0),
    ("speed step 1 m/s", 6.0, 1.0, 0.0),
    ("full turn at 1 m/s", 8.0, 1.0, 1.5),
    ("straight", 4.0, 1.0, 0.0),
    ("yaw-rate step 0.3 rad/s", 6.0, 1.0, 0.3),
    ("stop", 4.0, 0.0, 0.0),
    ("speed step 0.5 m/s", 5.0, 0.5, 0.0),
    ("full turn at 0.5 m/s", 8.0, 0.5, 1.5),
    ("stop again", 4.0, 0.0, 0.0),
)


@dataclass(frozen=True)
class Sample:
    t: float  # [s] since the plan started
    x: float  # [m] ENU, from the EKF origin
    y: float  # [m]
    yaw: float  # [rad] ENU
    v: float  # [m/s] forward
    w: float  # [rad/s] CCW
    v_cmd: float  # [m/s] the command in force
    w_cmd: float  # [rad/s]


@dataclass(frozen=True)
class StepResult:
    name: str
    start: float  # [s]
    duration: float  # [s]
    v_cmd: float  # [m/s]
    w_cmd: float  # [rad/s]
    v: float  # [m/s] steady state
    w: float  # [rad/s] steady state
    radius: float | None  # [m] v / |w| in a turn, else None
    changed: str  # "v", "w" or "" (what the step changed)
    dead_time: float | None  # [s] to 10% of the change
    rise_time: float | None  # [s] to 63% of the change
    overshoot: float | None  # [%] of the change, past the steady state


def _crossing(t: np.ndarray, y: np.ndarray, level: float, rising: bool) -> float | None:
    hit = np.nonzero(y >= level if rising else y <= level)[0]
    return float(t[hit[0]]) if hit.size else None


def analyse(
    samples: list[Sample], plan: tuple[tuple[str, float, float, float], ...]
) -> list[StepResult]:
    """Each step's steady state and the response of what it changed (see the module doc)."""
    t = np.array([s.t for s in samples])
    v = np.array([s.v for s in samples])
    w = np.array([s.w for s in samples])
    out: list[StepResult] = []
    start = 0.0
    prev_v = prev_w = 0.0  # the steady state before the step
    for name, duration, v_cmd, w_cmd in plan:
        end = start + duration
        inside = (t >= start) & (t < end)
        settled = inside & (t >= end - SETTLE)
        vs = float(v[settled].mean()) if settled.any() else math.nan
        ws = float(w[settled].mean()) if settled.any() else math.nan
        radius = abs(vs / ws) if abs(ws) > 0.05 else None
        changed = ""
        if abs(vs - prev_v) > 0.1:
            changed, series, before, after = "v", v, prev_v, vs
        elif abs(ws - prev_w) > 0.05:
            changed, series, before, after = "w", w, prev_w, ws
        dead = rise = over = None
        if changed:
            tt, yy = t[inside] - start, series[inside]
            rising = after > before
            step = after - before
            dead = _crossing(tt, yy, before + 0.1 * step, rising)
            rise = _crossing(tt, yy, before + 0.63 * step, rising)
            peak = float(yy.max() if rising else yy.min())
            over = round(max(0.0, (peak - after) / step * 100.0), 1)
        out.append(
            StepResult(
                name,
                start,
                duration,
                v_cmd,
                w_cmd,
                round(vs, 3),
                round(ws, 3),
                None if radius is None else round(radius, 3),
                changed,
                dead,
                rise,
                over,
            )
        )
        prev_v, prev_w = vs, ws
        start = end
    return out


def _say(text: str) -> None:
    sys.stderr.write(f"zennav experiment vehicle: {text}\n")
    sys.stderr.flush()


@dataclass(frozen=True)
class Event:
    """The start-up as the bridge saw it: a stage begun, or words from the vehicle."""

    t: float  # [s] since the link opened
    stage: str  # the bridge's Stage then: no_link, booting, mode, arming, driving, ...
    said: str  # the vehicle's STATUSTEXT, or "" for the stage's start


def drive(
    connection: str,
    plan: tuple[tuple[str, float, float, float], ...] = PLAN,
    robot: RobotParams | None = None,
    ready_timeout: float = READY_TIMEOUT,
    timeline: list[Event] | None = None,
) -> list[Sample]:
    """Take the vehicle at ``connection`` as the bridge does, drive ``plan``, and return what
    it did; ``timeline`` gets each stage of the start-up as it began. The command is not
    clamped below the profile's limits: ``robot`` (default: a profile wide enough for every
    step of the plan) only bounds it."""
    cfg = MavlinkBridgeConfig(connection=connection, arm=True)
    prof = robot or RobotParams(max_speed=3.0, min_speed=-1.0, max_yaw_rate=3.0)
    core = c.BridgeCore(cfg.settings(), prof)
    # A vehicle still starting (a SITL launched a moment ago) is waited for, as the bridge
    # waits for it, up to ready_timeout.
    deadline = time.monotonic() + ready_timeout
    while True:
        try:
            transport = open_transport(connection, cfg.baud)
            break
        except LinkError as exc:
            if time.monotonic() > deadline:
                raise CliError(f"cannot open {connection}: {exc}") from None
            time.sleep(0.2)
    link = MavLink(transport, cfg.source_system, cfg.source_component)
    t0 = time.monotonic()
    core.on_link(True, t0)
    samples: list[Sample] = []
    cmd = (0.0, 0.0)
    started: float | None = None
    last_say = -math.inf
    last_stage = ""
    try:
        while True:
            for msg in link.receive(TICK):
                at = time.monotonic()
                pose = feed(core, msg, at, cfg.target_system, cfg.target_component)
                if timeline is not None and msg.get_type() == "STATUSTEXT":
                    timeline.append(
                        Event(round(at - t0, 3), core.stage(at).value, status_text(msg))
                    )
                if pose is not None and started is not None:  # ENU: the default placement
                    samples.append(
                        Sample(at - started, pose.x, pose.y, pose.yaw, pose.v, pose.w, *cmd)
                    )
            now = time.monotonic()
            stage = core.stage(now)
            if timeline is not None and stage.value != last_stage:
                timeline.append(Event(round(now - t0, 3), stage.value, ""))
            last_stage = stage.value
            if started is None:
                if stage is c.Stage.DRIVING and core.local is not None:
                    started = now
                    _say(f"GUIDED and armed after {now - t0:.1f} s: driving the plan")
                elif now - t0 > ready_timeout:
                    why = "; ".join(core.preflight(now))
                    raise CliError(
                        f"the vehicle is not GUIDED and armed after {ready_timeout:g} s: {why}"
                    )
                elif now - last_say >= 5.0:
                    last_say = now
                    _say("waiting for the vehicle: " + "; ".join(core.preflight(now)))
            else:
                elapsed, cmd = now - started, (0.0, 0.0)
                t_end = 0.0
                for _, duration, v, w in plan:
                    t_end += duration
                    if elapsed < t_end:
                        cmd = (v, w)
                        break
                else:
                    return samples
                core.on_command(*cmd, now)
            boot_ms = int((now - t0) * 1000) & 0xFFFFFFFF
            for action in core.due(now):
                link.send(
                    encode(link.mav, action, cfg.target_system, cfg.target_component, boot_ms)
                )
    finally:
        link.close()


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "vehicle", help="a MAVLink rover's answer to speed and yaw-rate steps (turning radius)"
    )
    p.add_argument("--connection", default="tcp:127.0.0.1:5760", help="the vehicle's MAVLink")
    p.add_argument("--json", action="store_true", help="print the results as one JSON line")
    p.add_argument("--out", type=Path, help="write response.json and response.png here")
    p.add_argument(
        "--steps",
        type=int,
        default=len(PLAN),
        choices=range(1, len(PLAN) + 1),
        metavar=f"1..{len(PLAN)}",
        help="drive only the plan's first N steps",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    plan = PLAN[: args.steps]
    timeline: list[Event] = []
    samples = drive(args.connection, plan, timeline=timeline)
    if not samples:
        raise CliError(f"{args.connection}: no LOCAL_POSITION_NED while driving the plan")
    for e in timeline:
        _say(f"{e.t:7.2f} s  {e.stage}" + (f"  the vehicle: {e.said}" if e.said else ""))
    steps = analyse(samples, plan)
    for s in steps:
        extra = f"  R {s.radius:.2f} m" if s.radius is not None else ""
        if s.changed:
            extra += (
                f"  {s.changed}: dead {s.dead_time} s, 63% at {s.rise_time} s, "
                f"overshoot {s.overshoot}%"
            )
        _say(f"{s.name:>24}: v {s.v:5.2f} m/s  w {s.w:5.2f} rad/s{extra}")
    doc = {
        "connection": args.connection,
        "timeline": [asdict(e) for e in timeline],
        "steps": [asdict(s) for s in steps],
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        full = doc | {"samples": [asdict(s) for s in samples]}
        (args.out / "response.json").write_text(json.dumps(full) + "\n")
        draw_response(args.out / "response.png", samples, args.connection)
        _say(f"wrote {args.out / 'response.json'} and {args.out / 'response.png'}")
    if args.json:
        print(json.dumps(doc))
    return 0


def draw_response(out: Path, samples: list[Sample], title: str) -> None:
    """Speed and yaw rate against their commands, over the plan."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [s.t for s in samples]
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    a.plot(t, [s.v_cmd for s in samples], "k--", lw=1, label="command")
    a.plot(t, [s.v for s in samples], lw=1.5, label="vehicle")
    a.set_ylabel("speed [m/s]")
    a.legend(loc="upper right")
    b.plot(t, [s.w_cmd for s in samples], "k--", lw=1, label="command")
    b.plot(t, [s.w for s in samples], lw=1.5, color="tab:orange", label="vehicle")
    b.set_ylabel("yaw rate [rad/s] CCW")
    b.set_xlabel("t [s]")
    b.legend(loc="upper right")
    fig.suptitle(f"step response: {title}")
    fig.tight_layout()
    save(fig, out, 110)
