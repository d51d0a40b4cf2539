"""common.codec: every message round-trips; every bad payload is one DecodeError, nothing else."""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np
import pytest

from common import messages as m
from common.codec import (
    MAX_PAYLOAD,
    WIRE_VERSION,
    DecodeError,
    ReleaseMismatch,
    decode,
    encode,
    type_tag,
)
from tests.common.message_samples import H, first, samples

SAMPLES = samples()


def test_samples_cover_every_message_type() -> None:
    every: set[type] = {
        obj
        for obj in vars(m).values()
        if isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == m.__name__
    }
    covered: set[type] = {type(s) for s in SAMPLES}
    assert covered == every, f"no sample for {every - covered}"


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_round_trip(msg: m.Message) -> None:
    payload = encode(msg)
    assert isinstance(payload, bytes)
    back = decode(type(msg), payload)
    assert type(back) is type(msg)
    assert m.messages_equal(back, msg)
    assert back == msg
    assert encode(back) == payload  # canonical: the same message, the same bytes


def test_arrays_decode_read_only_with_the_documented_dtype() -> None:
    path = decode(m.PathMsg, encode(first(m.PathMsg)))
    assert path.poses.dtype == np.float64
    assert not path.poses.flags.writeable
    scan = decode(m.Scan, encode(first(m.Scan)))
    assert scan.ranges.dtype == np.float32


def test_encode_rejects_what_is_not_a_message() -> None:
    with pytest.raises(TypeError):
        encode({"x": 1})  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        decode(dict, b"")  # type: ignore[type-var]


# --- bad payloads ------------------------------------------------------------------------------


def doc(msg: m.Message) -> dict[str, Any]:
    out = msgpack.unpackb(encode(msg), raw=False)
    assert isinstance(out, dict)
    return out


def pack(obj: Any) -> bytes:
    out = msgpack.packb(obj, use_bin_type=True)
    assert isinstance(out, bytes)
    return out


def edited(msg: m.Message, edit: Callable[[dict[str, Any]], None]) -> bytes:
    d = doc(msg)
    edit(d)
    return pack(d)


def put(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """An edit that sets d[a][b]... = value for path "a.b..."."""

    def edit(d: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        for p in parents:
            d = d[p]
        d[last] = value

    return edit


def delete(name: str) -> Callable[[dict[str, Any]], None]:
    return lambda d: d.pop(name)


POSE = m.PoseStamped(H, m.Pose2D(1.0, 2.0, 0.5))
PATH = m.PathMsg(H, np.zeros((3, 2)), np.zeros((1, 2)))
SCAN = m.Scan(H, 0.0, 0.1, 5.0, np.ones(4, dtype=np.float32))
MAP = m.MapMsg(H, 2, 2, 1.0, (0.0, 0.0), bytes([0, 1, 1, 0]))
PLAN = m.PlanResult(H, "ok", "", 1.0, 1, 1.0, np.zeros((1, 2)))
STATUS = m.ServiceStatus(H, "sim", 1, "h", "ready", 1.0, 0)
OBSTACLES = m.TrackedObstacles(H, (m.TrackedObstacle(1, 0, 0, 0, 0, 0.2),))


def f64(rows: int, cols: int = 2, data: bytes | None = None) -> dict[str, Any]:
    raw = data if data is not None else bytes(8 * rows * cols)
    return {"dtype": "<f8", "shape": [rows, cols], "data": raw}


# Whole-payload failures: the message names the type.
GARBAGE: list[tuple[str, type[m.Message], bytes]] = [
    ("empty", m.PoseStamped, b""),
    ("not msgpack", m.PoseStamped, b"\xc1\xc1\xc1"),
    ("text", m.Twist, b"hello, world"),
    ("random", m.MapMsg, bytes(random.Random(3).randrange(256) for _ in range(64))),
    ("truncated", m.PoseStamped, encode(POSE)[:-3]),
    ("truncated array", m.PathMsg, encode(PATH)[:-8]),
    ("trailing bytes", m.PoseStamped, encode(POSE) + b"\x00"),
    ("not a map", m.PoseStamped, pack([1, 2, 3])),
    ("a number", m.Twist, pack(3.5)),
    ("deeply nested", m.Twist, b"\x91" * 5000),
    (
        "msgpack timestamp ext",
        m.Twist,
        pack({"_type": type_tag(m.Twist), "v": msgpack.Timestamp(1, 0)}),
    ),
    ("oversize bin", m.MapMsg, pack({"_type": type_tag(m.MapMsg), "data": bytes(4096 * 4096 + 1)})),
    (
        "oversize list",
        m.TrackedObstacles,
        pack({"_type": type_tag(m.TrackedObstacles), "obstacles": [0] * 10_001}),
    ),
    ("bad utf-8", m.ReplanRequest, b"\x82\xa5_type\xadReplanRequest\xa6reason\xa2\xff\xfe"),
]


@pytest.mark.parametrize(("cls", "payload"), [g[1:] for g in GARBAGE], ids=[g[0] for g in GARBAGE])
def test_garbage_is_a_decode_error_naming_the_type(cls: type[m.Message], payload: bytes) -> None:
    with pytest.raises(DecodeError) as info:
        decode(cls, payload)
    text = str(info.value)
    assert text.startswith(cls.__name__)
    assert "\n" not in text
    assert isinstance(info.value, ValueError)


# Field failures: the message names the type and the field ("Type.field: ...").
BAD_FIELDS: list[tuple[str, type[m.Message], bytes, str]] = [
    ("wrong type tag", m.PoseStamped, encode(m.Twist(H, 1, 2)), "PoseStamped._type"),
    ("missing type tag", m.PoseStamped, edited(POSE, delete("_type")), "PoseStamped._type"),
    ("missing field", m.PoseStamped, edited(POSE, delete("pose")), "PoseStamped.pose"),
    ("unknown field", m.PoseStamped, edited(POSE, put("extra", 1)), "PoseStamped.extra"),
    ("unknown nested", m.PoseStamped, edited(POSE, put("pose.z", 1.0)), "PoseStamped.pose.z"),
    (
        "NaN stamp",
        m.PoseStamped,
        edited(POSE, put("header.stamp", math.nan)),
        "PoseStamped.header.stamp",
    ),
    ("inf x", m.PoseStamped, edited(POSE, put("pose.x", math.inf)), "PoseStamped.pose.x"),
    (
        "NaN in array",
        m.PathMsg,
        edited(PATH, put("poses", f64(1, data=np.full(2, np.nan).tobytes()))),
        "PathMsg.poses",
    ),
    ("NaN in origin", m.MapMsg, edited(MAP, put("origin", [0.0, math.nan])), "MapMsg.origin"),
    ("string for float", m.Twist, edited(m.Twist(H, 1, 2), put("v", "fast")), "Twist.v"),
    (
        "float for int",
        m.PoseStamped,
        edited(POSE, put("header.seq", 1.5)),
        "PoseStamped.header.seq",
    ),
    (
        "bool for int",
        m.PoseStamped,
        edited(POSE, put("header.seq", True)),
        "PoseStamped.header.seq",
    ),
    ("negative seq", m.PoseStamped, edited(POSE, put("header.seq", -1)), "PoseStamped.header.seq"),
    ("part not a map", m.PoseStamped, edited(POSE, put("pose", [1, 2, 3])), "PoseStamped.pose"),
    ("str for bytes", m.MapMsg, edited(MAP, put("data", "abcd")), "MapMsg.data"),
    (
        "wrong dtype",
        m.PathMsg,
        edited(PATH, put("poses", {"dtype": "<f4", "shape": [3, 2], "data": bytes(24)})),
        "PathMsg.poses",
    ),
    (
        "big-endian dtype",
        m.Scan,
        edited(SCAN, put("ranges", {"dtype": ">f4", "shape": [4], "data": bytes(16)})),
        "Scan.ranges",
    ),
    (
        "shape/data mismatch",
        m.PathMsg,
        edited(PATH, put("poses", f64(3, data=bytes(32)))),
        "PathMsg.poses",
    ),
    ("wrong column count", m.PathMsg, edited(PATH, put("poses", f64(2, 3))), "PathMsg.poses"),
    (
        "wrong ndim",
        m.Scan,
        edited(SCAN, put("ranges", {"dtype": "<f4", "shape": [2, 2], "data": bytes(16)})),
        "Scan.ranges",
    ),
    (
        "negative shape",
        m.Scan,
        edited(SCAN, put("ranges", {"dtype": "<f4", "shape": [-1], "data": b""})),
        "Scan.ranges",
    ),
    (
        "array not a map",
        m.PathMsg,
        edited(PATH, put("key_points", [[0.0, 0.0]])),
        "PathMsg.key_points",
    ),
    (
        "array extra key",
        m.PathMsg,
        edited(PATH, put("poses", {**f64(1), "order": "F"})),
        "PathMsg.poses",
    ),
    (
        "range_max beyond float32",
        m.Scan,
        edited(SCAN, put("range_max", 1e39)),
        "Scan.range_max",
    ),
    ("map data short", m.MapMsg, edited(MAP, put("data", bytes(3))), "MapMsg.data"),
    ("map cell value", m.MapMsg, edited(MAP, put("data", bytes([0, 1, 7, 0]))), "MapMsg.data"),
    ("oversize map", m.MapMsg, edited(MAP, put("width", 5000)), "MapMsg.width"),
    (
        "oversize scan",
        m.Scan,
        edited(SCAN, put("ranges", {"dtype": "<f4", "shape": [10_001], "data": bytes(40_004)})),
        "Scan.ranges",
    ),
    ("oversize path", m.PathMsg, edited(PATH, put("poses", f64(1_000_001))), "PathMsg.poses"),
    (
        "huge shape, no data",
        m.PathMsg,
        edited(PATH, put("poses", {"dtype": "<f8", "shape": [2**62, 2], "data": b""})),
        "PathMsg.poses",
    ),
    (
        "oversize string",
        m.ReplanRequest,
        edited(m.ReplanRequest(H, "x"), put("reason", "y" * 4097)),
        "ReplanRequest.reason",
    ),
    ("bad plan status", m.PlanResult, edited(PLAN, put("status", "maybe")), "PlanResult.status"),
    (
        "bad service state",
        m.ServiceStatus,
        edited(STATUS, put("state", "dead")),
        "ServiceStatus.state",
    ),
    ("status not str", m.PlanResult, edited(PLAN, put("status", 1)), "PlanResult.status"),
    (
        "obstacle field",
        m.TrackedObstacles,
        edited(OBSTACLES, lambda d: d["obstacles"][0].update(radius=-1.0)),
        "TrackedObstacles.obstacles[0].radius",
    ),
    (
        "obstacles not list",
        m.TrackedObstacles,
        edited(OBSTACLES, put("obstacles", {})),
        "TrackedObstacles.obstacles",
    ),
    ("None not allowed", m.Twist, edited(m.Twist(H, 1, 2), put("w", None)), "Twist.w"),
    (
        "progress range",
        m.KeyPoint,
        edited(m.KeyPoint(H, 0, 0, 0, 0.5, 1, "following"), put("progress", 2.0)),
        "KeyPoint.progress",
    ),
]


@pytest.mark.parametrize(
    ("cls", "payload", "where"), [b[1:] for b in BAD_FIELDS], ids=[b[0] for b in BAD_FIELDS]
)
def test_bad_field_is_a_decode_error_naming_type_and_field(
    cls: type[m.Message], payload: bytes, where: str
) -> None:
    with pytest.raises(DecodeError) as info:
        decode(cls, payload)
    text = str(info.value)
    assert text.startswith(where + ":"), text
    assert "\n" not in text
    assert info.value.type_name == cls.__name__


# --- type tags and releases ---------------------------------------------------------------------


def test_the_type_tag_carries_the_wire_version() -> None:
    assert WIRE_VERSION == 4
    assert doc(POSE)["_type"] == "PoseStamped/4" == type_tag(m.PoseStamped)
    assert type_tag(m.PathMsg) == "PathMsg/4"


@pytest.mark.parametrize(
    ("tag", "version"), [("PoseStamped", 1), ("PoseStamped/3", 3), ("PoseStamped/5", 5)]
)
def test_the_right_type_from_another_release_is_a_release_mismatch(tag: str, version: int) -> None:
    # A bare name is what the release before wire versions sent.
    with pytest.raises(ReleaseMismatch) as info:
        decode(m.PoseStamped, edited(POSE, put("_type", tag)))
    assert str(info.value) == (
        f"PoseStamped._type: from another release (wire version {version}, ours {WIRE_VERSION})"
    )
    assert info.value.version == version
    assert isinstance(info.value, DecodeError)
    assert info.value.type_name == "PoseStamped"


@pytest.mark.parametrize(
    "tag",
    [
        "Twist/4",  # another type of this release
        "Twist",  # another type of the release before
        "Twist/2",
        "PoseStamped/",
        "PoseStamped/02",
        "PoseStamped/x",
        "PoseStamped/2/1",
        "PoseStamped/²",
        "PoseStamped/" + "9" * 5000,  # not worth an int()
        "posestamped/4",
        2,
        None,
    ],
)
def test_any_other_tag_is_a_plain_decode_error(tag: Any) -> None:
    with pytest.raises(DecodeError) as info:
        decode(m.PoseStamped, edited(POSE, put("_type", tag)))
    assert not isinstance(info.value, ReleaseMismatch)
    assert str(info.value).startswith("PoseStamped._type: type tag must be 'PoseStamped/4'")
    assert "\n" not in str(info.value)


def test_decode_rejects_non_bytes_payloads() -> None:
    with pytest.raises(DecodeError, match="Twist"):
        decode(m.Twist, "not bytes")  # type: ignore[arg-type]


def test_optional_yaw_accepts_nil_and_ints_become_floats() -> None:
    goal = decode(m.Goal, edited(m.Goal(H, 1, 2, 0.5), put("yaw", None)))
    assert goal.yaw is None
    twist = decode(m.Twist, edited(m.Twist(H, 1, 2), put("v", 3)))
    assert twist.v == 3.0
    assert type(twist.v) is float


# --- fuzz ----------------------------------------------------------------------------------------


def check_decode(cls: type[m.Message], payload: bytes) -> None:
    """Only a DecodeError or a valid message that re-encodes to itself."""
    try:
        msg = decode(cls, payload)
    except DecodeError as exc:
        error = str(exc)
    else:
        assert type(msg) is cls
        assert m.messages_equal(decode(cls, encode(msg)), msg)
        return
    assert "\n" not in error
    assert error.startswith(cls.__name__)


def mutate(rng: random.Random, payload: bytes) -> bytes:
    b = bytearray(payload)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(5)
        i = rng.randrange(len(b) + 1)
        if op == 0 and b:  # flip bits
            b[i % len(b)] ^= 1 << rng.randrange(8)
        elif op == 1 and b:  # set a random byte
            b[i % len(b)] = rng.randrange(256)
        elif op == 2:  # insert
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 3)))
        elif op == 3 and b:  # delete
            del b[i : i + rng.randint(1, 3)]
        else:  # truncate
            del b[i:]
    return bytes(b)


def test_fuzz_random_bytes() -> None:
    rng = random.Random(20240601)
    types = [type(s) for s in SAMPLES]
    for _ in range(2000):
        payload = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 120)))
        check_decode(rng.choice(types), payload)


def test_fuzz_mutated_valid_payloads() -> None:
    rng = random.Random(7)
    small = [s for s in SAMPLES if len(encode(s)) < 2000]
    payloads = [(type(s), encode(s)) for s in small]
    for _ in range(2000):
        cls, payload = rng.choice(payloads)
        check_decode(cls, mutate(rng, payload))


def random_value(rng: random.Random) -> Any:
    return rng.choice(
        [
            None,
            True,
            -1,
            0,
            2**63 - 1,
            1.5,
            math.nan,
            -math.inf,
            "",
            "x" * 5000,
            "ok",
            b"\x00\x01",
            [],
            [1.0, 2.0],
            {},
            {"dtype": "<f8", "shape": [1, 2], "data": bytes(16)},
        ]
    )


def mutate_tree(rng: random.Random, node: Any) -> Any:
    """Replace, drop or add one thing somewhere in a decoded document."""
    if isinstance(node, dict) and node and rng.random() < 0.7:
        key = rng.choice(list(node))
        op = rng.randrange(4)
        if op == 0:
            node.pop(key)
        elif op == 1:
            node["extra"] = random_value(rng)
        else:
            node[key] = mutate_tree(rng, node[key])
        return node
    if isinstance(node, list) and node and rng.random() < 0.7:
        i = rng.randrange(len(node))
        node[i] = mutate_tree(rng, node[i])
        return node
    return random_value(rng)


def test_fuzz_mutated_documents() -> None:
    rng = random.Random(11)
    small = [s for s in SAMPLES if len(encode(s)) < 2000]
    for _ in range(2000):
        msg = rng.choice(small)
        check_decode(type(msg), pack(mutate_tree(rng, doc(msg))))


def test_the_largest_allowed_messages_round_trip() -> None:
    side = m.MAX_MAP_SIDE
    big_map = m.MapMsg(H, side, side, 0.05, (0.0, 0.0), bytes(side * side))
    assert decode(m.MapMsg, encode(big_map)) == big_map
    n = m.MAX_PATH_POINTS
    big_path = m.PathMsg(H, np.ones((n, 2)), np.ones((n, 2)))
    assert decode(m.PathMsg, encode(big_path)) == big_path
    with pytest.raises(DecodeError, match="exceeds"):
        decode(m.PathMsg, bytes(MAX_PAYLOAD + 1))


def test_an_array_size_too_big_for_numpy_is_a_decode_error() -> None:
    # with a 0 beside it, no data is needed: the size itself must be refused (the fuzzer's find)
    cand = first(m.Candidates)
    doc = msgpack.unpackb(encode(cand), raw=False)
    doc["trajectories"] = {
        "dtype": doc["trajectories"]["dtype"],
        "shape": [0, 2**63, 2],
        "data": b"",
    }
    with pytest.raises(DecodeError, match=r"Candidates\.trajectories: a size over 2147483647"):
        decode(m.Candidates, msgpack.packb(doc, use_bin_type=True))
