"""common.cpu: the CPU policies reach every thread of the process, including those made after
(each case in its own interpreter: a policy cannot be undone without privileges)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from common.cpu import CpuShare, check_cpu_share

# Runs in a child: one thread before the policy, one after; prints every thread's policy and
# niceness, and what apply_cpu_policy said.
PROBE = """
import json, os, sys, threading
from common.cpu import CpuShare, apply_cpu_policy
hold = threading.Event()
before = threading.Thread(target=hold.wait); before.start()
try:
    said = apply_cpu_policy(CpuShare(sys.argv[1], int(sys.argv[2])))
    after = threading.Thread(target=hold.wait); after.start()
    tids = [int(t) for t in os.listdir("/proc/self/task")]
    print(json.dumps({"said": said, "threads": len(tids),
        "policies": sorted({os.sched_getscheduler(t) for t in tids}),
        "nice": sorted({os.getpriority(os.PRIO_PROCESS, t) for t in tids})}))
    ag = "/proc/self/autogroup"
    # Empty in the kernel's root autogroup (a process tree that never called setsid).
    words = open(ag).read().split() if os.path.exists(ag) else []
    print(json.dumps({"autogroup_nice": words[-1] if words else None}))
finally:
    hold.set()  # an error must not leave the child waiting on its own threads
"""

linux_only = pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="needs SCHED_IDLE")


def probe(policy: str, nice: int, own_session: bool = False) -> dict[str, object]:
    r = subprocess.run(
        [sys.executable, "-c", PROBE, policy, str(nice)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
        start_new_session=own_session,
    )
    lines = r.stdout.splitlines()
    doc: dict[str, object] = {**json.loads(lines[0]), **json.loads(lines[1])}
    return doc


@linux_only
def test_idle_puts_every_thread_under_sched_idle_and_new_ones_inherit_it() -> None:
    got = probe("idle", 10)
    assert got["threads"] == 3
    assert got["policies"] == [os.SCHED_IDLE]
    assert got["nice"] == [os.getpriority(os.PRIO_PROCESS, 0)]  # idle leaves niceness alone
    assert got["said"] == "SCHED_IDLE (only on an otherwise idle core)"  # its session is ours
    if got["autogroup_nice"] is not None:
        assert got["autogroup_nice"] == str(ours_autogroup_nice())


@linux_only
def test_a_session_leader_lowers_its_autogroup_too() -> None:
    if not os.path.exists("/proc/self/autogroup"):
        pytest.skip("no autogroups in this kernel")
    idle = probe("idle", 10, own_session=True)
    assert idle["policies"] == [os.SCHED_IDLE]
    assert idle["autogroup_nice"] == "10"  # its session's fair share lowered too
    assert (
        idle["said"]
        == "SCHED_IDLE (only on an otherwise idle core), its session's autogroup at nice 10"
    )
    assert probe("idle", 0, own_session=True)["autogroup_nice"] == "0"
    niced = probe("nice", 7, own_session=True)
    assert niced["autogroup_nice"] == "7"
    assert niced["said"] == "nice +7, its session's autogroup at nice 7"
    assert probe("normal", 7, own_session=True)["autogroup_nice"] == "0"


def ours_autogroup_nice() -> int:
    """This test process's autogroup niceness (a child in our session must leave it alone);
    only asked when the child found one, so ours, in the same session, is there too."""
    with open("/proc/self/autogroup") as f:
        return int(f.read().split()[-1])


@linux_only
def test_nice_lowers_every_thread_and_keeps_the_normal_policy() -> None:
    base = os.getpriority(os.PRIO_PROCESS, 0)
    got = probe("nice", 4)
    assert got["policies"] == [os.SCHED_OTHER]
    assert got["nice"] == [min(19, base + 4)]  # the caller, the older and the newer thread
    assert got["said"] == "nice +4"


@linux_only
def test_normal_changes_nothing() -> None:
    got = probe("normal", 10)
    assert got["policies"] == [os.sched_getscheduler(0)]
    assert got["nice"] == [os.getpriority(os.PRIO_PROCESS, 0)]
    assert got["said"] == "normal"


@pytest.mark.parametrize(
    ("policy", "nice", "match"),
    [
        ("lazy", 0, "cpu_policy must be one of"),
        ("nice", 20, "nice must be 0..19"),
        ("idle", -1, "nice must be 0..19"),
    ],
)
def test_bad_shares_name_the_field(policy: str, nice: int, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        check_cpu_share(policy, nice)
    with pytest.raises(ValueError, match=match):
        CpuShare(policy, nice)  # type: ignore[arg-type]  # what a bad YAML value would be


FINISH = """
import json, os, threading
from common.cpu import CpuShare, apply_cpu_policy, finish_share
hold = threading.Event()
t = threading.Thread(target=hold.wait); t.start()
try:
    apply_cpu_policy(CpuShare("idle", 10))
    group = lambda: open("/proc/self/autogroup").read().split()[-1]
    tasks = lambda: sorted({os.sched_getscheduler(int(x)) for x in os.listdir("/proc/self/task")})
    before = (group(), tasks())
    said = finish_share()
    after = (group(), tasks())
    print(json.dumps({"before": before, "after": after, "said": said}))
finally:
    hold.set()
"""


@linux_only
@pytest.mark.skipif(os.geteuid() != 0, reason="taking a share back needs privileges")
def test_a_stopping_process_takes_a_normal_share_back() -> None:
    if not os.path.exists("/proc/self/autogroup"):
        pytest.skip("no autogroups in this kernel")
    r = subprocess.run(
        [sys.executable, "-c", FINISH],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
        start_new_session=True,
    )
    got = json.loads(r.stdout)
    assert got["before"] == ["10", [os.SCHED_IDLE]]
    assert got["after"] == ["0", [os.SCHED_OTHER]]
    assert got["said"] == "its session's autogroup at nice 0, 2 threads back to SCHED_OTHER"
