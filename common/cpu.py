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
services `zennav up` starts do) therefore puts its autogroup at ``nice`` too; one that shares
its session (a command run in a terminal) leaves the session alone. ``idle`` leaves the
autogroup as it is: a loop thread that wakes still preempts the observer at once (that check
is per thread), while under saturation the observer keeps its session's share and so keeps up
and finishes its files (with its autogroup at nice 19 too, a saturated machine starved the
rerun_sink so that it was killed before it finished its .rrd).

Going back from ``idle`` or from a higher niceness needs privileges, so a process cannot undo
this; it is set once, at start.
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
        return "SCHED_IDLE (only on an otherwise idle core)"
    renice(share.nice)
    said = f"nice +{share.nice}"
    said += " (this OS has no SCHED_IDLE)" if share.policy == "idle" else ""
    lowered = lower_autogroup(share.nice)
    return said + (f", its session's autogroup at nice {share.nice}" if lowered else "")
