"""A goal sender for the two-host test (a script, not a test): ``stack_goal.py CONFIG X Y``.

It joins the mesh as the config's ``up`` endpoint, waits until every service of the stack
reports ready, sends the goal and waits for the world sim's verdict; it prints one JSON line
{"state", "time_s", "ready"} and exits 0 when the robot reached the goal, 1 otherwise.
"""

from __future__ import annotations

import json
import sys
import threading
import time

from common.bus import ZenohBus
from common.messages import Goal, Header, ServiceStatus, SimOutcome
from common.stack import UP, load_stack, mesh
from common.topics import Topics

TIMEOUT = 600.0  # [s] wall, for the whole run; only reached on failure


def main(config: str, x: float, y: float) -> int:
    loaded = load_stack(config)
    cfg = loaded.config
    topics = Topics(cfg.namespace)
    listen, connect = mesh(cfg.endpoints, UP)
    ready: dict[str, str] = {}
    outcome: list[SimOutcome] = []
    lock = threading.Lock()

    def on_status(msg: ServiceStatus) -> None:
        with lock:
            ready[msg.name] = msg.state

    def on_outcome(msg: SimOutcome) -> None:
        with lock:
            outcome[:] = [msg]

    with ZenohBus.open(listen, connect, config_file=loaded.zenoh_config_for(UP)) as bus:
        bus.subscribe(topics.status_all, ServiceStatus, on_status)
        bus.subscribe(topics.sim_outcome, SimOutcome, on_outcome)
        deadline = time.monotonic() + TIMEOUT
        want = set(cfg.stack_services)
        while time.monotonic() < deadline:
            with lock:
                if all(ready.get(s) == "ready" for s in want):
                    break
            time.sleep(0.05)
        else:
            print(json.dumps({"state": "not ready", "time_s": 0.0, "ready": ready}))
            return 1
        bus.publish(topics.goal, Goal(Header(0.0, 1), x, y, None, 7))
        state, t = "?", 0.0
        while time.monotonic() < deadline:
            with lock:
                last = outcome[0] if outcome else None
            if last is not None:
                state, t = last.state, last.header.stamp
                if state in ("reached", "collision", "timeout"):
                    break
            time.sleep(0.05)
        print(json.dumps({"state": state, "time_s": t, "ready": ready}))
        return 0 if state == "reached" else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3])))
