"""`zennav status` and `zennav goal` against a real `zennav up` stack, and without one."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from common.bus import MemoryBus, MemoryNetwork
from common.messages import Header, ServiceStatus
from common.topics import Topics
from zennav.cli import main
from zennav.goal_client import Deadline, Heard, listen
from zennav.status_cmd import NO_STACK, rows_of, runtime_path

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
PAPER_MAP = REPO_ROOT / "maps" / "paper_fusion.yaml"  # its known map
SERVICES = {"map_server", "global_planner", "keypoint_manager", "local_planner", "world_sim"}
ROBOT = "stest"
LONG_RUN = 3600.0  # [s] sim, the shared stack's scenario timeout: never the verdict here


def zennav(
    args: list[str], env: dict[str, str], timeout: float = 30.0
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "zennav", *args],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.fixture
def runtime_env(tmp_path: Path) -> dict[str, str]:
    """An environment whose runtime folder is this test's own (no other stack is seen)."""
    run = tmp_path / "run"
    run.mkdir()
    return {**os.environ, "XDG_RUNTIME_DIR": str(run)}


@dataclass
class Stack:
    env: dict[str, str]
    pids: list[int] = field(default_factory=list)  # the services', for the cleanup


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    """One `zennav up` for the module's tests (each works whatever the others did to it)."""
    tmp_path = tmp_path_factory.mktemp("stack")
    run = tmp_path / "run"
    run.mkdir()
    runtime_env = {**os.environ, "XDG_RUNTIME_DIR": str(run)}
    # the world's clock runs from the first test's goal on: no scenario timeout for the rest
    scenario = tmp_path / "scenario.yaml"
    doc = yaml.safe_load(SCENARIO.read_text())
    scenario.write_text(yaml.safe_dump({**doc, "timeout": LONG_RUN}, sort_keys=False))
    cfg = tmp_path / "stack.yaml"
    cfg.write_text(
        f"namespace: {ROBOT}\n"
        "time_base: sim\n"
        f"services: {sorted(SERVICES)}\n"
        "robot: {}\n"
        f"map_server: {{map: {PAPER_MAP}}}\n"
        "global_planner: {}\n"
        "keypoint_manager: {}\n"
        "local_planner: {}\n"
        f"world_sim: {{scenario: {scenario}, speedup: 5.0}}\n"
    )
    log = (tmp_path / "up.log").open("wb")
    up = subprocess.Popen(
        [sys.executable, "-m", "zennav", "up", "--config", str(cfg), "--headless"],
        cwd=REPO_ROOT,
        env=runtime_env,
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=log,
    )
    st = Stack(runtime_env)
    try:
        yield st
    finally:
        if up.poll() is None:
            up.send_signal(signal.SIGTERM)  # up stops its own children in a finally
        try:
            up.wait(20.0)
        except subprocess.TimeoutExpired:
            up.kill()
            up.wait()
        log.close()
        for pid in st.pids:  # only if up could not stop them
            deadline = time.monotonic() + 5.0
            while not _gone(pid) and time.monotonic() < deadline:
                time.sleep(0.1)
            if not _gone(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)


def wait_ready(stack: Stack) -> dict[str, list[dict[str, object]]]:
    """`zennav status --json` once every service reports ready (or the last one, at 45 s)."""
    doc: dict[str, list[dict[str, object]]] = {"services": []}
    deadline = time.monotonic() + 45.0
    while time.monotonic() < deadline:
        r = zennav(["status", "--json", "--robot", ROBOT], stack.env)
        if r.returncode == 0:
            doc = json.loads(r.stdout)
            ready = {s["name"] for s in doc["services"] if s["state"] == "ready"}
            if ready == SERVICES:
                break
        time.sleep(0.5)
    names = {s["name"] for s in doc["services"]}
    assert names == SERVICES, doc
    stack.pids += [int(str(s["pid"])) for s in doc["services"]]
    return doc


def test_status_lists_the_stack_and_goal_reaches_the_planner(stack: Stack) -> None:
    env = stack.env
    doc = wait_ready(stack)
    for s in doc["services"]:
        assert set(s) == {
            "name",
            "pid",
            "host",
            "uptime_s",
            "state",
            "dropped",
            "busy_s",
            "detail",
        }
        assert isinstance(s["detail"], str)
        assert isinstance(s["pid"], int)
        assert s["pid"] > 0
        assert isinstance(s["host"], str)
        assert s["host"]
        assert isinstance(s["uptime_s"], float)
        assert s["uptime_s"] >= 0
        assert s["dropped"] == 0
    assert len({s["pid"] for s in doc["services"]}) == len(SERVICES)
    assert (Path(env["XDG_RUNTIME_DIR"]) / "zennav" / f"{ROBOT}.json").is_file()  # up's

    table = zennav(["status", "--robot", ROBOT], env)
    assert table.returncode == 0, table.stderr
    lines = table.stdout.strip().splitlines()
    assert lines[0].split() == ["NAME", "PID", "HOST", "UPTIME", "STATE", "DROPPED", "DETAIL"]
    assert {line.split()[0] for line in lines[1:]} == SERVICES

    g = zennav(["goal", "10", "10", "--robot", ROBOT], env)
    assert g.returncode == 0, g.stderr
    assert re.fullmatch(r"goal \d+ active: plan ok, .*", g.stdout.strip()), g.stdout


def test_goal_wait_reports_an_abort_and_a_success(stack: Stack) -> None:
    env = stack.env
    wait_ready(stack)
    # a goal in a wall: the planner refuses it, the keypoint manager aborts it
    bad = zennav(["goal", "2.5", "17.5", "--wait", "--timeout", "30", "--robot", ROBOT], env)
    assert bad.returncode == 1, bad.stderr
    assert re.fullmatch(r"goal \d+ aborted: goal_blocked.*", bad.stdout.strip()), bad.stdout
    # the scenario's goal: driven to, with progress on stderr
    ok = zennav(
        ["goal", "18.5", "18.5", "--wait", "--timeout", "150", "--robot", ROBOT], env, 170.0
    )
    assert ok.returncode == 0, ok.stderr[-3000:]
    assert re.fullmatch(r"goal \d+ succeeded", ok.stdout.strip()), ok.stdout
    progress = [ln for ln in ok.stderr.splitlines() if " dist " in ln]
    assert progress, ok.stderr


def test_status_without_a_stack_is_one_line_and_exit_1(runtime_env: dict[str, str]) -> None:
    r = zennav(["status", "--robot", "nobody"], runtime_env)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [NO_STACK]
    assert r.stdout == ""
    g = zennav(["goal", "1", "1", "--robot", "nobody"], runtime_env)
    assert g.returncode == 1
    assert g.stderr.strip().splitlines() == [NO_STACK]


def test_a_stale_runtime_file_is_no_stack(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    path = runtime_path("stale")
    path.parent.mkdir(parents=True)
    path.write_text(
        json.dumps({"robot": "stale", "pid": int(dead.stdout), "endpoints": ["tcp/127.0.0.1:9"]})
    )
    assert main(["status", "--robot", "stale"]) == 1
    assert capsys.readouterr().err.strip() == NO_STACK


def test_status_calls_a_silent_or_stuck_service_hung(monkeypatch: pytest.MonkeyPatch) -> None:
    now = [500.0]
    monkeypatch.setattr("zennav.goal_client.time.monotonic", lambda: now[0])
    monkeypatch.setattr("zennav.status_cmd.time.monotonic", lambda: now[0])
    net = MemoryNetwork()
    heard, svc = Heard(), MemoryBus(net)
    listen(MemoryBus(net), Topics("st"), heard)
    tokens = [svc.announce(Topics("st").alive(n)) for n in ("a", "b", "c", "d")]

    def beat(name: str, busy: float = 0.0) -> None:
        msg = ServiceStatus(Header(0.0, 1), name, 1, "h", "ready", 1.0, 0, "", busy)
        svc.publish(Topics("st").status(name), msg)

    beat("a")  # silent since
    now[0] += 2.0
    beat("b", busy=9.0)  # stuck in one tick
    beat("c")  # well
    now[0] += 1.5
    rows = {r["name"]: r for r in rows_of(heard, 3.5, lambda _n: Deadline(3.0, 10.0))}
    assert (rows["a"]["state"], rows["a"]["detail"]) == (
        "hung",
        "no heartbeat for 3.5 s (it was ready)",
    )
    assert (rows["b"]["state"], rows["b"]["detail"]) == ("hung", "stuck in its work for 10.5 s")
    assert (rows["c"]["state"], rows["c"]["busy_s"]) == ("ready", 0.0)
    assert (rows["d"]["state"], rows["d"]["detail"]) == (
        "hung",
        "no heartbeat in 3.5 s, though its token is here",
    )
    short = {r["name"]: r["state"] for r in rows_of(heard, 1.0, lambda _n: Deadline(30.0, 30.0))}
    assert short == {"a": "ready", "b": "ready", "c": "ready", "d": "unknown"}
    for t in tokens:
        t.undeclare()
