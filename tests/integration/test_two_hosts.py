"""The two_hosts harness (conftest.py) with real Zenoh peers, one in each network namespace.

Host B runs a subscriber that listens on its veth address only; host A runs a publisher that
connects to it. The only way between them is the veth pair, so poses arriving at B crossed it.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import common

PEER = Path(__file__).with_name("two_hosts_peer.py")
# The children import the very code this test imported (they run a script, so the cwd and an
# editable install elsewhere must not decide which `common` they get).
CODE_ROOT = Path(common.__file__).resolve().parents[1]
PORT = 7447  # any port: each namespace has ports of its own
N = 20  # poses B must receive
TIMEOUT = 30.0  # [s] for anything to happen; only reached on failure, even on a loaded machine


def child_env() -> dict[str, str]:
    paths = [str(CODE_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}


def wait_for(predicate: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def received(path: Path) -> list[dict[str, Any]]:
    """The records B has written so far (a line still being written is left for later)."""
    if not path.exists():
        return []
    text = path.read_text()
    return [json.loads(line) for line in text.splitlines(keepends=True) if line.endswith("\n")]


def expected(seq: int) -> dict[str, Any]:
    """two_hosts_peer.pose(seq) as B records it."""
    return {"stamp": 100.0 + 0.5 * seq, "seq": seq, "pose": [1.0 + seq, -2.0 * seq, 0.25]}


def stop(proc: subprocess.Popen[Any]) -> int:
    """SIGTERM (the peers close their bus and exit 0); the exit code."""
    proc.terminate()
    return proc.wait(timeout=TIMEOUT)


def test_poses_published_on_host_a_reach_a_subscriber_on_host_b(two_hosts, tmp_path: Path) -> None:
    a, b = two_hosts.a, two_hosts.b
    out, ready = tmp_path / "received.jsonl", tmp_path / "b.ready"
    a_log, b_log = tmp_path / "a.log", tmp_path / "b.log"
    endpoint = b.endpoint(PORT)

    def logs() -> str:
        return "".join(
            f"\n--- {p.name}:\n{p.read_text(errors='replace')[-2000:]}"
            for p in (a_log, b_log)
            if p.exists()
        )

    python = [sys.executable, str(PEER)]
    common_kw: dict[str, Any] = {"stdin": subprocess.DEVNULL, "stderr": subprocess.STDOUT}
    with b_log.open("w") as b_out:
        sub = b.popen(
            [*python, "sub", endpoint, str(out), str(ready)],
            stdout=b_out,
            env=child_env(),
            **common_kw,
        )
    # A connects only once B listens: a refused first attempt would cost Zenoh's retry delay.
    assert wait_for(lambda: ready.exists() or sub.poll() is not None), f"B not ready{logs()}"
    assert sub.poll() is None, f"B exited with {sub.returncode}{logs()}"
    with a_log.open("w") as a_out:
        pub = a.popen([*python, "pub", endpoint], stdout=a_out, env=child_env(), **common_kw)

    def done() -> bool:
        return len(received(out)) >= N or pub.poll() is not None or sub.poll() is not None

    assert wait_for(done), f"B received {len(received(out))} of {N} poses in {TIMEOUT} s{logs()}"
    assert pub.poll() is None, f"A exited with {pub.returncode}{logs()}"
    assert sub.poll() is None, f"B exited with {sub.returncode}{logs()}"
    assert stop(pub) == 0, logs()
    assert stop(sub) == 0, logs()

    got = received(out)
    assert len(got) >= N
    # A publishes only once B's subscription matches, over a reliable link: nothing is lost.
    assert got == [expected(seq) for seq in range(len(got))]


def test_a_host_sees_only_its_own_loopback_and_the_veth(two_hosts) -> None:
    a, b = two_hosts.a, two_hosts.b
    # The only route out of A is the veth's subnet: no default route, so no traffic can leave.
    routes = a.run(["ip", "-4", "-o", "route", "show"])
    assert routes.returncode == 0, routes.stderr
    assert routes.stdout.split()[:3] == [f"{b.addr.rsplit('.', 1)[0]}.0/24", "dev", a.ifname]
    assert len(routes.stdout.splitlines()) == 1, routes.stdout
    # A listener on the root namespace's 127.0.0.1 is out of A's reach: A has a loopback of
    # its own, where nothing listens on that port.
    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
        probe = (
            "import socket\n"
            "try:\n"
            f"    socket.create_connection(('127.0.0.1', {port}), timeout=10).close()\n"
            "    print('connected')\n"
            "except ConnectionRefusedError:\n"
            "    print('refused')\n"
        )
        r = a.run([sys.executable, "-c", probe])
    assert (r.returncode, r.stdout.strip()) == (0, "refused"), r.stderr
