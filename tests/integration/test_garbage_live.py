"""Garbage during a live run: `zennav up --until-goal` on real processes while a Zenoh session
of the test sends bad payloads at about 1 kHz on every key of the stack (random bytes, valid
messages of the wrong type, fields of the wrong type, payloads of a few MB, NaN/inf Twists on
cmd_vel and NaN/inf poses). The robot still reaches the goal; every bad payload is counted in
the status of each service that receives it; and no payload the sim publishes is refused (the
codec refuses every non-finite number, so a NaN that reached the sim would show there)."""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

from common.bus import ZenohBus
from common.messages import PoseStamped, ServiceStatus, SimOutcome, Twist
from common.stack import endpoint, free_port_base
from common.topics import REGISTRY, Topics
from services.global_planner.spec import SPEC as GLOBAL_PLANNER
from services.keypoint_manager.spec import SPEC as KEYPOINT_MANAGER
from services.local_planner.spec import SPEC as LOCAL_PLANNER
from services.map_server.spec import SPEC as MAP_SERVER
from services.recorder.spec import SPEC as RECORDER
from services.world_sim.spec import SPEC as WORLD_SIM
from tests.common import bad_payloads
from tests.integration.test_up import REPO_ROOT, SCENARIO, SERVICES, write_stack

RATE = 1000.0  # [payloads/s] wall, over all keys together
BIG = 3 * 1024 * 1024  # [bytes] an oversized payload's bin ...
BIG_EVERY = 250  # ... once in this many payloads (4 a second)
INJECT_FOR = 8.0  # [s] wall, from the moment every service is ready (the goal is sent then)
TIMEOUT = 120.0  # [s] wall, for anything to happen; reached only on failure
SPECS = {s.name: s for s in (MAP_SERVER, GLOBAL_PLANNER, KEYPOINT_MANAGER, LOCAL_PLANNER)}
SPECS |= {s.name: s for s in (WORLD_SIM, RECORDER)}


def wait_for(what: str, pred: object, timeout: float = TIMEOUT) -> None:
    assert callable(pred)
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def test_garbage_on_every_key_at_1_khz_during_a_run(tmp_path: Path) -> None:
    base = free_port_base(len(SERVICES) + 1)
    eps = {"up": endpoint(base)} | {n: endpoint(base + 1 + i) for i, n in enumerate(SERVICES)}
    cfg = write_stack(
        tmp_path / "stack.yaml",
        namespace="itest-garbage",
        endpoints=eps,
        world_sim={"scenario": str(SCENARIO), "speedup": 3.0},
        timeout=90.0,
    )
    topics = Topics("itest-garbage")
    # Every key of the stack, with the type its receivers expect.
    keys = {topics.key(t.name): t.type for t in REGISTRY if t.name != "status"}
    keys |= {topics.status(name): ServiceStatus for name in SERVICES}
    key_names = {str(k): k.split("/", 2)[2] for k in keys}  # status/<name> stays whole
    out = tmp_path / "out"
    argv = ["up", "--config", str(cfg), "--until-goal", "--json", "--out", str(out)]
    up = subprocess.Popen(
        [sys.executable, "-m", "zennav", *argv],
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lock = threading.Lock()
    status: dict[str, ServiceStatus] = {}
    most_dropped: Counter[str] = Counter()
    poses: list[PoseStamped] = []
    odom: list[Twist] = []
    ended: list[SimOutcome] = []

    def on_status(msg: ServiceStatus) -> None:
        with lock:
            status[msg.name] = msg
            most_dropped[msg.name] = max(most_dropped[msg.name], msg.dropped)

    def on_outcome(msg: SimOutcome) -> None:
        if msg.state.ended:
            ended.append(msg)

    sent: Counter[str] = Counter()
    big = 0
    try:
        # Not a peer of the mesh: it listens nowhere and connects to every process.
        with ZenohBus.open([], list(eps.values())) as bus:
            bus.subscribe(topics.status_all, ServiceStatus, on_status)
            bus.subscribe(topics.pose, PoseStamped, poses.append)
            bus.subscribe(topics.odom, Twist, odom.append)
            bus.subscribe(topics.sim_outcome, SimOutcome, on_outcome)

            def all_ready() -> bool:
                assert up.poll() is None, "zennav up ended before its services were ready"
                with lock:
                    return all(
                        name in status and status[name].state == "ready" for name in SERVICES
                    )

            wait_for("every service ready", all_ready)
            rng = random.Random(20)
            key_list = list(keys)
            t0 = time.monotonic()
            n = 0
            while time.monotonic() - t0 < INJECT_FOR and not ended and up.poll() is None:
                n += 1
                key = key_list[n % len(key_list)]
                if n % BIG_EVERY == 0:
                    payload = bad_payloads.oversized(keys[key], BIG)
                    big += 1
                elif key == topics.cmd_vel and rng.random() < 0.5:
                    payload = rng.choice(bad_payloads.non_finite_twists())
                elif key == topics.pose and rng.random() < 0.5:
                    payload = rng.choice(bad_payloads.non_finite_poses())
                else:
                    payload = bad_payloads.garbage(rng, keys[key])
                bus.publish_raw(key, payload)
                sent[key_names[str(key)]] += 1
                ahead = t0 + n / RATE - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
            seconds = time.monotonic() - t0
            rate = n / seconds

            def expected(name: str) -> int:
                """What ``name`` must have counted: every payload on every key it hears, once
                per subscription (its inputs, and the sim clock every node follows; the
                recorder hears the clock twice, through its wildcard too)."""
                heard = Counter({*SPECS[name].inputs, "clock"})
                heard["clock"] += name == RECORDER.name
                return sum(c * heard[k.split("/")[0]] for k, c in sent.items())

            def all_counted() -> bool:
                with lock:
                    done = all(most_dropped[s] >= expected(s) for s in SERVICES)
                return done or up.poll() is not None  # then the last statuses are in

            # the heartbeats come once a second; after the goal, the last is the "stopping" one
            wait_for("every rejection counted in the statuses", all_counted)
            time.sleep(0.5)  # a "stopping" status may still be on its way
            own = bus.dropped
        stdout, stderr = up.communicate(timeout=TIMEOUT)
    finally:
        if up.poll() is None:
            up.kill()
            up.communicate()
    print(
        f"garbage: {n} payloads in {seconds:.1f} s = {rate:.0f}/s on {len(keys)} keys, {big} of"
        f" {BIG / 2**20:.0f} MB; dropped by service: {dict(most_dropped)}"
    )
    assert up.returncode == 0, stderr[-3000:]
    doc = json.loads(stdout.strip().splitlines()[-1])
    assert doc["reached"] is True, stderr[-3000:]
    assert doc["collisions"] == 0
    assert all(s["restarts"] == 0 for s in doc["services"].values()), doc["services"]
    # The rate held while the robot drove: 1 kHz on a quiet machine. Every payload is sent
    # reliably (so the counts above are exact), so a receiver starved of CPU slows the sender:
    # 410-530/s were measured on two cores at a load average of 12-16.
    assert rate >= 0.25 * RATE, rate
    assert seconds >= 0.5 * INJECT_FOR  # a real share of the run, not a blip before the end
    assert big >= 4
    assert set(sent) == set(key_names.values())  # every key got its share
    assert sent["cmd_vel"] > 100
    # Every bad payload counted by every service that hears its key (the recorder hears all).
    counted = {name: (most_dropped[name], expected(name)) for name in SERVICES}
    robot = [name for name in SERVICES if name != RECORDER.name]
    assert all(counted[n][0] == counted[n][1] > 0 for n in robot), counted
    # The recorder decodes on its writer thread, at SCHED_IDLE: on a loaded machine it may
    # still be draining when up's stop grace runs out, and what it had not read is not counted.
    assert 0 < counted[RECORDER.name][0] <= counted[RECORDER.name][1], counted
    # Nothing the sim published was refused: this session dropped exactly its own garbage on
    # the sim's keys, so every pose and odometry it heard was finite (the codec's rule) ...
    for key in (topics.pose, topics.odom, topics.sim_outcome):
        assert own[key] == sent[key_names[str(key)]], key
    assert len(poses) > 100
    assert all(math.isfinite(p.pose.x + p.pose.y + p.pose.yaw) for p in poses)
    assert all(math.isfinite(t.v + t.w) for t in odom)
    # ... and world_sim refused every NaN/inf Twist it was sent on cmd_vel (counted above).
    log = (out / "logs" / "world_sim.log").read_text()
    assert "dropped a bad payload on zennav/itest-garbage/cmd_vel" in log
    assert "Traceback" not in log
