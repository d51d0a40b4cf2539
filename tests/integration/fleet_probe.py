"""A fleet listener for the router test (a script, not a test): ``fleet_probe.py ROUTER OUT
ROBOT...``.

It joins the bus as a client of the Zenoh router at ROUTER only and appends one JSON line to
OUT for what it hears of each ROBOT, each with ``wall``, this host's monotonic clock [s] (the
test's: network namespaces share it), ``k``, its kind, and ``robot``:

- ``peers`` (``ids``): a TrackedObstacles of that robot's world holding other robots (ids >=
  services.world_sim.node.PEER_ID), on every change of the set;
- ``pose`` (``t`` stamp, ``x``, ``y`` [m]);
- ``outcome`` (``state``) on every change.

It runs until SIGTERM, then closes the bus and exits 0.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from common.bus import ZenohBus
from common.messages import PoseStamped, SimOutcome, TrackedObstacles
from common.topics import Topics
from services.world_sim.node import PEER_ID


def main(router: str, out: str, robots: list[str]) -> int:
    lock = threading.Lock()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with Path(out).open("a", buffering=1) as f:

        def write(kind: str, robot: str, **fields: Any) -> None:
            line = json.dumps({"k": kind, "wall": time.monotonic(), "robot": robot, **fields})
            with lock:
                f.write(line + "\n")

        def follow(bus: ZenohBus, robot: str) -> None:
            tp = Topics(robot)
            last: dict[str, Any] = {"peers": (), "state": ""}

            def on_obstacles(m: TrackedObstacles) -> None:
                ids = tuple(sorted(o.id for o in m.obstacles if o.id >= PEER_ID))
                if ids != last["peers"]:
                    last["peers"] = ids
                    write("peers", robot, ids=list(ids))

            def on_pose(m: PoseStamped) -> None:
                write("pose", robot, t=m.header.stamp, x=m.pose.x, y=m.pose.y)

            def on_outcome(m: SimOutcome) -> None:
                if str(m.state) != last["state"]:
                    last["state"] = str(m.state)
                    write("outcome", robot, state=str(m.state))

            bus.subscribe(tp.obstacles, TrackedObstacles, on_obstacles)
            bus.subscribe(tp.pose, PoseStamped, on_pose)
            bus.subscribe(tp.sim_outcome, SimOutcome, on_outcome)

        with ZenohBus.open([], [router], "client") as bus:
            for robot in robots:
                follow(bus, robot)
            write("up", "")
            stop.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2], sys.argv[3:]))
