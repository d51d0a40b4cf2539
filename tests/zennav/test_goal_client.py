"""The goal client on the in-memory bus: when it sends a goal again, and under which id."""

from __future__ import annotations

import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.messages import Goal, GoalState, GoalStatus, Header, ServiceStatus
from common.topics import Topics
from zennav.goal_client import GOAL_HOLDER, Deadline, GoalClient, Heard, Resent, listen

T = Topics("gc")


class Holder:
    """A stand-in for the keypoint_manager: takes goals, serves its goal status."""

    def __init__(self, net: MemoryNetwork, pid: int = 100) -> None:
        self.bus = MemoryBus(net)
        self.goals: list[Goal] = []
        self.held: GoalStatus | None = None
        self.bus.subscribe(T.goal, Goal, self.goals.append)
        self.bus.serve(T.goal_status, lambda: self.held)
        self.heartbeat(pid)

    def heartbeat(self, pid: int) -> None:
        self.bus.publish(
            T.status(GOAL_HOLDER),
            ServiceStatus(Header(0.0, 1), GOAL_HOLDER, pid, "host", "ready", 1.0, 0),
        )

    def hold(self, goal: Goal, state: GoalState = "accepted", publish: bool = True) -> None:
        self.held = GoalStatus(Header(0.0, 1), goal.id, goal.x, goal.y, goal.yaw, state, "")
        if publish:
            self.bus.publish(T.goal_status, self.held)


@pytest.fixture
def rig() -> tuple[Holder, GoalClient]:
    net = MemoryNetwork()
    holder = Holder(net)
    bus = MemoryBus(net)
    heard = Heard()
    listen(bus, T, heard)
    holder.heartbeat(100)  # heard by the client now
    return holder, GoalClient(bus, T, heard, resend_after=0.0, stamp=lambda: 7.5)


def test_a_goal_goes_out_once_with_a_fresh_id_and_the_callers_stamp(
    rig: tuple[Holder, GoalClient],
) -> None:
    holder, client = rig
    gid = client.send(3.0, 4.0, 0.5)
    assert [(g.id, g.x, g.y, g.yaw, g.header.stamp) for g in holder.goals] == [
        (gid, 3.0, 4.0, 0.5, 7.5)
    ]
    assert 0 < gid < 2**31
    assert client.status() is None  # not confirmed yet


def test_a_confirmed_goal_is_not_sent_again(rig: tuple[Holder, GoalClient]) -> None:
    holder, client = rig
    gid = client.send(3.0, 4.0)
    holder.hold(holder.goals[-1])
    assert client.confirm() is None
    assert len(holder.goals) == 1
    assert client.status() is not None
    assert client.status().id == gid  # type: ignore[union-attr]


def test_a_goal_the_holder_serves_but_whose_status_was_lost_is_not_sent_again(
    rig: tuple[Holder, GoalClient],
) -> None:
    holder, client = rig
    gid = client.send(3.0, 4.0)
    holder.hold(holder.goals[-1], publish=False)  # its status never reached the client
    assert client.confirm() is None
    assert len(holder.goals) == 1
    assert client.status() is not None
    assert client.status().id == gid  # type: ignore[union-attr]


def test_a_goal_the_holder_never_heard_goes_again_under_the_same_id(
    rig: tuple[Holder, GoalClient],
) -> None:
    holder, client = rig
    gid = client.send(3.0, 4.0)
    assert client.confirm() == Resent("has not confirmed it", gid)
    assert [g.id for g in holder.goals] == [gid, gid]
    assert [g.header.seq for g in holder.goals] == [1, 2]


def test_a_holder_that_restarted_gets_the_goal_under_a_new_id(
    rig: tuple[Holder, GoalClient],
) -> None:
    holder, client = rig
    gid = client.send(3.0, 4.0)
    holder.hold(holder.goals[-1])
    assert client.confirm() is None
    holder.held = None
    holder.heartbeat(101)  # a new process: it lost the goal
    resent = client.confirm()
    assert resent == Resent("restarted", gid)
    assert client.goal_id is not None
    assert client.goal_id != gid
    assert [(g.id, g.x, g.y) for g in holder.goals] == [(gid, 3.0, 4.0), (client.goal_id, 3.0, 4.0)]
    assert client.status() is None  # the new id is not confirmed yet
    assert client.confirm() == Resent("has not confirmed it", client.goal_id)  # same id again


def test_another_clients_goal_after_ours_was_confirmed_replaces_it(
    rig: tuple[Holder, GoalClient],
) -> None:
    holder, client = rig
    gid = client.send(3.0, 4.0)
    holder.hold(holder.goals[-1])
    assert client.replaced_by() is None
    other = Goal(Header(0.0, 1), 8.0, 9.0, None, gid + 1)
    holder.hold(other)
    replaced = client.replaced_by()
    assert replaced is not None
    assert (replaced.id, replaced.x, replaced.y) == (gid + 1, 8.0, 9.0)
    client.adopt(replaced)
    assert client.goal_id == gid + 1
    assert client.replaced_by() is None
    assert client.target == (3.0, 4.0, None)  # a restarted holder is sent our own goal


def test_a_restarted_holder_serving_another_open_goal_is_that_goal(
    rig: tuple[Holder, GoalClient],
) -> None:
    holder, client = rig
    gid = client.send(3.0, 4.0)
    holder.hold(holder.goals[-1])
    holder.hold(Goal(Header(0.0, 1), 8.0, 9.0, None, gid + 1), publish=False)
    holder.heartbeat(101)
    served = client.confirm()
    assert isinstance(served, GoalStatus)
    assert served.id == gid + 1
    assert len(holder.goals) == 1  # nothing sent again


def status(name: str, pid: int, state: str = "ready", busy: float = 0.0) -> ServiceStatus:
    return ServiceStatus(Header(0.0, 1), name, pid, "h", state, 1.0, 0, "", busy)  # type: ignore[arg-type]


D = Deadline(silent=3.0, stuck=10.0)


def test_a_late_heartbeat_is_a_hang_and_a_stuck_loop_is_one_once_ready(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    now = [1000.0]
    monkeypatch.setattr("zennav.goal_client.time.monotonic", lambda: now[0])
    net = MemoryNetwork()
    heard, svc = Heard(), MemoryBus(net)
    listen(MemoryBus(net), T, heard)
    token = svc.announce(T.alive("local_planner"))
    key = T.status("local_planner")
    assert heard.hung("local_planner", 7, D) is None  # not heard yet: starting, not hung
    svc.publish(key, status("local_planner", 7, "starting", busy=10.0))
    assert heard.hung("local_planner", 7, D) is None  # busy while starting (a first compile)
    now[0] += 3.5
    assert heard.hung("local_planner", 7, D) == "no heartbeat for 3.5 s"
    assert heard.hung("local_planner", 8, D) is None  # another process: not this one's
    svc.publish(key, status("local_planner", 7))
    assert heard.ready(("local_planner",), {"local_planner": 7}, {"local_planner": D}) == {
        "local_planner"
    }
    now[0] += 1.0
    svc.publish(key, status("local_planner", 7, busy=9.5))  # in one tick for 9.5 s
    assert heard.hung("local_planner", 7, D) is None
    now[0] += 0.75
    assert heard.hung("local_planner", 7, D) == "stuck in its work for 10.2 s"
    assert heard.ready(("local_planner",), {"local_planner": 7}, {"local_planner": D}) == set()
    assert heard.ready(
        ("local_planner",), {"local_planner": 7}, {"local_planner": Deadline(30.0, 30.0)}
    ) == {"local_planner"}
    token.undeclare()
