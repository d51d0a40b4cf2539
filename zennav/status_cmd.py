"""`zennav status`: the services live on a running stack's bus.

How a separate process joins a stack: `zennav up` runs an explicit full mesh of loopback
endpoints with multicast scouting off, on ports it may pick at start (no ``endpoints:`` in
the stack config), so
nothing can be discovered without knowing them. `zennav up` therefore writes its endpoints to
a small runtime file (:func:`runtime_path`: ``$XDG_RUNTIME_DIR/zennav/<robot>.json``, else
``/tmp/zennav-<robot>.json``) while it runs, and removes it on the way out. `status` (and
`goal`) read it and connect to every endpoint listed, as one more peer of the mesh (listening
on nothing). ``--connect`` skips the file.

A service is listed when its liveliness token ``alive/<name>`` is present; its pid, host,
state, uptime, drop count and detail (what it waits for, or why it holds the robot) come from
its ServiceStatus heartbeat (once a second). A service whose token is present but whose
heartbeat is over the stack's ``hang_after`` late is ``hung`` (stopped, or stuck in its work).
Plain output is a table; ``--json`` prints
``{"services": [{"name", "pid", "host", "uptime_s", "state", "dropped", "busy_s",
"detail"}]}`` (``busy_s``: how long its loop has been in its current work). Nothing
seen: one line on stderr, exit 1.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from common.bus import BusError, ZenohBus
from common.config import ConfigError
from common.kinematics import RobotParams
from common.stack import ENDPOINT_PATTERN, StackConfig, load_stack
from common.topics import TopicError, Topics, check_name
from zennav.errors import CliError
from zennav.goal_client import GOAL_HOLDER, Deadline, Heard, listen
from zennav.registry import deadline

NO_STACK = "no zennav services seen on the bus"
SETTLE = 0.3  # [s] no new token for this long (and every token has a status): done


def runtime_path(robot: str) -> Path:
    """Where `zennav up` of ``robot`` writes its endpoints while it runs."""
    check_name("robot", robot)
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg:
        return Path(xdg) / "zennav" / f"{robot}.json"
    return Path("/tmp") / f"zennav-{robot}.json"


def write_runtime(robot: str, endpoints: list[str], config: Path | None = None) -> Path | None:
    """Record this process's stack endpoints and its stack config file (best effort: None if
    it cannot be written)."""
    path = runtime_path(robot)
    doc = {
        "robot": robot,
        "pid": os.getpid(),
        "endpoints": endpoints,
        "config": str(config.resolve()) if config is not None else None,
        "started": time.time(),
    }
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}")
        tmp.write_text(json.dumps(doc) + "\n")
        tmp.replace(path)
    except OSError:
        return None
    return path


def remove_runtime(path: Path | None) -> None:
    """Remove the runtime file if it is still this process's."""
    if path is None:
        return
    with contextlib.suppress(OSError, ValueError):
        if json.loads(path.read_text()).get("pid") == os.getpid():
            path.unlink()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _running(robot: str) -> dict[str, Any] | None:
    """The runtime file of the running `zennav up` of ``robot``, or None."""
    try:
        doc = json.loads(runtime_path(robot).read_text())
        pid = int(doc["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return doc if isinstance(doc, dict) and _pid_alive(pid) else None


def stack_endpoints(robot: str, connect: list[str] | None) -> list[str]:
    """The endpoints to connect to: ``connect`` if given, else the running stack's (or [])."""
    if connect:
        for ep in connect:
            if re.fullmatch(ENDPOINT_PATTERN, ep) is None:
                raise CliError(f"--connect: {ep!r} is not a Zenoh endpoint like tcp/HOST:PORT")
        return list(connect)
    doc = _running(robot)
    try:
        return [str(e) for e in doc["endpoints"]] if doc is not None else []
    except (KeyError, TypeError):
        return []


def stack_config(robot: str) -> Path | None:
    """The stack config file the running `zennav up` of ``robot`` runs, or None."""
    doc = _running(robot)
    config = doc.get("config") if doc is not None else None
    return Path(config) if isinstance(config, str) else None


def client_zenoh_config(args: argparse.Namespace) -> Path | None:
    """The Zenoh config a command-line client joins with: under a secure stack (``--config``,
    else the running `zennav up`'s), its identity's (``--as``, default ``up``) generated one."""
    path = args.config if args.config is not None else stack_config(args.robot)
    if path is None:
        return None
    loaded = load_stack(path)  # ConfigError: one line, exit 2
    if loaded.config.security.enabled:
        from common.identity import check_identity  # cryptography: the secure profile's only

        check_identity(loaded.keys, args.identity)
        zenoh_file = loaded.keys.zenoh_config(args.identity)
        if not zenoh_file.is_file():
            raise CliError(f"no {zenoh_file} (zennav security --config {loaded.path})")
        return zenoh_file
    return loaded.zenoh_config_path


def open_client(endpoints: list[str], args: argparse.Namespace) -> ZenohBus:
    """A peer session that connects to ``endpoints`` and listens on nothing, with the Zenoh
    config of :func:`client_zenoh_config`."""
    config_file = client_zenoh_config(args)
    try:
        return ZenohBus.open([], endpoints, config_file=config_file)
    except (BusError, ValueError) as exc:
        raise CliError(f"cannot join the bus: {exc}") from None


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robot",
        "--namespace",
        dest="robot",
        default="robot0",
        help="the stack's namespace: keys zennav/<robot>/... (default robot0)",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="a stack endpoint, e.g. tcp/127.0.0.1:7447 (default: the running zennav up's)",
    )


def add_client(p: argparse.ArgumentParser) -> None:
    """:func:`add_common`, and how a client joins: ``--config``, ``--as``."""
    add_common(p)
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="the stack's config: its robot profile, its security (default: the running "
        "zennav up's)",
    )
    p.add_argument(
        "--as",
        dest="identity",
        default="up",
        metavar="NAME",
        help="a secure stack: join as this client (its keys in security.dir; default up)",
    )


def topics_of(args: argparse.Namespace) -> Topics:
    try:
        return Topics(args.robot)
    except TopicError as exc:
        raise CliError(str(exc)) from None


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "status",
        help="the services live on a running stack's bus",
        description=(
            "List the services seen on the bus: name, pid, host, uptime, state, drops and "
            "what each waits for."
        ),
    )
    add_client(p)
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="[s] longest listen: a service with its token but no heartbeat in it is hung "
        "(default: the stack's hang_after)",
    )
    p.add_argument("--json", action="store_true", help='{"services": [...]} on stdout')
    p.set_defaults(func=run_cmd)


def collect(
    topics: Topics,
    endpoints: list[str],
    timeout: float,
    args: argparse.Namespace,
    deadline_of: Callable[[str], Deadline] | None = None,
) -> list[dict[str, Any]]:
    """The live services, sorted by name (a service without a heartbeat yet: pid None). One
    whose token is present but whose heartbeat is later than its ``deadline_of(name)``, or
    that sent none in a listen at least that long, is ``hung``."""
    heard = Heard()
    bus = open_client(endpoints, args)
    start = time.monotonic()
    try:
        listen(bus, topics, heard)
        end = start + timeout
        while time.monotonic() < end:
            time.sleep(0.05)
            with heard.lock:
                settled = time.monotonic() - heard.last_change >= SETTLE
                complete = bool(heard.alive) and heard.alive <= heard.status.keys()
            if settled and complete:
                break
    finally:
        bus.close()
    return rows_of(heard, time.monotonic() - start, deadline_of)


def rows_of(
    heard: Heard, listened: float, deadline_of: Callable[[str], Deadline] | None = None
) -> list[dict[str, Any]]:
    """The rows of what ``heard`` holds after a listen of ``listened`` [s] (see collect)."""
    now = time.monotonic()
    with heard.lock:
        alive = sorted(heard.alive)
        status = dict(heard.status)
        status_at = dict(heard.status_at)
    rows = []
    for name in alive:
        st, at = status.get(name), status_at.get(name, now)
        d = deadline_of(name) if deadline_of is not None else Deadline(math.inf, math.inf)
        state: str = st.state if st is not None else "unknown"
        detail = st.detail if st is not None else ""
        if st is None and listened >= d.silent:
            state, detail = "hung", f"no heartbeat in {listened:.1f} s, though its token is here"
        elif st is not None and now - at > d.silent:
            state, detail = "hung", f"no heartbeat for {now - at:.1f} s (it was {st.state})"
        elif st is not None and st.state == "ready" and st.busy + now - at > d.stuck:
            state, detail = "hung", f"stuck in its work for {st.busy + now - at:.1f} s"
        rows.append(
            {
                "name": name,
                "pid": st.pid if st is not None else None,
                "host": st.host if st is not None else None,
                "uptime_s": round(st.uptime + (now - at), 1) if st is not None else None,
                "state": state,
                "dropped": st.dropped if st is not None else None,
                "busy_s": round(st.busy, 2) if st is not None else None,
                "detail": detail,
            }
        )
    return rows


def running_config(robot: str) -> StackConfig | None:
    """The running stack's config (its file's), None when there is none or it is unreadable."""
    path = stack_config(robot)
    if path is not None:
        with contextlib.suppress(ConfigError, OSError):
            return load_stack(path).config
    return None


def _table(rows: list[dict[str, Any]]) -> str:
    head = ["NAME", "PID", "HOST", "UPTIME", "STATE", "DROPPED", "DETAIL"]
    body = [
        [
            r["name"],
            "-" if r["pid"] is None else str(r["pid"]),
            r["host"] or "-",
            "-" if r["uptime_s"] is None else f"{r['uptime_s']:.1f} s",
            r["state"],
            "-" if r["dropped"] is None else str(r["dropped"]),
            r["detail"] or "-",
        ]
        for r in rows
    ]
    widths = [max(len(row[i]) for row in [head, *body]) for i in range(len(head))]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
        for row in [head, *body]
    )


def run_cmd(args: argparse.Namespace) -> int:
    topics = topics_of(args)
    cfg = running_config(args.robot)

    if cfg is None:  # not run by a `zennav up` of this host: the defaults' deadlines
        cfg = StackConfig(services=(GOAL_HOLDER,), time_base="sim", robot=RobotParams())

    def late(name: str) -> Deadline:
        assert cfg is not None
        return deadline(cfg, name)

    timeout = cfg.hang_after if args.timeout is None else args.timeout
    if not 0 < timeout < math.inf:
        raise CliError(f"--timeout must be finite and > 0 s, got {args.timeout}")
    endpoints = stack_endpoints(args.robot, args.connect)
    rows = collect(topics, endpoints, timeout, args, late) if endpoints else []
    if not rows:
        print(NO_STACK, file=sys.stderr)
        return 1
    if args.json:
        sys.stdout.write(json.dumps({"services": rows}) + "\n")
    else:
        print(_table(rows))
    return 0
