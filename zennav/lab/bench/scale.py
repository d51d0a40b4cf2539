"""`zennav bench scale`: a fleet of N robots on one bus, for N = 1, 2, 4, 8, 16 in turn.

Each N is one `zennav up --robots N --until-goal --json` on the stack config (default: the
paper scenario), every robot with its own stack in one shared world through one Zenoh router
(zennav/fleet.py). Per N it reports:

- the goal success rate, and the collisions between robots and with anything else;
- ``real_time``: the slowest robot's sim seconds per wall second over its drive, over the
  speedup (the fleet keeps real time at >= REAL_TIME);
- the control loop's latency, pose to the command of the same stamp, as the fleet hears both
  through the router (median and p99 over every robot);
- CPU [cores] and memory [MB of PSS] per robot, over the window when every robot drives (from
  the goals going out until the first robot ends): the processes of the whole fleet (its
  router and supervisors too), sampled from /proc every SAMPLE s, divided by N.

The table (or --json: one line {"rows": [...], "real_time_up_to"}) goes to stdout; progress to
stderr. The runs' folders stay in --out.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from zennav.errors import CliError
from zennav.lab.bench.process import stop

SAMPLE = 0.5  # [s] between /proc samples
REAL_TIME = 0.95  # [-] sim seconds per wall second (over the speedup) that counts as real time
CLK_TCK = os.sysconf("SC_CLK_TCK")


def add_parser(sub: Any) -> None:
    p = sub.add_parser("scale", help="a fleet of N robots on one bus: latency, CPU, success")
    p.add_argument("--robots", default="1,2,4,8,16", help="fleet sizes, comma-separated")
    p.add_argument("--config", type=Path, default=None, help="stack YAML (default: zennav up's)")
    p.add_argument("--seed", type=int, default=0, help="the robots' places (zennav up --seed)")
    p.add_argument("--out", type=Path, default=Path("out/bench_scale"), help="the runs' folders")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def _say(text: str) -> None:
    sys.stderr.write(f"zennav bench scale: {text}\n")
    sys.stderr.flush()


def descendants(root: int) -> list[int]:
    """The pids under ``root`` (its children, theirs, ...), from /proc now."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(d))
    out, todo = [], [root]
    while todo:
        p = todo.pop()
        for c in children.get(p, []):
            out.append(c)
            todo.append(c)
    return out


def usage(pid: int) -> tuple[float, float] | None:
    """(CPU seconds so far, PSS bytes) of one process; None once it is gone. PSS (its share
    of every page it maps) and not RSS: the fleet's ~100 processes share their libraries, and
    RSS would count those once per process."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        rollup = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return None
    pss = next(
        (int(ln.split()[1]) * 1024 for ln in rollup.splitlines() if ln.startswith("Pss:")), 0
    )
    # after the name: state ppid ... utime(12) stime(13), counted from state (0)
    return (int(fields[11]) + int(fields[12])) / CLK_TCK, float(pss)


class Sampler:
    """The fleet's processes' CPU and memory between two moments (its thread samples /proc)."""

    def __init__(self, root: int) -> None:
        self.root = root
        self.cpu: dict[int, float] = {}  # [s] each pid's CPU when last seen
        self.lock = threading.Lock()
        self.marks: dict[str, tuple[float, float]] = {}  # name -> (wall, total CPU)
        self.pss_max = 0.0  # [B] the most the fleet held at once, inside the window
        self.window = False
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.loop, daemon=True)

    def loop(self) -> None:
        while not self.stop.wait(SAMPLE):
            rss = 0.0
            for pid in [self.root, *descendants(self.root)]:
                u = usage(pid)
                if u is not None:
                    with self.lock:
                        self.cpu[pid] = u[0]
                    rss += u[1]
            if self.window:
                self.pss_max = max(self.pss_max, rss)

    def mark(self, name: str) -> None:
        with self.lock:
            self.marks[name] = (time.monotonic(), sum(self.cpu.values()))
        self.window = name == "go"


def run(args: argparse.Namespace) -> int:
    try:
        sizes = [int(v) for v in str(args.robots).split(",")]
    except ValueError:
        raise CliError(f"--robots must be comma-separated counts, got {args.robots!r}") from None
    if not sizes or min(sizes) < 1:
        raise CliError(f"--robots must be counts >= 1, got {args.robots!r}")
    rows = []
    for n in sizes:
        rows.append(one(args, n))
    keep = [r["robots"] for r in rows if r["real_time"] is not None and r["real_time"] >= REAL_TIME]
    doc = {"rows": rows, "real_time_up_to": max(keep) if keep else None}
    if args.json:
        sys.stdout.write(json.dumps(doc) + "\n")
        return 0
    print(
        "| robots | reached | robot collisions | other collisions | real time | "
        "pose->cmd median [ms] | p99 [ms] | CPU per robot [cores] | memory (PSS) per robot [MB] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        lat = r["pose_to_cmd_ms"]
        print(
            f"| {r['robots']} | {r['reached']}/{r['robots']} | {r['collisions']['robot']} | "
            f"{r['collisions']['other']} | {_f(r['real_time'], 3)} | {_f(lat['median'], 2)} | "
            f"{_f(lat['p99'], 2)} | {_f(r['cpu_per_robot'], 3)} | {_f(r['pss_mb_per_robot'], 0)} |"
        )
    for r in rows:
        if r["not_started"]:
            print(
                f"{r['robots']} robots: {', '.join(r['not_started'])} not ready in time: the "
                "fleet never started (see its logs)"
            )
    print(f"real time (>= {REAL_TIME}) up to {doc['real_time_up_to']} robots")
    return 0


def _f(v: float | None, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def one(args: argparse.Namespace, n: int) -> dict[str, Any]:
    """One fleet of ``n``: its summary with the CPU and memory per robot."""
    out = args.out / f"robots{n}"
    argv = [sys.executable, "-m", "zennav", "up", "--robots", str(n), "--until-goal", "--json"]
    argv += ["--seed", str(args.seed), "--out", str(out)]
    if args.config is not None:
        argv += ["--config", str(args.config)]
    shutil.rmtree(out, ignore_errors=True)  # this bench's own folder: no stale summaries
    go = out / "fleet-sync" / "go"
    _say(f"{n} robots: {' '.join(argv[2:])}")
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stdin=subprocess.DEVNULL)
    sampler = Sampler(proc.pid)
    sampler.thread.start()
    first_end: float | None = None
    try:
        while proc.poll() is None:
            time.sleep(0.1)
            if "go" not in sampler.marks and go.exists():
                sampler.mark("go")
                _say(f"{n} robots: driving after {time.monotonic() - t0:.0f} s of start-up")
            if "go" in sampler.marks and "end" not in sampler.marks and ended_one(out):
                sampler.mark("end")
                first_end = time.monotonic()
        stdout = proc.stdout.read() if proc.stdout is not None else b""
    finally:
        stop(proc)
        sampler.stop.set()
        sampler.thread.join()
    if "end" not in sampler.marks and "go" in sampler.marks:
        sampler.mark("end")
    lines = [ln for ln in stdout.decode().splitlines() if ln.startswith("{")]
    if not lines:
        raise CliError(f"the fleet of {n} printed no summary (see {out}/logs)")
    s = json.loads(lines[-1])
    cpu = rss = None
    if "go" in sampler.marks:
        (w0, c0), (w1, c1) = sampler.marks["go"], sampler.marks["end"]
        cpu = round((c1 - c0) / max(w1 - w0, 1e-9) / n, 4)
        rss = round(sampler.pss_max / n / 2**20, 1)
    _say(
        f"{n} robots: {s['reached']}/{n} reached, real time {s['real_time']}, "
        f"pose->cmd {s['pose_to_cmd_ms']}, {cpu} cores and {rss} MB per robot"
        + (f", all driving for {first_end - sampler.marks['go'][0]:.0f} s" if first_end else "")
    )
    s.pop("members", None)
    return {**s, "cpu_per_robot": cpu, "pss_mb_per_robot": rss}


def ended_one(out: Path) -> bool:
    """Whether a member of the fleet has ended (it writes its summary.json at its end)."""
    return out.is_dir() and any((p / "summary.json").exists() for p in out.iterdir() if p.is_dir())
