"""common.messages: construction validates and normalises, equality compares arrays.

Some constructions here are mistyped on purpose: they are what a careless caller passes.
"""

from __future__ import annotations

import dataclasses
import math

import msgpack
import numpy as np
import pytest

from common import messages as m
from common.codec import decode, encode
from common.grid import OccupancyGrid
from tests.common.message_samples import of_type, samples

H = m.Header(stamp=12.5, seq=3)


def test_every_message_type_is_listed_and_has_a_header_first() -> None:
    found: set[type] = {
        obj
        for obj in vars(m).values()
        if isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == m.__name__
    }
    assert found == set(m.MESSAGE_TYPES)
    parts = {m.Header, m.Pose2D, m.TrackedObstacle}
    for cls in found - parts:
        first = dataclasses.fields(cls)[0]
        assert first.name == "header", cls
    for cls in found:
        assert issubclass(cls, m.Message)
        assert cls.__dataclass_params__.frozen  # type: ignore[attr-defined]


def test_messages_are_frozen() -> None:
    twist = m.Twist(H, 0.5, 0.1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        twist.v = 1.0  # type: ignore[misc]


def test_numbers_are_normalised() -> None:
    pose = m.Pose2D(1, np.float32(2.5), np.int64(0))
    assert (pose.x, pose.y, pose.yaw) == (1.0, 2.5, 0.0)
    assert all(type(v) is float for v in (pose.x, pose.y, pose.yaw))
    header = m.Header(0, np.int64(7))
    assert type(header.stamp) is float
    assert type(header.seq) is int
    goal = m.Goal(H, 1, 2, 0.5)
    assert goal.yaw == 0.5
    assert m.Goal(H, 1, 2).yaw is None
    assert m.MapMsg(H, 1, 1, 1, [2, 3], bytearray(1)).origin == (2.0, 3.0)


@pytest.mark.parametrize(
    ("build", "where"),
    [
        (lambda: m.Header(math.nan, 0), "Header.stamp"),
        (lambda: m.Header(-1.0, 0), "Header.stamp"),
        (lambda: m.Header(0.0, -1), "Header.seq"),
        (lambda: m.Header(0.0, 1.5), "Header.seq"),
        (lambda: m.Header(0.0, True), "Header.seq"),
        (lambda: m.Pose2D(math.inf, 0, 0), "Pose2D.x"),
        (lambda: m.Pose2D(0, "1", 0), "Pose2D.y"),
        (lambda: m.Pose2D(0, 0, None), "Pose2D.yaw"),
        (lambda: m.PoseStamped(H, m.Twist(H, 0, 0)), "PoseStamped.pose"),  # type: ignore[arg-type]
        (lambda: m.Twist(H, False, 0), "Twist.v"),
        (lambda: m.MapMsg(H, 0, 1, 1.0, (0, 0), b""), "MapMsg.width"),
        (lambda: m.MapMsg(H, 4097, 1, 1.0, (0, 0), bytes(4097)), "MapMsg.width"),
        (lambda: m.MapMsg(H, 2, 2, 0.0, (0, 0), bytes(4)), "MapMsg.resolution"),
        (lambda: m.MapMsg(H, 2, 2, 1.0, (0, 0), bytes(3)), "MapMsg.data"),
        (lambda: m.MapMsg(H, 2, 2, 1.0, (0, 0), bytes([0, 1, 2, 0])), "MapMsg.data"),
        (lambda: m.MapMsg(H, 2, 2, 1.0, (0,), bytes(4)), "MapMsg.origin"),
        (lambda: m.MapMsg(H, 2, 2, 1.0, (0, math.nan), bytes(4)), "MapMsg.origin"),
        (lambda: m.MapMsg(H, 2, 2, 1.0, (0, 0), "abcd"), "MapMsg.data"),
        (lambda: m.PathMsg(H, np.zeros((3, 3)), np.zeros((0, 2))), "PathMsg.poses"),
        (lambda: m.PathMsg(H, np.zeros((3, 2)), np.full((1, 2), np.nan)), "PathMsg.key_points"),
        (lambda: m.PathMsg(H, np.array([["a", "b"]]), np.zeros((0, 2))), "PathMsg.poses"),
        (lambda: m.KeyPoint(H, 0, 0, 0, 1.5, 0, "following"), "KeyPoint.progress"),
        (lambda: m.KeyPoint(H, -1, 0, 0, 0.5, 0, "following"), "KeyPoint.index"),
        (lambda: m.KeyPoint(H, 0, 0, 0, 0.5, -1, "following"), "KeyPoint.remaining"),
        (lambda: m.KeyPoint(H, 0, 0, 0, 0.5, 0, "x" * 4097), "KeyPoint.state"),
        (lambda: m.KeyPoint(H, 0, 0, 0, 0.5, 0, "tracking"), "KeyPoint.state"),  # type: ignore[arg-type]
        (lambda: m.MapMsg(H, 1, 1, 1.0, (0, 0), bytes(1), -1), "MapMsg.version"),
        (lambda: m.PathMsg(H, np.zeros((1, 2)), np.zeros((1, 2)), -1), "PathMsg.map_version"),
        (lambda: m.PathMsg(H, np.zeros((1, 2)), np.zeros((1, 2)), 0, -1), "PathMsg.goal_id"),
        (lambda: m.Goal(H, 1.0, 2.0, None, -1), "Goal.id"),
        (lambda: m.Goal(H, 1.0, 2.0, None, 1.5), "Goal.id"),  # type: ignore[arg-type]
        (lambda: m.GoalStatus(H, -1, 0, 0, None, "accepted", ""), "GoalStatus.id"),
        (lambda: m.GoalStatus(H, 1, 0, 0, None, "done", ""), "GoalStatus.state"),  # type: ignore[arg-type]
        (lambda: m.GoalStatus(H, 1, 0, 0, math.nan, "active", ""), "GoalStatus.yaw"),
        (lambda: m.GoalStatus(H, 1, 0, 0, None, "aborted", None), "GoalStatus.reason"),  # type: ignore[arg-type]
        (lambda: m.SimOutcome(H, "crashed", "", 0, 0, 0, 0), "SimOutcome.state"),  # type: ignore[arg-type]
        (lambda: m.SimOutcome(H, "running", "", 0, 0, -0.1, 0), "SimOutcome.distance_to_goal"),
        (lambda: m.SimOutcome(H, "running", "", 0, 0, 1.0, 1.5), "SimOutcome.progress"),
        (lambda: m.SimOutcome(H, "running", "", math.inf, 0, 1.0, 0.5), "SimOutcome.x"),
        (lambda: m.Scan(H, 0, 0.1, 0.0, np.zeros(3)), "Scan.range_max"),
        (lambda: m.Scan(H, 0, 0.1, 5.0, np.array([1.0, 6.0])), "Scan.ranges"),
        (lambda: m.Scan(H, 0, 0.1, 5.0, np.array([-1.0])), "Scan.ranges"),
        (lambda: m.Scan(H, 0, 0.1, 5.0, np.zeros(10_001)), "Scan.ranges"),
        (lambda: m.Scan(H, 0, 0.1, 5.0, np.zeros((2, 2))), "Scan.ranges"),
        (lambda: m.TrackedObstacle(-1, 0, 0, 0, 0, 1), "TrackedObstacle.id"),
        (lambda: m.TrackedObstacle(1, 0, 0, 0, 0, -1), "TrackedObstacle.radius"),
        (lambda: m.TrackedObstacles(H, (H,)), "TrackedObstacles.obstacles"),  # type: ignore[arg-type]
        (lambda: m.TrackedObstacles(H, None), "TrackedObstacles.obstacles"),  # type: ignore[arg-type]
        (lambda: m.PlanResult(H, "maybe", "", 0, 0, 0, []), "PlanResult.status"),  # type: ignore[arg-type]
        (lambda: m.PlanResult(H, "ok", "", -1, 0, 0, []), "PlanResult.length"),
        (lambda: m.PlanResult(H, "ok", "", 0, -1, 0, []), "PlanResult.expanded"),
        (lambda: m.PlanResult(H, "ok", "", 0, 0, 0, [], -1), "PlanResult.goal_id"),
        (lambda: m.ServiceStatus(H, "", 1, "h", "ready", 0, 0), "ServiceStatus.name"),
        (lambda: m.ServiceStatus(H, "s", 1, "h", "dead", 0, 0), "ServiceStatus.state"),  # type: ignore[arg-type]
        (lambda: m.ServiceStatus(H, "s", 1, "h", "ready", 0, -2), "ServiceStatus.dropped"),
        (lambda: m.ServiceStatus(H, "s", 1, "h", "ready", 0, 0, 5), "ServiceStatus.detail"),  # type: ignore[arg-type]
    ],
)
def test_bad_fields_are_message_errors_naming_type_and_field(build: object, where: str) -> None:
    with pytest.raises(m.MessageError) as info:
        build()  # type: ignore[operator]
    assert str(info.value).startswith(where + ":")
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_arrays_are_private_read_only_copies_with_the_documented_dtype() -> None:
    poses = np.array([[0, 0], [1, 1]], dtype=np.int32)
    path = m.PathMsg(H, poses, [])
    assert path.poses.dtype == np.float64
    assert path.poses.shape == (2, 2)
    assert path.key_points.shape == (0, 2)
    assert not path.poses.flags.writeable
    poses[0, 0] = 9
    assert path.poses[0, 0] == 0.0
    scan = m.Scan(H, -1.0, 0.5, 4.0, [1.0, 2.0, 4.0])
    assert scan.ranges.dtype == np.float32
    assert scan.ranges.shape == (3,)


def test_equality() -> None:
    a = m.PathMsg(H, np.zeros((2, 2)), np.ones((1, 2)))
    b = m.PathMsg(H, np.zeros((2, 2)), np.ones((1, 2)))
    c = m.PathMsg(H, np.zeros((2, 2)), np.zeros((1, 2)))
    assert a == b
    assert m.messages_equal(a, b)
    assert a != c
    assert not m.messages_equal(a, c)
    assert not m.messages_equal(a, m.Twist(H, 0, 0))
    assert m.Twist(H, 1, 2) == m.Twist(m.Header(12.5, 3), 1.0, 2.0)
    assert hash(m.Twist(H, 1, 2)) == hash(m.Twist(H, 1, 2))  # array-free types stay hashable
    with pytest.raises(TypeError):
        hash(a)


def test_map_round_trips_an_occupancy_grid() -> None:
    blocked = np.zeros((3, 4), dtype=np.bool_)
    blocked[0, 3] = True  # top-right
    grid = OccupancyGrid(blocked, resolution=0.5, origin=(10.0, 20.0))
    msg = m.MapMsg.from_grid(H, grid)
    assert (msg.width, msg.height, msg.resolution, msg.origin) == (4, 3, 0.5, (10.0, 20.0))
    assert msg.data[3] == 1  # row 0 = top, row-major
    back = msg.to_grid(source="bus")
    assert np.array_equal(back.blocked, blocked)
    assert (back.resolution, back.origin, back.source) == (0.5, (10.0, 20.0), "bus")


# ---------------------------------------------------------------- the goal and the sim's verdict


def test_goal_status_is_open_while_accepted_or_active() -> None:
    def status(state: m.GoalState) -> m.GoalStatus:
        return m.GoalStatus(H, 4, 1.0, 2.0, None, state, "")

    assert [status(s).open for s in ("accepted", "active", "succeeded", "aborted")] == [
        True,
        True,
        False,
        False,
    ]
    g = m.GoalStatus(H, np.int64(4), 1, 2, 0.5, "aborted", "no_path: walled off")
    assert (g.id, g.x, g.y, g.yaw, g.reason) == (4, 1.0, 2.0, 0.5, "no_path: walled off")
    assert type(g.id) is int
    assert type(g.x) is float


def test_new_fields_default_to_zero_and_empty() -> None:
    """Goal ids, map versions and the status detail may be left out when building one."""
    assert m.Goal(H, 1.0, 2.0).id == 0
    assert m.MapMsg(H, 1, 1, 1.0, (0, 0), bytes(1)).version == 0
    path = m.PathMsg(H, np.zeros((1, 2)), np.zeros((1, 2)))
    assert (path.map_version, path.goal_id) == (0, 0)
    assert m.PlanResult(H, "ok", "", 0, 0, 0, []).goal_id == 0
    assert m.ServiceStatus(H, "s", 1, "h", "ready", 0, 0).detail == ""
    assert m.MapMsg.from_grid(H, OccupancyGrid(np.zeros((1, 1), np.bool_)), 7).version == 7


@pytest.mark.parametrize("cls", m.MESSAGE_TYPES, ids=lambda c: c.__name__)
def test_every_wire_type_round_trips_through_the_codec(cls: type[m.Message]) -> None:
    assert of_type(cls), f"tests/common/message_samples.py has no {cls.__name__}"
    for msg in of_type(cls):
        assert type(msg) is cls
        payload = encode(msg)
        back = decode(cls, payload)
        assert type(back) is cls
        assert back == msg
        assert m.messages_equal(back, msg)
        assert encode(back) == payload


def test_a_goal_status_is_not_a_sim_outcome_on_the_wire() -> None:
    from common.codec import DecodeError

    payload = encode(m.GoalStatus(H, 9, 3.0, 4.0, None, "active", ""))
    with pytest.raises(DecodeError):
        decode(m.SimOutcome, payload)


def test_the_enumerated_values_on_the_wire_are_the_recorded_ones() -> None:
    """Recordings and other releases carry these strings: a renamed value would not decode."""
    assert [s.value for s in m.PlanStatus] == [
        "ok",
        "start_blocked",
        "goal_blocked",
        "no_path",
        "cancelled",
        "error",
    ]
    assert [s.value for s in m.FollowState] == ["following", "blocked", "arrived"]
    assert [s.value for s in m.SimState] == [
        "paused",
        "running",
        "reached",
        "timeout",
        "collision",
        "lost",
    ]
    assert [s.value for s in m.LocalState] == [
        "driving",
        "rotating",
        "evading",
        "braking",
        "recovering",
        "stuck",
    ]
    assert {s for s in m.SimState if s.ended} == {
        m.SimState.REACHED,
        m.SimState.TIMEOUT,
        m.SimState.COLLISION,
        m.SimState.LOST,
    }


def test_an_enum_field_holds_its_member_and_travels_as_its_value() -> None:
    seen = set()
    for msg in samples():
        cls = type(msg)
        for wf in m.wire_fields(cls):
            if wf.enum is None:
                continue
            seen.add((cls, wf.name, wf.enum))
            assert (wf.kind, wf.choices) == ("choice", {s.value for s in wf.enum})
            value = getattr(msg, wf.name)
            assert type(value) is wf.enum  # the samples give plain strings
            assert getattr(decode(cls, encode(msg)), wf.name) is value
    assert seen == {
        (m.PlanResult, "status", m.PlanStatus),
        (m.KeyPoint, "state", m.FollowState),
        (m.SimOutcome, "state", m.SimState),
        (m.LocalPlannerStatus, "state", m.LocalState),
    }


def test_a_member_travels_as_its_plain_string() -> None:
    msg = m.SimOutcome(H, m.SimState.COLLISION, "static", 1.0, 2.0, 0.5, 0.25)
    assert msgpack.packb({"state": "collision"})[1:] in encode(msg)  # the pair, no map header
    assert msg == m.SimOutcome(H, "collision", "static", 1.0, 2.0, 0.5, 0.25)
