"""How much of the CPU a process may take from the others: a service's ``cpu_policy``.

The observers (recorder, rerun_sink) must never slow the control loop. Niceness alone does not
do it on a small machine: a nice-10 thread still gets its CFS share and, once running, keeps a
core for a slice while the loop's thread waits to be woken. ``SCHED_IDLE`` (Linux) runs a
thread only when a core would otherwise idle, and any normal thread that wakes preempts it at
once. It applies per thread; threads inherit it from the thread that creates them, so it is set
on every thread there is when the process starts, before the Zenoh session spawns its runtime.

Policies:

- ``normal``: as any process (nothing changes);
- ``nice``: every thread's niceness raised by ``nice`` (0..19);
- ``idle``: every thread under ``SCHED_IDLE`` (niceness plays no part there). Where the OS has
  no SCHED_IDLE, it falls back to ``nice``, and :func:`apply_cpu_policy` says so.

Linux's autogroups (``/proc/sys/kernel/sched_autogroup_enabled``, on by default) share the
CPU fairly between sessions first, and niceness counts only within a session: `zennav up`
starts every service in its own session, so a niced observer still got a whole session's share
against the loop's processes. Under ``nice`` a process that leads its own session (as the
services `zennav up` starts do) therefore puts its autogroup at ``nice`` too, under ``nice``
and under ``idle``; one that shares its session (a command run in a terminal) leaves the
session alone. Why under ``idle`` too: the loop's wake-ups preempt an idle thread at once, but
an observer's session still took its fair share of a core beside the loop's sessions (the
control loop's p99 was 10-39% worse with the observers under SCHED_IDLE alone, 0-15% with
their sessions at nice 19). Why not 19 by default: under saturation a session at 19 gets
about 1.5% of a core, and the rerun_sink starved so that `zennav up` killed it before it
finished its .rrd; at the default 10 (about 10%) it keeps up and finishes its files.

Going back from ``idle`` or from a higher niceness needs privileges. A process that has them
(root with CAP_SYS_NICE) takes a normal share back when it stops (:func:`finish_share`), so it
finishes its files on a saturated machine; one without them stays as it was.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, TypeAlias

CpuPolicy: TypeAlias = Literal["normal", "nice", "idle"]
POLICIES: tuple[CpuPolicy, ...] = ("normal", "nice", "idle")
MAX_NICE = 19  # [-] Linux's lowest priority


@dataclass(frozen=True)
class CpuShare:
    """A policy and the niceness increment it uses (only under ``nice``)."""

    policy: CpuPolicy  # [-] normal | nice | idle (see the module's docstring)
    nice: int  # [-] added to every thread's niceness under ``nice``, 0..19

    def __post_init__(self) -> None:
        check_cpu_share(self.policy, self.nice)


def check_cpu_share(policy: str, nice: int) -> None:
    """A ValueError naming the field when ``policy`` or ``nice`` is out of range (for config
    dataclasses' ``__post_init__``)."""
    if policy not in POLICIES:
        raise ValueError(f"cpu_policy must be one of {list(POLICIES)}, got {policy!r}")
    if not 0 <= nice <= MAX_NICE:
        raise ValueError(f"nice must be 0..{MAX_NICE}, got {nice}")


def _threads() -> list[int]:
    """This process's thread ids (0, the caller, where /proc is absent)."""
    tasks = Path("/proc/self/task")
    return [int(p.name) for p in tasks.iterdir()] if tasks.is_dir() else [0]


def renice(increment: int) -> None:
    """Lower every thread of this process by ``increment`` (Linux niceness is per thread);
    later threads inherit it from their creators."""
    if increment <= 0 or not hasattr(os, "setpriority"):
        return
    for tid in _threads():
        try:
            now = os.getpriority(os.PRIO_PROCESS, tid)
            os.setpriority(os.PRIO_PROCESS, tid, min(MAX_NICE, now + increment))
        except OSError:  # a thread that ended meanwhile
            continue


def sched_idle() -> bool:
    """Every thread of this process under SCHED_IDLE; False where the OS has none."""
    policy = getattr(os, "SCHED_IDLE", None)
    if policy is None or not hasattr(os, "sched_setscheduler"):
        return False
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(0))
        except ProcessLookupError:  # a thread that ended meanwhile
            continue
    return True


def lower_autogroup(nice: int) -> bool:
    """This session's autogroup to niceness ``nice`` (0..19), if this process leads its own
    session and the kernel has autogroups; whether it did."""
    group = Path("/proc/self/autogroup")
    if not group.is_file() or os.getsid(0) != os.getpid():
        return False
    try:
        group.write_text(str(nice))
    except OSError:  # a kernel without the knob's write side, or a policy that forbids it
        return False
    return True


def apply_cpu_policy(share: CpuShare) -> str:
    """Apply ``share`` to this process; what it now runs at, for a log line."""
    if share.policy == "normal":
        return "normal"
    if share.policy == "idle" and sched_idle():
        said = "SCHED_IDLE (only on an otherwise idle core)"
        lowered = share.nice > 0 and lower_autogroup(share.nice)
        return said + (f", its session's autogroup at nice {share.nice}" if lowered else "")
    renice(share.nice)
    said = f"nice +{share.nice}"
    said += " (this OS has no SCHED_IDLE)" if share.policy == "idle" else ""
    lowered = lower_autogroup(share.nice)
    return said + (f", its session's autogroup at nice {share.nice}" if lowered else "")


def finish_share() -> str:
    """Give a stopping process back what it can of a normal share, so that it finishes its
    files however busy the machine is (at nice 10 beside four busy processes the recorder
    missed `zennav up`'s 5 s grace and left a torn file): its session's autogroup to nice 0
    where it leads its session, and every thread back to SCHED_OTHER. Either needs privileges
    (CAP_SYS_NICE, or an RLIMIT_NICE that allows it); without them the process stays as it
    was. What it did, for a log line."""
    done = []
    group = Path("/proc/self/autogroup")
    if group.is_file() and os.getsid(0) == os.getpid():
        try:
            group.write_text("0")
            done.append("its session's autogroup at nice 0")
        except OSError:
            pass
    other = getattr(os, "SCHED_OTHER", None)
    if other is not None and hasattr(os, "sched_setscheduler"):
        moved = 0
        for tid in _threads():
            try:
                if os.sched_getscheduler(tid) != other:
                    os.sched_setscheduler(tid, other, os.sched_param(0))
                    moved += 1
            except ProcessLookupError:  # a thread that ended meanwhile
                continue
            except PermissionError:
                break
        if moved:
            done.append(f"{moved} threads back to SCHED_OTHER")
    return ", ".join(done) if done else "unchanged (no privilege to raise it)"
