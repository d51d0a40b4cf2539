"""A robot-side recorder for the link-fault test (a script, not a test): ``robot_probe.py
CONFIG OUT ENDPOINT...``.

It joins the bus by connecting to ENDPOINT... only (its own host's services: it listens
nowhere, so nothing on the other host reaches it but through them) and appends one JSON line
to OUT for every message it hears, each with ``wall``, this host's monotonic clock [s] (the same
clock as the test's: network namespaces share it) and ``k``, its kind:

- ``clock`` (``t``, sim [s]), ``cmd`` and ``odom`` (``t`` stamp, ``v`` [m/s], ``w`` [rad/s]),
  ``pose`` (``t``, ``x``, ``y`` [m]), ``kp`` (``t``, the sim time when it arrived here, by the
  newest clock heard);
- ``alive`` (``name``, ``alive``); ``status`` (``name``, ``state``, ``detail``) on every change
  (but of an age in the detail); ``outcome`` (``state``) on every change.

It runs until SIGTERM, then closes the bus and exits 0.
"""

from __future__ import annotations

import json
import math
import re
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from common.bus import ZenohBus
from common.messages import Header, KeyPoint, PoseStamped, ServiceStatus, SimOutcome, Twist
from common.stack import load_stack
from common.topics import Topics


def main(config: str, out: str, connect: list[str]) -> int:
    topics = Topics(load_stack(config).config.namespace)
    lock = threading.Lock()
    sim = [-math.inf]  # the newest sim time heard
    seen: dict[str, tuple[str, str]] = {}  # the last status of each service
    outcome = [""]
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with Path(out).open("a", buffering=1) as f:

        def write(kind: str, **fields: Any) -> None:
            line = json.dumps({"k": kind, "wall": time.monotonic(), **fields})
            with lock:
                f.write(line + "\n")

        def on_clock(h: Header) -> None:
            sim[0] = h.stamp
            write("clock", t=h.stamp)

        def on_status(s: ServiceStatus) -> None:
            gist = (s.state, re.sub(r"[0-9.]+ s\b", "N s", s.detail))  # not every new age
            if seen.get(s.name) != gist:
                seen[s.name] = gist
                write("status", name=s.name, state=s.state, detail=s.detail)

        def on_outcome(o: SimOutcome) -> None:
            if o.state != outcome[0]:
                outcome[0] = o.state
                write("outcome", state=str(o.state), t=o.header.stamp)

        def on_alive(key: str, alive: bool) -> None:
            write("alive", name=topics.service_of(key), alive=alive)

        with ZenohBus.open([], connect) as bus:
            bus.subscribe(topics.clock, Header, on_clock)
            bus.subscribe(
                topics.cmd_vel, Twist, lambda m: write("cmd", t=m.header.stamp, v=m.v, w=m.w)
            )
            bus.subscribe(
                topics.odom, Twist, lambda m: write("odom", t=m.header.stamp, v=m.v, w=m.w)
            )
            bus.subscribe(
                topics.pose,
                PoseStamped,
                lambda m: write("pose", t=m.header.stamp, x=m.pose.x, y=m.pose.y),
            )
            bus.subscribe(topics.keypoint, KeyPoint, lambda m: write("kp", t=sim[0]))
            bus.subscribe(topics.status_all, ServiceStatus, on_status)
            bus.subscribe(topics.sim_outcome, SimOutcome, on_outcome)
            bus.watch_alive(topics.alive_prefix, on_alive)
            write("up")
            stop.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2], sys.argv[3:]))
