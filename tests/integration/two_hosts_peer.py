"""A Zenoh peer for test_two_hosts.py, run inside a network namespace (not a test itself).

    two_hosts_peer.py sub ENDPOINT OUT READY  listen on ENDPOINT; append every pose received
                                              on Topics(ROBOT).pose to OUT as one JSON line;
                                              create READY once subscribed
    two_hosts_peer.py pub ENDPOINT            connect to ENDPOINT; once a subscriber matches,
                                              publish pose(seq) for seq = 0, 1, ... at 50 Hz

Both run until SIGTERM, then close the bus and exit 0.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from pathlib import Path

from common.bus import ZenohBus
from common.messages import Header, Pose2D, PoseStamped
from common.topics import Topics

ROBOT = "robot0"
PERIOD = 0.02  # [s] between publications
MATCH_TIMEOUT = 30.0  # [s] for the publisher to see the subscriber; only reached on failure


def pose(seq: int) -> PoseStamped:
    """What the publisher sends as message ``seq`` (test_two_hosts.py restates the rule)."""
    return PoseStamped(Header(100.0 + 0.5 * seq, seq), Pose2D(1.0 + seq, -2.0 * seq, 0.25))


def as_json(msg: PoseStamped) -> str:
    p = msg.pose
    return json.dumps({"stamp": msg.header.stamp, "seq": msg.header.seq, "pose": [p.x, p.y, p.yaw]})


def main(argv: list[str]) -> int:
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    key = Topics(ROBOT).pose
    role, endpoint, *rest = argv
    if role == "sub":
        out, ready = (Path(p) for p in rest)
        with ZenohBus.open([endpoint], []) as bus, out.open("a") as f:

            def record(msg: PoseStamped) -> None:
                f.write(as_json(msg) + "\n")
                f.flush()  # the test reads the file while we run

            bus.subscribe(key, PoseStamped, record)
            ready.touch()
            while not stop.wait(0.1):  # a short wait: the signal handler runs between waits
                pass
        return 0
    if role == "pub":
        with ZenohBus.open([], [endpoint]) as bus:
            deadline = time.monotonic() + MATCH_TIMEOUT
            while not bus.has_subscribers(key):
                if stop.wait(0.01):
                    return 0
                if time.monotonic() > deadline:
                    print(f"no subscriber of {key} within {MATCH_TIMEOUT} s", file=sys.stderr)
                    return 1
            seq = 0
            while not stop.is_set():
                bus.publish(key, pose(seq))
                seq += 1
                stop.wait(PERIOD)
        return 0
    print(f"unknown role {role!r}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
