"""`zennav goal X Y`: send a Goal (world ENU metres) to a running stack.

It joins the stack's bus as `zennav status` does (the runtime file `zennav up` writes, or
``--connect``), waits until the keypoint_manager (which holds the goal) is on the bus and the
goal key has a subscriber, and publishes a Goal with a fresh random id. The goal's GoalStatus
messages carry that id back; while none has come, it asks for the served goal status and sends
the goal again if the holder does not have it (zennav/goal_client.py: under the same id, or a
new one to a holder that restarted).

Without --wait it reports the planner's answer: the first status past ``accepted`` (with the
global planner's PlanResult for the goal when one was heard) on stdout, exit 0 (``aborted``:
exit 1). With --wait it follows the goal to its end, with progress on stderr once a second
(the sim's distance to the goal when a world_sim runs, else the key point's remaining path
length): ``succeeded`` exit 0; ``aborted`` exit 1 with the reason; replaced by another client's
goal, or not over within --timeout, exit 1. No stack seen: one line on stderr, exit 1.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

from common.messages import PlanResult, PlanStatus
from zennav.errors import CliError
from zennav.goal_client import GOAL_HOLDER, GoalClient, Heard, Resent, listen
from zennav.status_cmd import NO_STACK, add_client, open_client, stack_endpoints, topics_of

RESEND = 1.0  # [s] no status of the goal this long: is it at the holder? else again
PROGRESS = 1.0  # [s] between progress lines (--wait)
PLAN_GRACE = 0.5  # [s] after "active", for the planner's PlanResult (it follows the Path)
TIMEOUT = 10.0  # [s] default --timeout: the stack and the planner's answer
WAIT_TIMEOUT = 300.0  # [s] default --timeout with --wait: the whole goal


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "goal",
        help="send a goal to a running stack",
        description=(
            "Publish a Goal (world ENU metres) with a fresh id and report its status; "
            "--wait follows it until it succeeded (exit 0) or was aborted (exit 1)."
        ),
    )
    p.add_argument("x", type=float, help="[m] ENU east")
    p.add_argument("y", type=float, help="[m] ENU north")
    p.add_argument("--yaw", type=float, default=None, help="[rad] final heading (default: free)")
    add_client(p)
    p.add_argument("--wait", action="store_true", help="until the goal succeeded or aborted")
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        help=f"[s] in all (default {TIMEOUT:g}; with --wait {WAIT_TIMEOUT:g})",
    )
    p.set_defaults(func=run_cmd)


def _plan_text(plan: PlanResult | None) -> str:
    if plan is None:
        return ""
    if plan.status is PlanStatus.OK:
        return (
            f": plan ok, {plan.length:.2f} m, {plan.key_points.shape[0]} key points, "
            f"{plan.plan_ms:.1f} ms"
        )
    return f": plan {plan.status}"


def _say(text: str) -> None:
    sys.stderr.write(f"zennav goal: {text}\n")
    sys.stderr.flush()


def run_cmd(args: argparse.Namespace) -> int:
    topics = topics_of(args)
    timeout = args.timeout if args.timeout is not None else WAIT_TIMEOUT if args.wait else TIMEOUT
    if not (math.isfinite(timeout) and timeout > 0):
        raise CliError(f"--timeout must be > 0 s, got {timeout}")
    for name, label in (("x", "x"), ("y", "y"), ("yaw", "--yaw")):
        v = getattr(args, name)
        if v is not None and not math.isfinite(v):
            raise CliError(f"{label} must be a finite number, got {v}")
    endpoints = stack_endpoints(args.robot, args.connect)
    if not endpoints:
        print(NO_STACK, file=sys.stderr)
        return 1
    heard = Heard()
    bus = open_client(endpoints, args)
    try:
        listen(bus, topics, heard)
        end = time.monotonic() + timeout
        while True:
            with heard.lock:
                holder = GOAL_HOLDER in heard.alive
                alive = bool(heard.alive)
            if holder and bus.has_subscribers(topics.goal):
                break
            if time.monotonic() > end:
                print(NO_STACK if not alive else f"no {GOAL_HOLDER} on the bus", file=sys.stderr)
                return 1
            time.sleep(0.05)
        # stamp 0: the services' clocks may be sim time, which this process does not keep
        client = GoalClient(bus, topics, heard, RESEND, lambda: 0.0)
        return _follow(args, client, end, timeout)
    finally:
        bus.close()


def _follow(args: argparse.Namespace, client: GoalClient, end: float, timeout: float) -> int:
    heard = client.heard
    gid = client.send(args.x, args.y, args.yaw)
    yaw = "" if args.yaw is None else f", yaw {args.yaw:g}"
    _say(f"goal {gid} ({args.x:g}, {args.y:g}{yaw}) sent to {client.topics.root}")
    last_state = ""
    last_progress = time.monotonic()
    active_at = math.inf
    while True:
        time.sleep(0.05)
        confirmed = client.confirm()
        if isinstance(confirmed, Resent):
            continue
        now = time.monotonic()
        assert client.goal_id is not None  # sent
        gid = client.goal_id  # a holder that restarted has it under a new one
        st = client.status()
        with heard.lock:
            plan = heard.plans.get(gid)
            kp, outcome = heard.keypoint, heard.outcome
        if st is not None and st.state != last_state:
            last_state = st.state
            active_at = now if st.state == "active" else math.inf
            if args.wait:
                _say(f"goal {gid} {st.state}{_plan_text(plan) if st.state == 'active' else ''}")
        if st is not None and st.state == "aborted":
            print(f"goal {gid} aborted: {st.reason or 'no reason given'}")
            return 1
        if st is not None and st.state == "succeeded":
            print(f"goal {gid} succeeded")
            return 0
        active = st is not None and st.state == "active"
        if not args.wait and active and (plan is not None or now - active_at >= PLAN_GRACE):
            print(f"goal {gid} active{_plan_text(plan)}")
            return 0
        newest = confirmed if confirmed is not None else client.replaced_by()
        if newest is not None:
            print(f"goal {gid} was replaced by goal {newest.id} ({newest.x:g}, {newest.y:g})")
            return 1
        if args.wait and now - last_progress >= PROGRESS:
            last_progress = now
            if outcome is not None:
                where = f"dist {outcome.distance_to_goal:5.2f} m  sim {outcome.state}"
            elif kp is not None:
                where = f"remaining {kp.remaining:5.2f} m  {kp.state}"
            else:
                where = "no progress heard yet"
            _say(f"goal {gid} {st.state if st is not None else 'sent'}  {where}")
        if now > end:
            state = st.state if st is not None else "without a status"
            print(f"goal {gid} still {state} after {timeout:g} s")
            return 1 if args.wait else 0
