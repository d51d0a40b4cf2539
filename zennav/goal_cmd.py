"""`zennav goal X Y`: send a Goal (world ENU metres) to a running stack.

It joins the stack's bus as `zennav status` does (the runtime file `zennav up` writes, or
``--connect``), waits until the keypoint_manager (which holds the goal) is on the bus and the
goal key has a subscriber, and publishes a Goal with a fresh random id. The goal's GoalStatus
messages carry that id back; while none has come, it asks for the served goal status and sends
the goal again if the holder does not have it.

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
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from common.bus import ZenohBus
from common.messages import Goal, GoalStatus, Header, KeyPoint, PlanResult, SimOutcome
from common.topics import Topics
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
from zennav.up_cmd import GOAL_HOLDER, new_goal_id

RESEND = 1.0  # [s] no status of the goal this long: is it at the holder? else again
SERVED_TIMEOUT = 0.5  # [s] for the holder's served goal status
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
    add_common(p)
    p.add_argument("--wait", action="store_true", help="until the goal succeeded or aborted")
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        help=f"[s] in all (default {TIMEOUT:g}; with --wait {WAIT_TIMEOUT:g})",
    )
    p.set_defaults(func=run_cmd)


@dataclass
class Heard:
    """The goal's statuses and what shows the robot's progress (guarded by lock)."""

    goal_id: int
    lock: threading.Lock = field(default_factory=threading.Lock)
    status: GoalStatus | None = None  # the newest of our goal
    newest: GoalStatus | None = None  # the newest of any goal
    plan: PlanResult | None = None  # the planner's newest for our goal
    keypoint: KeyPoint | None = None
    outcome: SimOutcome | None = None


def _listen_goal(bus: ZenohBus, topics: Topics, heard: Heard) -> None:
    def on_status(msg: GoalStatus) -> None:
        with heard.lock:
            heard.newest = msg
            if msg.id == heard.goal_id:
                heard.status = msg

    def on_plan(msg: PlanResult) -> None:
        if msg.goal_id == heard.goal_id:
            with heard.lock:
                heard.plan = msg

    def on_keypoint(msg: KeyPoint) -> None:
        with heard.lock:
            heard.keypoint = msg

    def on_outcome(msg: SimOutcome) -> None:
        with heard.lock:
            heard.outcome = msg

    bus.subscribe(topics.goal_status, GoalStatus, on_status)
    bus.subscribe(topics.plan_result, PlanResult, on_plan)
    bus.subscribe(topics.keypoint, KeyPoint, on_keypoint)
    bus.subscribe(topics.sim_outcome, SimOutcome, on_outcome)


def _plan_text(plan: PlanResult | None) -> str:
    if plan is None:
        return ""
    if plan.status == "ok":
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
    for name in ("x", "y", "yaw"):
        v = getattr(args, name)
        if v is not None and not math.isfinite(v):
            raise CliError(f"{name} must be a finite number, got {v}")
    endpoints = stack_endpoints(args.robot, args.connect)
    if not endpoints:
        print(NO_STACK, file=sys.stderr)
        return 1
    seen = Seen()
    heard = Heard(new_goal_id())
    bus = open_client(endpoints)
    try:
        listen(bus, topics, seen)
        _listen_goal(bus, topics, heard)
        end = time.monotonic() + timeout
        while True:
            with seen.lock:
                holder = GOAL_HOLDER in seen.alive
            if holder and bus.has_subscribers(topics.goal):
                break
            if time.monotonic() > end:
                print(
                    NO_STACK if not seen.alive else f"no {GOAL_HOLDER} on the bus", file=sys.stderr
                )
                return 1
            time.sleep(0.05)
        return _follow(args, bus, topics, heard, end, timeout)
    finally:
        bus.close()


def _follow(
    args: argparse.Namespace,
    bus: ZenohBus,
    topics: Topics,
    heard: Heard,
    end: float,
    timeout: float,
) -> int:
    gid = heard.goal_id
    seq = 0

    def send() -> None:
        nonlocal seq
        seq += 1
        # stamp 0: the services' clocks may be sim time, which this process does not keep
        bus.publish(topics.goal, Goal(Header(0.0, seq), args.x, args.y, args.yaw, gid))

    send()
    yaw = "" if args.yaw is None else f", yaw {args.yaw:g}"
    _say(f"goal {gid} ({args.x:g}, {args.y:g}{yaw}) sent to {topics.root}")
    sent_at = time.monotonic()
    last_state = ""
    last_progress = time.monotonic()
    active_at = math.inf
    while True:
        time.sleep(0.05)
        now = time.monotonic()
        with heard.lock:
            st, newest, plan = heard.status, heard.newest, heard.plan
            kp, outcome = heard.keypoint, heard.outcome
        if st is None and now - sent_at >= RESEND:
            served = bus.get(topics.goal_status, GoalStatus, timeout=SERVED_TIMEOUT)
            if served is not None and served.id == gid:
                with heard.lock:
                    heard.status = heard.status or served
                    heard.newest = heard.status
                continue
            send()  # the holder does not have it (yet): the same goal again
            sent_at = now
            continue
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
        if st is not None and newest is not None and newest.id != gid:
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
