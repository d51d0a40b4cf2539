"""The fuzz target over every message decoder: common.codec.decode for every wire type, and the
bus's receiving path on top of it.

Every payload ends one of two ways: a DecodeError (one line, naming the type), or a message
whose every field holds what its declaration allows (and which re-encodes to itself). Anything
else escaping decode (TypeError, RecursionError, MemoryError, ...) fails the test.

Payloads come from a direct loop (cheap, for volume: random bytes, byte-level mutations of real
encodings, splices of one encoding into another, hostile values put into decoded documents)
and from hypothesis (for structure: arbitrary MessagePack documents, and near-valid documents
built from each type's fields). The loop's seed is random per run unless ZENNAV_FUZZ_SEED
fixes it; the count line (printed on the terminal, also under -q) gives it to reproduce.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import random
import struct
from collections import Counter
from collections.abc import Callable, Iterator
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common import messages as m
from common.bus import MemoryBus
from common.codec import MAX_PAYLOAD, TYPE_KEY, DecodeError, decode, encode, type_tag
from tests.common.message_samples import samples

SAMPLES = samples()
TYPES: tuple[type[m.Message], ...] = m.MESSAGE_TYPES
ENCODED: list[tuple[type[m.Message], bytes]] = [(type(s), encode(s)) for s in SAMPLES]
SMALL = [(cls, p) for cls, p in ENCODED if len(p) < 4000]  # mutations of big ones cost time
LOOP_PAYLOADS = 100_000  # the direct loop alone; hypothesis and the bus add to the count
HYPOTHESIS_EXAMPLES = 400  # per hypothesis test: the slow part (~7 ms an example)
SEED = int(os.environ.get("ZENNAV_FUZZ_SEED", random.SystemRandom().randrange(2**32)))


@dataclasses.dataclass
class Tally:
    """Payloads decoded in this module, by how they ended."""

    rejected: Counter[str] = dataclasses.field(default_factory=Counter)  # by source
    accepted: Counter[str] = dataclasses.field(default_factory=Counter)

    @property
    def total(self) -> int:
        return sum(self.rejected.values()) + sum(self.accepted.values())


@pytest.fixture(scope="module")
def tally(request: pytest.FixtureRequest) -> Iterator[Tally]:
    out = Tally()
    yield out
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    sources = sorted(set(out.rejected) | set(out.accepted))
    parts = ", ".join(f"{s} {out.rejected[s] + out.accepted[s]}" for s in sources)
    line = (
        f"codec fuzz: {out.total} payloads ({parts}): {sum(out.rejected.values())} rejected as "
        f"DecodeError, {sum(out.accepted.values())} valid; seed {SEED} (ZENNAV_FUZZ_SEED)"
    )
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if reporter is not None and capture is not None:
        with capture.global_and_fixture_disabled():  # shown under -q too, as capsys.disabled()
            reporter.write_line("")
            reporter.write_line(line)


# --- what a decoded message may hold --------------------------------------------------------


def assert_allowed(msg: m.Message, path: str = "") -> None:
    """Every field of ``msg`` (parts included) holds a value its declaration allows."""
    name = type(msg).__name__
    for wf in m.wire_fields(type(msg)):
        value = getattr(msg, wf.name)
        where = f"{name}{path}.{wf.name}"
        if value is None:
            assert wf.optional, f"{where}: None in a field that does not allow it"
            continue
        if wf.kind == "float":
            assert type(value) is float, where
            assert math.isfinite(value), f"{where}: {value}"
        elif wf.kind == "int":
            assert type(value) is int, where
        elif wf.kind == "str":
            assert type(value) is str, where
            assert len(value) <= m.MAX_STR, where
        elif wf.kind == "choice":
            want = str if wf.enum is None else wf.enum
            assert isinstance(value, want), where
            assert value in wf.choices, f"{where}: {value!r}"
        elif wf.kind == "bytes":
            assert type(value) is bytes, where
            assert not wf.max_len or len(value) <= wf.max_len, where
        elif wf.kind == "pair":
            assert type(value) is tuple, where
            assert len(value) == 2, where
            assert all(type(v) is float and math.isfinite(v) for v in value), where
        elif wf.kind == "message":
            assert type(value) is wf.message, where
            assert_allowed(value, f"{path}.{wf.name}")
        elif wf.kind == "messages":
            assert type(value) is tuple, where
            assert len(value) <= wf.max_len, where
            for i, item in enumerate(value):
                assert type(item) is wf.message, where
                assert_allowed(item, f"{path}.{wf.name}[{i}]")
        else:
            spec = wf.array
            assert spec is not None
            assert isinstance(value, np.ndarray), where
            assert value.dtype == np.dtype(spec.dtype), where
            assert value.ndim == len(spec.shape), where
            assert all(w in (-1, g) for w, g in zip(spec.shape, value.shape, strict=True)), where
            assert value.shape[0] <= spec.max_len, where
            assert not value.flags.writeable, where
            if value.dtype.kind == "f":
                assert bool(np.isfinite(value).all()), f"{where}: not finite"
    # The type's own rules (ranges, sizes agreeing): constructing it again must pass them.
    dataclasses.replace(msg)  # type: ignore[type-var]


def check(tally: Tally, source: str, cls: type[m.Message], payload: bytes) -> None:
    """One payload: a one-line DecodeError naming the type, or an allowed message."""
    error: DecodeError | None = None
    try:
        msg = decode(cls, payload)
    except DecodeError as exc:
        error = exc
    if error is not None:
        text = str(error)
        assert "\n" not in text, text
        assert text.startswith(cls.__name__), text
        assert error.type_name == cls.__name__
        # the codec's catch-alls are for bugs: a rule that raised something of its own
        assert not error.reason.startswith(("invalid (", "invalid payload (")), text
        tally.rejected[source] += 1
        return
    assert type(msg) is cls
    assert_allowed(msg)
    assert m.messages_equal(decode(cls, encode(msg)), msg)
    tally.accepted[source] += 1


# --- hostile values --------------------------------------------------------------------------


def pack(obj: Any, single_float: bool = False) -> bytes:
    """MessagePack of ``obj``; floats as float32 if asked (and all of them fit)."""
    try:
        out = msgpack.packb(obj, use_bin_type=True, use_single_float=single_float)
    except OverflowError:
        out = msgpack.packb(obj, use_bin_type=True)
    assert isinstance(out, bytes)
    return out


def nested(depth: int, leaf: Any = 0) -> Any:
    for _ in range(depth):
        leaf = [leaf]
    return leaf


HOSTILE: list[Any] = [
    None,
    True,
    False,
    0,
    -1,
    1,
    2**63 - 1,
    -(2**63),
    2**64 - 1,
    0.0,
    -0.0,
    1.5,
    -1.5,
    1e308,
    -1e308,
    3.5e38,  # beyond float32
    -3.5e38,
    5e-324,
    math.nan,
    math.inf,
    -math.inf,
    "",
    "x",
    "following",
    "ok",
    "ready",
    "\x00",
    "ü" * (m.MAX_STR + 1),
    b"",
    b"\x00\x01",
    bytes(17),
    [],
    [0.0, 0.0],
    [math.nan, 0.0],
    [1, 2, 3],
    [None, None],
    {},
    {"x": 1.0},
    {"dtype": "<f8", "shape": [1, 2], "data": bytes(16)},
    {"dtype": "<f8", "shape": [1, 2], "data": struct.pack("<2d", math.nan, 0.0)},
    {"dtype": "<f4", "shape": [1], "data": struct.pack("<f", math.inf)},
    {"dtype": "<f8", "shape": [2**62, 2], "data": b""},
    {"dtype": "<f8", "shape": [-1, 2], "data": b""},
    {"dtype": "<f8", "shape": [True, 2], "data": bytes(16)},
    {"dtype": "<f8", "shape": [0.5, 2], "data": b""},
    {"dtype": "|O", "shape": [1], "data": bytes(8)},
    {"dtype": ["<f8"], "shape": [1, 2], "data": bytes(16)},
    {"dtype": "<f8", "shape": "12", "data": bytes(16)},
    {"dtype": "<u1", "shape": [3], "data": b"\x00\x01\x02"},
    {"dtype": "<f4", "shape": [2, 0, 2], "data": b""},
    nested(50),
    [0] * 10_001,
    msgpack.ExtType(1, b"x"),
    msgpack.Timestamp(1, 0),
]


def hostile(rng: random.Random) -> Any:
    return rng.choice(HOSTILE)


def mutate_tree(rng: random.Random, node: Any, depth: int = 0) -> Any:
    """Replace, drop or add one thing somewhere in a decoded document."""
    if isinstance(node, dict) and node and rng.random() < 0.8:
        key = rng.choice(list(node))
        op = rng.randrange(6)
        if op == 0:
            node.pop(key)
        elif op == 1:
            node[rng.choice(["extra", TYPE_KEY, "header", "x", 7])] = hostile(rng)
        else:
            node[key] = mutate_tree(rng, node[key], depth + 1)
        return node
    if isinstance(node, list) and node and rng.random() < 0.7:
        i = rng.randrange(len(node))
        node[i] = mutate_tree(rng, node[i], depth + 1)
        return node
    if isinstance(node, bytes) and node and rng.random() < 0.5:
        b = bytearray(node)
        b[rng.randrange(len(b))] = rng.randrange(256)
        return bytes(b)
    return hostile(rng)


def mutate_bytes(rng: random.Random, payload: bytes, others: list[bytes]) -> bytes:
    """A few byte-level edits: flips, sets, inserts, deletes, truncation, splices."""
    b = bytearray(payload)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(8)
        i = rng.randrange(len(b) + 1)
        if op == 0 and b:
            b[i % len(b)] ^= 1 << rng.randrange(8)
        elif op == 1 and b:
            b[i % len(b)] = rng.randrange(256)
        elif op == 2 and b:  # a msgpack header that claims a lot (str32/bin32/array32/map32)
            b[i % len(b)] = rng.choice([0xC1, 0xC4, 0xC6, 0xCB, 0xD9, 0xDB, 0xDD, 0xDF, 0xC7])
        elif op == 3:
            b[i:i] = rng.randbytes(rng.randint(1, 4))
        elif op == 4 and b:
            del b[i : i + rng.randint(1, 4)]
        elif op == 5:
            del b[i:]
        elif op == 6:  # a real encoding of some message, anywhere
            b[i:i] = rng.choice(others)
        else:  # a big length field
            b[i:i] = rng.choice([b"\xff\xff\xff\xff", b"\x7f\xff\xff\xff", b"\x00\x00\x00\x00"])
    return bytes(b)


def doc_of(payload: bytes) -> dict[str, Any]:
    out = msgpack.unpackb(payload, raw=False)
    assert isinstance(out, dict)
    return out


# --- the direct loop --------------------------------------------------------------------------


def loop_payloads(rng: random.Random, n: int) -> Iterator[tuple[str, type[m.Message], bytes]]:
    """``n`` (source, type, payload) triples, cheap to make."""
    others = [p for _, p in SMALL]
    for _ in range(n):
        r = rng.random()
        if r < 0.30:  # random bytes, half of them after a map header so decoding goes deeper
            body = rng.randbytes(rng.randrange(0, 96))
            if rng.random() < 0.5:
                body = bytes([0x80 | rng.randrange(16)]) + body
            yield "random", rng.choice(TYPES), body
        elif r < 0.70:
            cls, payload = rng.choice(SMALL)
            yield "mutated", cls, mutate_bytes(rng, payload, others)
        elif r < 0.95:
            cls, payload = rng.choice(SMALL)
            tree = mutate_tree(rng, doc_of(payload))
            try:
                out = pack(tree, single_float=rng.random() < 0.1)
            except (OverflowError, ValueError, TypeError):  # not packable: not a payload
                continue
            yield "hostile", cls, out
        else:  # a valid encoding asked for as another type, or one of the wrong release
            cls, payload = rng.choice(SMALL)
            if rng.random() < 0.5:
                yield "retyped", rng.choice(TYPES), payload
            else:
                d = doc_of(payload)
                d[TYPE_KEY] = f"{cls.__name__}/{rng.choice([1, 2, 4, 99])}"
                yield "retyped", cls, pack(d)


def test_fuzz_loop_over_every_decoder(tally: Tally) -> None:
    rng = random.Random(SEED)
    before = tally.total
    for source, cls, payload in loop_payloads(rng, LOOP_PAYLOADS + LOOP_PAYLOADS // 50):
        check(tally, source, cls, payload)
        if tally.total - before >= LOOP_PAYLOADS:
            break
    assert tally.total - before == LOOP_PAYLOADS
    assert sum(tally.accepted.values()) > 0  # the mutations do not only make garbage


def test_every_type_is_fuzzed_and_has_a_sample() -> None:
    assert {type(s) for s in SAMPLES} == set(TYPES)


def leaf_paths(node: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every place in a decoded document (the first item of each list stands for all)."""
    if path:
        yield path
    if isinstance(node, dict):
        for key, value in node.items():
            yield from leaf_paths(value, (*path, key))
    elif isinstance(node, list) and node:
        yield from leaf_paths(node[0], (*path, 0))


def put_at(node: Any, path: tuple[Any, ...], value: Any) -> None:
    for step in path[:-1]:
        node = node[step]
    node[path[-1]] = value


def test_every_place_of_every_sample_gets_every_hostile_value(tally: Tally) -> None:
    """Systematic where the loop is random: each field, part and array key, each bad value."""
    for cls, payload in SMALL:
        for path in list(leaf_paths(doc_of(payload))):
            for value in HOSTILE:
                tree = doc_of(payload)
                put_at(tree, path, value)
                check(tally, "every place", cls, pack(tree))


# Few but big: each costs milliseconds.
def big_payloads() -> list[tuple[str, type[m.Message], bytes]]:
    tag = type_tag
    side = m.MAX_MAP_SIDE
    h = {"stamp": 0.0, "seq": 0}
    return [
        ("over the limit", m.MapMsg, bytes(MAX_PAYLOAD + 1)),
        ("MBs of zeros", m.Twist, bytes(3 * 1024 * 1024)),
        ("MBs of random", m.PoseStamped, random.Random(SEED).randbytes(2 * 1024 * 1024)),
        ("deep arrays", m.Twist, b"\x91" * 1_000_000),
        ("deep maps", m.Twist, b"\x81\xa1a" * 300_000),
        (
            "huge str",
            m.ReplanRequest,
            pack({TYPE_KEY: tag(m.ReplanRequest), "reason": "y" * 10**6}),
        ),
        ("bin too big", m.MapMsg, b"\xc6" + struct.pack(">I", side * side + 1) + bytes(8)),
        ("bin claims 4 GB", m.MapMsg, b"\x81\xa4data\xc6\xff\xff\xff\xff"),
        ("array claims 4 G", m.Scan, b"\xdd\xff\xff\xff\xff"),
        ("map claims 4 G", m.Scan, b"\xdf\xff\xff\xff\xff"),
        (
            "full map, bad cell",
            m.MapMsg,
            pack(
                {
                    TYPE_KEY: tag(m.MapMsg),
                    "header": h,
                    "width": side,
                    "height": side,
                    "resolution": 0.05,
                    "origin": [0.0, 0.0],
                    "data": bytes(side * side - 1) + b"\x02",
                    "version": 0,
                }
            ),
        ),
        (
            "path of 2e6 rows",
            m.PathMsg,
            pack(
                {
                    TYPE_KEY: tag(m.PathMsg),
                    "header": h,
                    "poses": {"dtype": "<f8", "shape": [2_000_000, 2], "data": bytes(16)},
                    "key_points": {"dtype": "<f8", "shape": [0, 2], "data": b""},
                    "map_version": 0,
                    "goal_id": 0,
                }
            ),
        ),
        (
            "candidates of 1e4 x 1e4",
            m.Candidates,
            pack(
                {
                    TYPE_KEY: tag(m.Candidates),
                    "header": h,
                    "trajectories": {"dtype": "<f4", "shape": [10_000, 10_000, 2], "data": b""},
                    "scores": {"dtype": "<f4", "shape": [0], "data": b""},
                    "admissible": {"dtype": "<u1", "shape": [0], "data": b""},
                    "best": -1,
                }
            ),
        ),
        (
            "obstacles: 10k parts, the last bad",
            m.TrackedObstacles,
            pack(
                {
                    TYPE_KEY: tag(m.TrackedObstacles),
                    "header": h,
                    "obstacles": [
                        {"id": 1, "x": 0.0, "y": 0.0, "vx": 0.0, "vy": 0.0, "radius": 0.1}
                    ]
                    * 9_999
                    + [{"id": 1, "x": math.nan, "y": 0.0, "vx": 0.0, "vy": 0.0, "radius": 0.1}],
                }
            ),
        ),
    ]


@pytest.mark.parametrize(
    ("cls", "payload"),
    [b[1:] for b in big_payloads()],
    ids=[b[0] for b in big_payloads()],
)
def test_big_payloads_are_rejected(tally: Tally, cls: type[m.Message], payload: bytes) -> None:
    with pytest.raises(DecodeError):
        decode(cls, payload)
    check(tally, "big", cls, payload)


# --- hypothesis: structure ---------------------------------------------------------------------

FUZZ_SETTINGS = settings(
    max_examples=HYPOTHESIS_EXAMPLES,
    deadline=None,
    database=None,  # no example files left in the checkout
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=20),
    st.binary(max_size=40),
    st.sampled_from([v for v in HOSTILE if not isinstance(v, list | dict)]),
)
documents = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6),
        st.dictionaries(st.text(max_size=12), inner, max_size=6),
    ),
    max_leaves=40,
)


@FUZZ_SETTINGS
@given(cls=st.sampled_from(TYPES), document=documents, tagged=st.booleans())
def test_fuzz_arbitrary_documents(
    tally: Tally, cls: type[m.Message], document: Any, tagged: bool
) -> None:
    if tagged and isinstance(document, dict):
        document[TYPE_KEY] = type_tag(cls)
    check(tally, "hypothesis documents", cls, pack(document))


@functools.cache
def field_values(wf: m.WireField, depth: int) -> st.SearchStrategy[Any]:
    """Good values of one field, and bad ones of every kind."""
    bad = st.one_of(documents, st.sampled_from(HOSTILE))
    if wf.kind == "float":
        good: st.SearchStrategy[Any] = st.floats(allow_nan=True, allow_infinity=True)
        good = st.one_of(good, st.integers(min_value=-(2**63), max_value=2**64 - 1))
    elif wf.kind == "int":
        good = st.integers(min_value=-(2**63), max_value=2**64 - 1)
    elif wf.kind in ("str",):
        good = st.text(max_size=30)
    elif wf.kind == "choice":
        good = st.one_of(st.sampled_from(sorted(wf.choices)), st.text(max_size=10))
    elif wf.kind == "bytes":
        good = st.one_of(st.binary(max_size=64), st.sampled_from([b"\x00" * 6, b"\x01" * 6]))
    elif wf.kind == "pair":
        good = st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=3)
    elif wf.kind in ("message", "messages"):
        assert wf.message is not None
        part = message_docs(wf.message, depth + 1) if depth < 3 else documents
        good = part if wf.kind == "message" else st.lists(part, max_size=4)
    else:
        spec = wf.array
        assert spec is not None
        good = array_docs(spec)
    if wf.optional:
        good = st.one_of(st.none(), good)
    return st.one_of(good, good, good, bad)  # mostly of the right kind


@functools.cache
def array_docs(spec: m.ArraySpec) -> st.SearchStrategy[Any]:
    dtype = np.dtype(spec.dtype).newbyteorder("<")

    @st.composite
    def build(draw: st.DrawFn) -> Any:
        shape = [
            draw(st.integers(0, 4)) if want == -1 else draw(st.sampled_from([want, want, 0, 3]))
            for want in spec.shape
        ]
        if draw(st.integers(0, 9)) == 0:
            shape = draw(st.lists(st.integers(-2, 2**40), max_size=4))
        count = math.prod(shape) if all(d >= 0 for d in shape) else 0
        count = min(count, 64)
        if dtype.kind == "f":
            values = draw(
                st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=count)
            )
            data = np.array(values[:count], dtype=dtype).tobytes()
        else:
            data = draw(st.binary(min_size=count * dtype.itemsize, max_size=count * dtype.itemsize))
        if draw(st.integers(0, 9)) == 0:
            data = data[: draw(st.integers(0, len(data)))] + draw(st.binary(max_size=3))
        wire = draw(st.sampled_from([dtype.str, dtype.str, dtype.str, "<f8", ">f4", "<i8", "|u1"]))
        return {"dtype": wire, "shape": shape, "data": data}

    return build()


@functools.cache
def message_docs(cls: type[m.Message], depth: int = 0) -> st.SearchStrategy[dict[str, Any]]:
    """Documents with ``cls``'s field names, each value good or bad, fields left out or added."""

    @st.composite
    def build(draw: st.DrawFn) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for wf in m.wire_fields(cls):
            if draw(st.integers(0, 29)) == 0:
                continue  # missing
            out[wf.name] = draw(field_values(wf, depth))
        if draw(st.integers(0, 29)) == 0:
            out[draw(st.text(max_size=8))] = draw(scalars)
        return out

    return build()


@st.composite
def near_valid(draw: st.DrawFn) -> tuple[type[m.Message], bytes]:
    cls = draw(st.sampled_from(TYPES))
    document = draw(message_docs(cls))
    document[TYPE_KEY] = type_tag(cls)
    return cls, pack(document, single_float=draw(st.integers(0, 9)) == 0)


@FUZZ_SETTINGS
@given(case=near_valid())
def test_fuzz_near_valid_documents(tally: Tally, case: tuple[type[m.Message], bytes]) -> None:
    cls, payload = case
    check(tally, "hypothesis near-valid", cls, payload)


# --- the bus's receiving path -------------------------------------------------------------------


def test_the_bus_drops_and_counts_every_bad_payload(tally: Tally) -> None:
    """Through a subscription: bad payloads never reach the callback, each is counted once."""
    rng = random.Random(SEED + 1)
    bus = MemoryBus()
    got: Counter[type[m.Message]] = Counter()
    for i, cls in enumerate(TYPES):
        key = f"fuzz/{i}"

        def on_msg(msg: m.Message, cls: type[m.Message] = cls) -> None:
            assert type(msg) is cls
            assert_allowed(msg)
            got[cls] += 1

        # the raw transport: the bus's typed subscribe wants a key of the registry
        bus.transport.declare_subscriber(
            key, lambda k, p, cls=cls, cb=on_msg: _deliver(bus, k, p, cls, cb)
        )
    sent: Counter[type[m.Message]] = Counter()
    valid: Counter[type[m.Message]] = Counter()
    for _source, cls, payload in loop_payloads(rng, 5000):
        try:
            decode(cls, payload)
            valid[cls] += 1
        except DecodeError:
            pass
        bus.publish_raw(f"fuzz/{TYPES.index(cls)}", payload)
        sent[cls] += 1
    assert got == valid
    lost = sum(sent.values()) - sum(valid.values())
    assert bus.dropped_total + bus.other_release_total == lost > 0
    tally.accepted["bus"] += sum(valid.values())
    tally.rejected["bus"] += lost
    bus.close()


def _deliver(
    bus: MemoryBus,
    key: str,
    payload: bytes,
    cls: type[m.Message],
    callback: Callable[[m.Message], None],
) -> None:
    msg = bus.decode(key, payload, cls)
    if msg is not None:
        callback(msg)
