"""`zennav goal X Y`: send a Goal (world ENU metres) to a running stack.

It joins the stack's bus as `zennav status` does (the runtime file `zennav up` writes, or
``--connect``), waits until the global planner's token is present and the goal key has a
subscriber, publishes the Goal, and then waits (best effort) for the global planner's
PlanResult for it: an ``ok`` one whose last key point is the goal, or any failure heard after
the goal went out. It prints the result's status on stdout (``no plan result within T s`` if
none came) and exits 0 once the goal was published; 1 if no stack is seen.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from typing import Any

from common.messages import Goal, Header, PlanResult
from zennav.errors import CliError
from zennav.status_cmd import (
    NO_STACK,
    Seen,
    add_common,
    listen,
    open_client,
    stack_endpoints,
    topics_of,
)

PLANNER = "global_planner"
RESEND = 1.0  # [s] the goal again while no plan result has come
MATCH = 1e-6  # [m] an ok result's last key point is the goal itself


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "goal",
        help="send a goal to a running stack",
        description="Publish a Goal (world ENU metres) and report the global planner's result.",
    )
    p.add_argument("x", type=float, help="[m] ENU east")
    p.add_argument("y", type=float, help="[m] ENU north")
    p.add_argument("--yaw", type=float, default=None, help="[rad] final heading (default: free)")
    add_common(p)
    p.add_argument(
        "--timeout", type=float, default=10.0, help="[s] for the stack and the plan (default 10)"
    )
    p.set_defaults(func=run_cmd)


def _matches(msg: PlanResult, x: float, y: float) -> bool:
    if msg.status != "ok":
        return True  # a failure carries no key points; it is the answer to the newest goal
    kps = msg.key_points
    return kps.shape[0] > 0 and math.dist(kps[-1], (x, y)) <= MATCH


def run_cmd(args: argparse.Namespace) -> int:
    topics = topics_of(args)
    if not args.timeout > 0:
        raise CliError(f"--timeout must be > 0 s, got {args.timeout}")
    for name in ("x", "y", "yaw"):
        v = getattr(args, name)
        if v is not None and not math.isfinite(v):
            raise CliError(f"{name} must be a finite number, got {v}")
    endpoints = stack_endpoints(args.robot, args.connect)
    if not endpoints:
        print(NO_STACK, file=sys.stderr)
        return 1
    seen = Seen()
    result: list[PlanResult] = []
    armed = threading.Event()  # set once our goal went out: results before it are not ours
    got = threading.Event()

    def on_plan(msg: PlanResult) -> None:
        if armed.is_set() and not got.is_set() and _matches(msg, args.x, args.y):
            result.append(msg)
            got.set()

    bus = open_client(endpoints)
    try:
        listen(bus, topics, seen)
        bus.subscribe(topics.plan_result, PlanResult, on_plan)
        end = time.monotonic() + args.timeout
        while True:
            with seen.lock:
                planner = PLANNER in seen.alive
            if planner and bus.has_subscribers(topics.goal):
                break
            if time.monotonic() > end:
                print(NO_STACK if not seen.alive else f"no {PLANNER} on the bus", file=sys.stderr)
                return 1
            time.sleep(0.05)
        seq = 0
        while True:
            seq += 1
            armed.set()
            # stamp 0: the services' clocks are sim time, which this process does not keep
            bus.publish(topics.goal, Goal(Header(0.0, seq), args.x, args.y, args.yaw))
            if seq == 1:
                yaw = "" if args.yaw is None else f", yaw {args.yaw:g}"
                print(f"goal ({args.x:g}, {args.y:g}{yaw}) sent to {topics.root}", file=sys.stderr)
            if got.wait(max(0.0, min(RESEND, end - time.monotonic()))):
                break
            if time.monotonic() >= end:
                break
    finally:
        bus.close()
    if not result:
        print(f"no plan result within {args.timeout:g} s")
        return 0
    r = result[0]
    if r.status == "ok":
        print(
            f"plan ok: {r.length:.2f} m, {r.key_points.shape[0]} key points, "
            f"{r.expanded} expanded, {r.plan_ms:.1f} ms"
        )
    else:
        print(f"plan {r.status}: {r.message}")
    return 0
