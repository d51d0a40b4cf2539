"""common.topics: every key under zennav/<robot>, safe names only."""

from __future__ import annotations

import dataclasses

import pytest
import zenoh

from common import messages as m
from common.bus import MemoryBus, MemoryNetwork
from common.topics import REGISTRY, Key, TopicError, Topics, TopicTypeError, _Key, topic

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
    "odom",
    "goal_status",
    "sim_outcome",
    "vehicle",
    "local_status",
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
    assert t.goal_status == "zennav/robot0/goal_status"
    assert t.sim_outcome == "zennav/robot0/sim_outcome"  # one name: the key is the topic's
    assert t.odom == "zennav/robot0/odom"
    assert t.clock == "zennav/robot0/clock"
    assert not hasattr(t, "plan_map")  # the Path names its map version instead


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


# ---------------------------------------------------------------- the registry


def test_the_registry_covers_every_key_of_topics_once() -> None:
    names = [spec.name for spec in REGISTRY]
    assert len(set(names)) == len(names)
    assert len({spec.suffix for spec in REGISTRY}) == len(REGISTRY)
    assert set(names) == {*KEYS, "status"}
    t = Topics("r9")
    for spec in REGISTRY:
        assert topic(spec.name) is spec
        if spec.name == "status":
            assert t.key("status") == t.status_all
        else:
            assert t.key(spec.name) == getattr(t, spec.name)
    with pytest.raises(KeyError):
        topic("plan_map")


def test_the_registry_types_and_deliveries() -> None:
    types = {spec.name: spec.type for spec in REGISTRY}
    assert types == {
        "map": m.MapMsg,
        "pose": m.PoseStamped,
        "odom": m.Twist,
        "cmd_vel": m.Twist,
        "scan": m.Scan,
        "obstacles": m.TrackedObstacles,
        "goal": m.Goal,
        "goal_status": m.GoalStatus,
        "replan": m.ReplanRequest,
        "path": m.PathMsg,
        "keypoint": m.KeyPoint,
        "plan_result": m.PlanResult,
        "candidates": m.Candidates,
        "clock": m.Header,
        "sim_outcome": m.SimOutcome,
        "status": m.ServiceStatus,
        "vehicle": m.VehicleStatus,
        "local_status": m.LocalPlannerStatus,
    }
    served = {s.name for s in REGISTRY if s.served}
    assert served == {"map", "goal_status", "vehicle", "local_status"}  # late joiners ask
    droppable = {s.name for s in REGISTRY if s.delivery == "droppable"}
    assert droppable == {
        "pose",
        "odom",
        "cmd_vel",
        "scan",
        "obstacles",
        "keypoint",
        "candidates",
        "clock",
    }
    assert all(s.delivery in ("reliable", "droppable") for s in REGISTRY)
    assert all(s.doc for s in REGISTRY)


def test_spec_of_finds_the_topic_of_a_key() -> None:
    t = Topics("r1")
    for spec in REGISTRY:
        key = t.status("map_server") if spec.name == "status" else t.key(spec.name)
        assert t.spec_of(key) is spec, key
    assert t.spec_of(Topics("r2").pose) is None  # another robot
    assert t.spec_of("zennav/r1/nothing") is None
    assert t.spec_of("zennav/r1") is None
    assert t.spec_of("zennav/r1/status/a/b") is None  # one service name, no deeper
    assert t.spec_of("zennav/r1/sim") is None
    assert t.spec_of(t.alive("map_server")) is None  # tokens are not topics


# ---------------------------------------------------------------- typed keys


def test_every_key_of_topics_carries_its_registry_type() -> None:
    t = Topics("typed")
    for spec in REGISTRY:
        key = t.key(spec.name)
        assert isinstance(key, Key)
        assert key.msg_type is spec.type
        if spec.name != "status":
            attr = getattr(t, spec.name)
            assert attr == key
            assert attr.msg_type is spec.type
    assert t.status("svc").msg_type is m.ServiceStatus
    assert t.status_all.msg_type is m.ServiceStatus
    assert t.pose == "zennav/typed/pose"  # still the key expression, as a str
    assert {t.pose: 1}["zennav/typed/pose"] == 1


def test_a_subscription_of_the_wrong_type_fails_when_it_is_made() -> None:
    t = Topics("typed")
    bus = MemoryBus(MemoryNetwork())
    got: list[m.PoseStamped] = []
    with pytest.raises(TopicTypeError, match="zennav/typed/pose carries PoseStamped, not Scan"):
        bus.subscribe(t.pose, m.Scan, lambda _m: None)  # type: ignore[misc]
    with pytest.raises(TopicTypeError, match="carries Scan, not PoseStamped"):
        bus.get(t.scan, m.PoseStamped, timeout=0.01)  # type: ignore[misc]
    bus.subscribe(t.pose, m.PoseStamped, got.append)
    pose = m.PoseStamped(m.Header(1.0, 1), m.Pose2D(1.0, 2.0, 0.0))
    with pytest.raises(TopicTypeError, match="carries PoseStamped, not Twist"):
        bus.publish(t.pose, m.Twist(m.Header(1.0, 1), 0.0, 0.0))  # type: ignore[misc]
    bus.publish(t.pose, pose)
    assert got == [pose]
    # odom and cmd_vel share a type: the key, not the type, tells them apart
    bus.publish(t.odom, m.Twist(m.Header(1.0, 1), 0.0, 0.0))


def test_a_plain_key_takes_any_type_and_the_topics_class_agrees_with_the_registry() -> None:
    bus = MemoryBus(MemoryNetwork())
    got: list[m.Header] = []
    bus.subscribe("raw/key", m.Header, got.append)  # type: ignore[arg-type]
    bus.publish("raw/key", m.Header(2.0, 1))  # type: ignore[arg-type]
    assert got == [m.Header(2.0, 1)]
    with pytest.raises(TopicTypeError, match=r"Topics\.pose: the registry says PoseStamped"):
        _Key(m.Scan).__set_name__(Topics, "pose")  # what a class body with it runs
