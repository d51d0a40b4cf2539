"""common.topics: every key under zennav/<robot>, safe names only."""

from __future__ import annotations

import dataclasses

import pytest
import zenoh

from common.topics import TopicError, Topics

KEYS = (
    "map",
    "pose",
    "cmd_vel",
    "scan",
    "obstacles",
    "goal",
    "replan",
    "path",
    "keypoint",
    "plan_result",
    "candidates",
    "clock",
)


def test_default_robot_namespace() -> None:
    t = Topics()
    assert t.robot == "robot0"
    assert t.root == "zennav/robot0"
    assert t.map == "zennav/robot0/map"
    assert t.cmd_vel == "zennav/robot0/cmd_vel"
    assert t.plan_result == "zennav/robot0/plan_result"
    assert t.status("global_planner") == "zennav/robot0/status/global_planner"
    assert t.alive("sim") == "zennav/robot0/alive/sim"
    assert t.alive_prefix == "zennav/robot0/alive"


@pytest.mark.parametrize("robot", ["robot0", "r-2", "Robot_B"])
def test_every_key_is_namespaced_distinct_and_a_valid_key_expression(robot: str) -> None:
    t = Topics(robot)
    keys = [getattr(t, name) for name in KEYS] + [t.status("svc"), t.alive("svc")]
    assert len(set(keys)) == len(keys)
    for key in keys:
        assert key.startswith(f"zennav/{robot}/")
        assert str(zenoh.KeyExpr(key)) == key  # canonical, no wildcard
        assert "*" not in key
        assert zenoh.KeyExpr(t.everything).includes(key)
    assert zenoh.KeyExpr(t.status_all).includes(t.status("svc"))
    assert not zenoh.KeyExpr(Topics("other").everything).intersects(t.pose)


def test_robots_do_not_share_keys() -> None:
    a, b = Topics("a"), Topics("b")
    assert {getattr(a, k) for k in KEYS}.isdisjoint({getattr(b, k) for k in KEYS})


@pytest.mark.parametrize(
    "name", ["", "robot/0", "robot*", "**", "a b", "r$0", "ünï", "robot0\n", "a?b", "#", 7]
)
def test_bad_robot_names_are_rejected(name: object) -> None:
    with pytest.raises(TopicError, match="robot name"):
        Topics(name)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["", "a/b", "*", "x y"])
def test_bad_service_names_are_rejected(name: str) -> None:
    with pytest.raises(TopicError, match="service name"):
        Topics().status(name)
    with pytest.raises(TopicError, match="service name"):
        Topics().alive(name)


def test_service_of_a_liveliness_key() -> None:
    t = Topics("r1")
    assert t.service_of(t.alive("local_planner")) == "local_planner"
    with pytest.raises(TopicError):
        t.service_of(Topics("r2").alive("local_planner"))


def test_topics_is_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        Topics().robot = "x"  # type: ignore[misc]
