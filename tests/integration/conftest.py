"""Two hosts on one machine: network namespaces joined by a veth pair (the ``two_hosts`` fixture).

Each test gets two fresh namespaces, ``zn-<pid>-<n>-a`` and ``zn-<pid>-<n>-b``, with loopback
up and one veth end each, addressed ``10.231.<x>.1/24`` and ``10.231.<x>.2/24`` (x from the
pid). The veth is created inside the namespaces, so it never appears in the root namespace, and
neither namespace has a route anywhere else: nothing a test starts there can reach the outside
network. Processes started through :meth:`Host.popen` get their own session (process group);
teardown kills those groups, then everything still in the namespaces, then deletes the
namespaces (the veth goes with them), whether the test passed or not.

The link can be cut and healed: :meth:`TwoHosts.set_link` takes the veth down and up, and
:meth:`TwoHosts.drop` drops one host's incoming and/or outgoing traffic on it with a packet
filter in that host's namespace (nft, else iptables; one way only is a half-open link).

Without root, without ``ip``, or where ``ip netns add`` is refused, the fixture skips.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import pytest

IP_TIMEOUT = 30.0  # [s] for one `ip` command; only reached if the kernel is stuck
KILL_TIMEOUT = 10.0  # [s] for a SIGKILLed process to be reaped on a loaded machine
LINK_TIMEOUT = 10.0  # [s] for both veth ends to report carrier
FAULT_TABLE = "zennav_fault"  # the nft table of TwoHosts.drop, private to each namespace
IFNAME = {"a": "veth-a", "b": "veth-b"}  # private to each namespace, so fixed names are fine

_runs = itertools.count()  # several tests in one pytest process each get their own pair


class NetnsError(RuntimeError):
    """An `ip` command failed; the message is its one-line stderr."""


def _one_line(text: str) -> str:
    lines = [line.strip() for line in text.strip().splitlines() if line.strip()]
    return lines[-1] if lines else "(no output)"


def _tool(name: str) -> str | None:
    # Root's PATH in CI may lack the sbin directories `ip`, `nft` and `iptables` live in.
    path = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin"])
    return shutil.which(name, path=path)


def _ip_binary() -> str | None:
    return _tool("ip")


def _ip(ip: str, *args: str) -> str:
    r = subprocess.run([ip, *args], capture_output=True, text=True, timeout=IP_TIMEOUT, check=False)
    if r.returncode != 0:
        raise NetnsError(f"ip {' '.join(args)}: {_one_line(r.stderr)}")
    return r.stdout


def _kill_group(proc: subprocess.Popen[Any]) -> None:
    """SIGKILL ``proc``'s process group (it leads one: start_new_session), reap it, close its
    pipes, so no zombie and no ResourceWarning outlive the test."""
    # The kernel reuses no pid while a group of that id has members, so this hits only ours.
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=KILL_TIMEOUT)
    for pipe in (proc.stdin, proc.stdout, proc.stderr):
        if pipe is not None:
            with contextlib.suppress(OSError):
                pipe.close()


@dataclass
class Host:
    """One side: a network namespace with its veth end."""

    name: str  # the namespace, as `ip netns` knows it
    addr: str  # IPv4 address of its veth end
    ifname: str  # its veth end, inside the namespace
    ip: str = field(repr=False)  # path of the `ip` binary
    procs: list[subprocess.Popen[Any]] = field(default_factory=list, repr=False)

    def endpoint(self, port: int) -> str:
        """A Zenoh TCP endpoint on this host's veth address."""
        return f"tcp/{self.addr}:{port}"

    def popen(self, argv: Sequence[str], **kwargs: Any) -> subprocess.Popen[Any]:
        """Start ``argv`` inside this namespace (``ip netns exec NAME argv...``).

        ``ip netns exec`` execs the program in place, so the Popen's pid is the program's. It
        leads a new session, so teardown can kill it with anything it started.
        Keyword arguments go to subprocess.Popen (env is inherited unless given).
        """
        if kwargs.pop("start_new_session", True) is not True:
            raise ValueError("processes in a host always get their own session (for teardown)")
        proc = subprocess.Popen(
            [self.ip, "netns", "exec", self.name, *argv], start_new_session=True, **kwargs
        )
        self.procs.append(proc)
        return proc

    def run(
        self, argv: Sequence[str], timeout: float = 30.0, **kwargs: Any
    ) -> subprocess.CompletedProcess[str]:
        """Run ``argv`` inside this namespace to completion, capturing text output."""
        proc = self.popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)
        try:
            out, err = proc.communicate(timeout=timeout)
        finally:
            _kill_group(proc)  # on timeout too; a finished group is simply reaped
        return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)

    def pids(self) -> list[int]:
        """Every process in this namespace now, whoever started it."""
        return [int(p) for p in _ip(self.ip, "netns", "pids", self.name).split()]

    def kill_all(self) -> None:
        """Kill what popen started (by process group), then whatever else is in the namespace."""
        procs, self.procs = self.procs, []
        for proc in procs:
            _kill_group(proc)
        # A process that left its group (setsid, a daemon) would keep the namespace, and so
        # the veth, alive after `ip netns delete`; nothing else runs in a namespace this new.
        for _ in range(3):
            pids = self.pids()
            if not pids:
                return
            for pid in pids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            time.sleep(0.1)  # not children of ours: nothing to wait() on


@dataclass
class TwoHosts:
    """Hosts ``a`` and ``b`` on one veth link (``b`` is a's only neighbour and vice versa)."""

    a: Host
    b: Host
    prefix_len: int = 24

    @property
    def hosts(self) -> tuple[Host, Host]:
        return (self.a, self.b)

    def kill_all(self) -> None:
        """Kill every process started in either host (teardown does this too)."""
        for host in self.hosts:
            host.kill_all()

    def set_link(self, up: bool) -> None:
        """Take the veth down (a's end: both ends lose carrier) or back up, with carrier."""
        _ip(self.a.ip, "-n", self.a.name, "link", "set", self.a.ifname, "up" if up else "down")
        if up:
            for host in self.hosts:
                _wait_carrier(self.a.ip, host)

    @staticmethod
    def packet_filter() -> str | None:
        """The packet filter :meth:`drop` uses ("nft" or "iptables"), None without either."""
        return next((t for t in ("nft", "iptables") if _tool(t) is not None), None)

    def drop(self, host: Host, incoming: bool, outgoing: bool) -> None:
        """Drop what ``host``'s veth end receives and/or sends (a packet filter in its
        namespace: nft, else iptables); :meth:`undrop` lifts it. NetnsError without either."""
        rules = [(c, f) for c, f, on in (("input", "i", incoming), ("output", "o", outgoing)) if on]
        nft, iptables = _tool("nft"), _tool("iptables")
        run = [host.ip, "netns", "exec", host.name]
        if nft is not None:
            chains = "".join(
                f"chain zennav_{c} {{ type filter hook {c} priority 0; "
                f'{f}ifname "{host.ifname}" drop; }}; '
                for c, f in rules
            )
            _ip(*run, nft, f"table inet {FAULT_TABLE} {{ {chains}}}")
        elif iptables is not None:
            for c, f in rules:
                _ip(*run, iptables, "-A", c.upper(), f"-{f}", host.ifname, "-j", "DROP")
        else:
            raise NetnsError("no packet filter: neither nft nor iptables is installed")

    def undrop(self, host: Host) -> None:
        """Lift :meth:`drop`'s filter in ``host``."""
        nft, iptables = _tool("nft"), _tool("iptables")
        run = [host.ip, "netns", "exec", host.name]
        if nft is not None:
            _ip(*run, nft, "delete", "table", "inet", FAULT_TABLE)
        elif iptables is not None:
            for chain in ("INPUT", "OUTPUT"):
                _ip(*run, iptables, "-F", chain)  # a new namespace has no rules of its own


def _wait_carrier(ip: str, host: Host) -> None:
    deadline = time.monotonic() + LINK_TIMEOUT
    while True:
        (link,) = json.loads(_ip(ip, "-n", host.name, "-j", "link", "show", "dev", host.ifname))
        if "LOWER_UP" in link.get("flags", []):
            return
        if time.monotonic() > deadline:
            raise NetnsError(f"{host.ifname} in {host.name} has no carrier: {link.get('flags')}")
        time.sleep(0.02)


@pytest.fixture
def two_hosts() -> Iterator[TwoHosts]:
    """Two network namespaces joined by a veth pair; everything goes at teardown."""
    ip = _ip_binary()
    if ip is None:
        pytest.skip("two_hosts needs the `ip` command (iproute2), not found")
    if os.geteuid() != 0:
        pytest.skip(f"two_hosts needs root to create network namespaces (euid {os.geteuid()})")
    pid = os.getpid()
    prefix = f"zn-{pid}-{next(_runs)}"
    subnet = f"10.231.{pid % 256}"  # RFC 1918, and only ever inside these two namespaces
    hosts = TwoHosts(
        a=Host(f"{prefix}-a", f"{subnet}.1", IFNAME["a"], ip),
        b=Host(f"{prefix}-b", f"{subnet}.2", IFNAME["b"], ip),
    )
    with contextlib.ExitStack() as cleanup:
        for host in hosts.hosts:
            try:
                _ip(ip, "netns", "add", host.name)
            except NetnsError as exc:
                pytest.skip(f"cannot create network namespaces: {exc}")
            cleanup.callback(_ip, ip, "netns", "delete", host.name)
            cleanup.callback(host.kill_all)  # runs first (LIFO): a busy namespace outlives delete
        a, b = hosts.a, hosts.b
        # Made inside a and moved straight into b: the root namespace never holds either end.
        veth = ["link", "add", a.ifname, "type", "veth", "peer", "name", b.ifname, "netns", b.name]
        _ip(ip, "-n", a.name, *veth)
        for host in hosts.hosts:
            cidr = f"{host.addr}/{hosts.prefix_len}"
            _ip(ip, "-n", host.name, "addr", "add", cidr, "dev", host.ifname)
            _ip(ip, "-n", host.name, "link", "set", "lo", "up")
            _ip(ip, "-n", host.name, "link", "set", host.ifname, "up")
        for host in hosts.hosts:
            _wait_carrier(ip, host)
        yield hosts


@contextlib.contextmanager
def _loopback_namespace() -> Iterator[Host]:
    ip = _ip_binary()
    if ip is None:
        pytest.skip("loopback_host needs the `ip` command (iproute2), not found")
    if os.geteuid() != 0:
        pytest.skip(f"loopback_host needs root to create network namespaces (euid {os.geteuid()})")
    host = Host(f"zn-{os.getpid()}-{next(_runs)}-lo", "127.0.0.1", "lo", ip)
    with contextlib.ExitStack() as cleanup:
        try:
            _ip(ip, "netns", "add", host.name)
        except NetnsError as exc:
            pytest.skip(f"cannot create network namespaces: {exc}")
        cleanup.callback(_ip, ip, "netns", "delete", host.name)
        cleanup.callback(host.kill_all)
        _ip(ip, "-n", host.name, "link", "set", "lo", "up")
        yield host


@pytest.fixture
def loopback_host() -> Iterator[Host]:
    """One network namespace with loopback only (a SITL listens on every interface: here that
    is 127.0.0.1 of this namespace and nothing else); everything in it goes at teardown."""
    with _loopback_namespace() as host:
        yield host


@pytest.fixture(scope="module")
def module_loopback_host() -> Iterator[Host]:
    """The same, shared by a module's tests (one SITL for all of them)."""
    with _loopback_namespace() as host:
        yield host
