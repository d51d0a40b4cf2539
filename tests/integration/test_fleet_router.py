"""Two robots on two hosts (network namespaces joined by a veth pair, conftest.py), joined only
through a Zenoh router.

Host a runs `zennav router` on its veth address and robot0's whole stack; host b runs
robot1's. Each robot is a `zennav up --router ... --namespace ... --start ... --goal ...
--fleet <the other>` of its own, from its own host's config folder, so every one of its
processes is a client of the router: nothing listens in b, and b's only TCP connections go to
the router's endpoint in a (checked with `ss` inside b while the robots drive). Each world
hears the other robot's pose through the router and tracks it (ids >= PEER_ID); a listener in
b (fleet_probe.py, a client of the router too) hears both worlds. Both robots reach their
goals with no collision. With the router SIGKILLed mid-run and started again, every client
reconnects by itself and both robots still reach their goals.

Figures go to stdout (pytest -s): the time to the goals, the closest approach, and the time
from the router's restart until the probe in b hears both robots again.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from sim.fleet import Placement
from tests.integration.test_two_host_stack import CODE_ROOT, ProbeLines, child_env
from zennav.up_cmd import FLEET_GO

SCENARIO = CODE_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
PAPER_MAP = CODE_ROOT / "maps" / "paper_fusion.yaml"  # the scenario's known map
SERVICES = ["map_server", "global_planner", "keypoint_manager", "local_planner", "world_sim"]
PORT = 7447  # the router's, on host a's veth address
SPEEDUP = 3.0  # [-] sim seconds per wall second
TRACKER_RANGE = 6.0  # [m] the scenario scanner's max_range: the tracker's range
UP_TIMEOUT = 240.0  # [s] wall, each up's --timeout; only reached on failure
READY_TIMEOUT = 120.0  # [s] wall, for each up's services (a loaded machine, numba's first load)
UNDER_WAY = 1.0  # [m] from its start: the robot is driving its path (mid-run)
SAME_TIME = 0.2  # [s] wall, two poses heard this close together count as simultaneous
WAIT = 90.0  # [s] wall, for anything else to happen; only reached on failure
# robot0 as the scenario has it (it sets off north along the west wall); robot1 4 m east of it
# on the free south strip, driving east: in each other's tracker range from the start, and
# apart before either turns, so their routes never cross
PLACES = [
    Placement("robot0", (1.5, 1.5, 0.785), (18.5, 18.5)),
    Placement("robot1", (5.5, 1.5, 0.0), (18.5, 1.5)),
]
# the load of a shared CI machine stalls a process for seconds at times; these only matter
# when something is wrong (up's hang detection is tested elsewhere, not here)
HANG_AFTER = 10.0  # [s] wall
STUCK_AFTER = 30.0  # [s] wall


class Records(ProbeLines):
    """What fleet_probe.py has written so far."""

    def all(self, kind: str, robot: str | None = None, since: float = -math.inf) -> list[Any]:
        return [
            r
            for r in self.records()
            if r["k"] == kind and (robot is None or r["robot"] == robot) and r["wall"] >= since
        ]


@dataclass
class Fleet:
    """The router in a, robot0's up in a, robot1's up in b, the probe in b."""

    hosts: Any
    places: list[Placement]
    router: str  # its endpoint
    tmp: Path
    procs: dict[str, subprocess.Popen[Any]]
    rec: Records
    files: ExitStack

    def log(self, name: str) -> Path:
        return self.tmp / f"{name}.log"

    def texts(self) -> str:
        parts = []
        for n in self.procs:
            parts.append(f"--- {n}\n{self.log(n).read_text(errors='replace')[-2500:]}")
        return "\n".join(parts)

    def dead(self, but: tuple[str, ...] = ()) -> list[str]:
        return [
            f"{n} (exit {p.returncode})"
            for n, p in self.procs.items()
            if n not in but and p.poll() is not None
        ]

    def start_router(self) -> None:
        argv = [sys.executable, "-m", "zennav", "router", "--listen", self.router]
        log = self.files.enter_context(self.log("router").open("ab"))
        self.procs["router"] = self.hosts.a.popen(
            argv, stdout=log, stderr=subprocess.STDOUT, env=child_env()
        )

    def wait_for(
        self,
        what: str,
        predicate: Callable[[], Any],
        timeout: float = WAIT,
        may_end: tuple[str, ...] = (),
    ) -> Any:
        """predicate()'s first truthy value; fails (with the logs) after ``timeout`` [s] wall,
        or at once when a process other than ``may_end`` ends."""
        deadline = time.monotonic() + timeout
        while True:
            value = predicate()
            if value:
                return value
            dead = self.dead(but=may_end)
            assert not dead, f"waiting for {what}: {dead} ended\n{self.texts()}"
            assert time.monotonic() < deadline, f"no {what} within {timeout:g} s\n{self.texts()}"
            time.sleep(0.1)

    def result(self, robot: str) -> dict[str, Any]:
        """The robot's up, waited for: its --json line."""
        proc = self.procs[robot]
        self.wait_for(f"{robot}'s up to end", lambda: proc.poll() is not None, UP_TIMEOUT, ROBOTS)
        out = self.log(f"{robot}.json").read_text().strip().splitlines()
        assert proc.returncode == 0, f"{robot}'s up exited {proc.returncode}\n{self.texts()}"
        assert out, f"{robot}'s up printed no summary\n{self.texts()}"
        summary: dict[str, Any] = json.loads(out[-1])
        return summary

    def peers_seen(self, robot: str) -> set[int]:
        return {i for r in self.rec.all("peers", robot) for i in r["ids"]}

    def closest(self) -> float:
        """[m] the least distance between the two robots' poses the probe heard at about the
        same time (each world has its own sim clock; the probe's is one)."""
        a, b = (self.rec.all("pose", p.name) for p in self.places)
        best = math.inf
        for p in a:
            near = [q for q in b if abs(q["wall"] - p["wall"]) <= SAME_TIME]
            best = min([best, *(math.dist((p["x"], p["y"]), (q["x"], q["y"])) for q in near)])
        return best

    def driving(self, since: float = -math.inf) -> bool:
        """Whether both robots' worlds have said ``running`` (since ``since``) and the probe
        has heard a pose of each since."""
        return all(
            any(r["state"] == "running" for r in self.rec.all("outcome", n))
            and self.rec.all("pose", n, since)
            for n in ROBOTS
        )

    def under_way(self) -> bool:
        """Whether the probe has heard each robot UNDER_WAY from its start."""
        for p in self.places:
            poses = self.rec.all("pose", p.name)
            if not poses or math.dist(p.start[:2], (poses[-1]["x"], poses[-1]["y"])) < UNDER_WAY:
                return False
        return True

    def routing(self) -> float | None:
        """The time by which the newest router has said it routes (its log's last line)."""
        lines = self.log("router").read_text().strip().splitlines()
        return time.monotonic() if lines and "routing on" in lines[-1] else None

    def kill_router(self) -> None:
        proc = self.procs["router"]
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=WAIT)
        with self.log("router").open("a") as log:
            log.write("(killed)\n")  # so routing() waits for the new one's line


ROBOTS = ("robot0", "robot1")


def write_config(folder: Path) -> Path:
    """One host's stack config: the robot's services, on the paper scenario, no endpoints (the
    router comes from `up --router`)."""
    doc = {
        "namespace": "robot0",
        "time_base": "sim",
        "ready_timeout": READY_TIMEOUT,
        "hang_after": HANG_AFTER,
        "stuck_after": STUCK_AFTER,
        "services": SERVICES,
        "robot": {},
        "map_server": {"map": str(PAPER_MAP)},
        "global_planner": {},
        "keypoint_manager": {},
        "local_planner": {},
        "world_sim": {"scenario": str(SCENARIO), "speedup": SPEEDUP},
    }
    folder.mkdir(parents=True)
    path = folder / "stack.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@contextmanager
def fleet(two_hosts: Any, tmp_path: Path) -> Iterator[Fleet]:
    a, b = two_hosts.a, two_hosts.b
    places = PLACES
    router = a.endpoint(PORT)
    rec = Records(tmp_path / "probe.jsonl")
    sync = tmp_path / "sync"
    sync.mkdir()
    with ExitStack() as files:
        f = Fleet(two_hosts, places, router, tmp_path, {}, rec, files)
        f.start_router()
        probe = str(Path(__file__).with_name("fleet_probe.py"))
        f.procs["probe"] = b.popen(
            [sys.executable, probe, router, str(rec.path), *ROBOTS],
            stdout=files.enter_context(f.log("probe").open("wb")),
            stderr=subprocess.STDOUT,
            env=child_env(),
        )
        for host, p in zip((a, b), places, strict=True):
            cfg = write_config(tmp_path / f"host-{host.name[-1]}")
            others = [a for q in places if q is not p for a in ("--fleet", q.name)]
            argv = [sys.executable, "-m", "zennav", "up", "--config", str(cfg), "--headless"]
            argv += ["--until-goal", "--json", "--out", str(tmp_path / p.name)]
            argv += ["--timeout", repr(UP_TIMEOUT), "--namespace", p.name, "--router", router]
            argv += ["--start", *map(repr, p.start), "--goal", *map(repr, p.goal), *others]
            argv += ["--fleet-sync", str(sync)]  # the goals go out together (see below)
            f.procs[p.name] = host.popen(
                argv,
                stdout=files.enter_context(f.log(f"{p.name}.json").open("wb")),
                stderr=files.enter_context(f.log(p.name).open("wb")),
                env=child_env(),
                cwd=str(tmp_path),
            )
        # Each up says it is ready with a file and holds its goal until `go` is there, as
        # `zennav up --robots` does: the robots set off together however long each took to start.
        f.wait_for(
            "both robots ready",
            lambda: all((sync / f"{n}.ready").exists() for n in ROBOTS),
            READY_TIMEOUT,
        )
        (sync / FLEET_GO).touch()
        yield f


def tcp(host: Any, *flags: str) -> list[list[str]]:
    """``ss -H -tn FLAGS`` inside ``host``: one row of columns per socket."""
    r = host.run(["ss", "-H", "-tn", *flags], timeout=30.0)
    assert r.returncode == 0, f"ss: {r.stderr}"
    return [line.split() for line in r.stdout.splitlines() if line.strip()]


def only_through_the_router(f: Fleet) -> str:
    """'' when host b listens on nothing and its every TCP connection goes to the router's
    endpoint; else what is wrong."""
    b = f.hosts.b
    listening = tcp(b, "-l")
    if listening:
        return f"something listens in b: {listening}"
    conns = tcp(b, "state", "established")
    # columns: Recv-Q Send-Q Local:Port Peer:Port
    router = f.router.removeprefix("tcp/")
    elsewhere = [c for c in conns if c[3] != router]
    if elsewhere:
        return f"b connects elsewhere than the router {router}: {elsewhere}"
    # robot1's up and its five services, and the probe: a session each at least
    if len(conns) < len(SERVICES) + 2:
        return f"only {len(conns)} connections from b to the router: {conns}"
    return ""


def check_runs(f: Fleet, summaries: dict[str, dict[str, Any]]) -> None:
    for name, s in summaries.items():
        assert s["reached"] is True, f"{name}: {s}\n{f.texts()}"
        assert not s["collisions"], f"{name} collided: {s['collisions']}\n{f.texts()}"
    for name in ROBOTS:
        seen = f.peers_seen(name)
        assert seen, f"{name}'s world tracked no other robot\n{f.texts()}"


def test_two_robots_on_two_hosts_meet_only_through_the_router_and_outlive_it(
    two_hosts: Any, tmp_path: Path
) -> None:
    """Both worlds track the other robot through the router only; then the router is
    SIGKILLed while both drive and started again on the same endpoint: every client (both
    stacks, both ups, the probe) reconnects by itself, no service is restarted, and both
    robots reach their goals with no collision."""
    with fleet(two_hosts, tmp_path) as f:
        t0 = time.monotonic()
        # robot1's world (in b) tracks robot0 only from poses that came from a via the router
        f.wait_for(
            "both robots under way, each tracking the other",
            lambda: f.under_way() and all(map(f.peers_seen, ROBOTS)),
        )
        wrong = only_through_the_router(f)
        assert not wrong, f"{wrong}\n{f.texts()}"
        f.kill_router()
        killed = time.monotonic()
        f.start_router()
        restarted = time.monotonic()
        routing = f.wait_for("the new router routing", f.routing, may_end=ROBOTS) - restarted
        # the probe hears both worlds again: their poses came through the new router
        f.wait_for("both robots heard again", lambda: f.driving(since=restarted), may_end=ROBOTS)
        heard = time.monotonic() - restarted
        summaries = {name: f.result(name) for name in ROBOTS}
        done = time.monotonic() - t0
        check_runs(f, summaries)
        restarts = {
            n: sum(v["restarts"] for v in s["services"].values()) for n, s in summaries.items()
        }
        assert restarts == dict.fromkeys(ROBOTS, 0), f"{restarts}\n{f.texts()}"
        closest = f.closest()
        assert closest < TRACKER_RANGE, f"the robots came no closer than {closest:.2f} m"
        sims = ", ".join(f"{n} {s['time_s']:.1f} s" for n, s in summaries.items())
        print(
            f"two hosts through a router: both reached in {done:.1f} s wall from the start "
            f"(sim {sims}), closest {closest:.2f} m; the router killed and restarted "
            f"{restarted - killed:.2f} s later, routing {routing:.2f} s after its start, both "
            f"robots heard through it {heard:.2f} s after its start",
            flush=True,
        )
