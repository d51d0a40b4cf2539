"""Payloads no valid message can be: what the node tests and the live garbage injector send.

The codec refuses to encode a message with a non-finite field (the message would not even be
built), so these are MessagePack written by hand, in the codec's layout, with the right type
tag: everything is right but the one bad value.
"""

from __future__ import annotations

import math
import random
from typing import Any

import msgpack

from common.codec import encode, type_tag
from common.messages import Message, PoseStamped, Twist
from tests.common.message_samples import samples

SAMPLES = samples()

NON_FINITE = (math.nan, math.inf, -math.inf)


def pack(doc: Any) -> bytes:
    out = msgpack.packb(doc, use_bin_type=True)
    assert isinstance(out, bytes)
    return out


def document(cls: type[Message], **fields: Any) -> bytes:
    """``cls``'s payload with these fields as they are (no validation)."""
    return pack({"_type": type_tag(cls), **fields})


def twist(v: float, w: float, stamp: float = 0.0, seq: int = 1) -> bytes:
    """A Twist payload with any v, w (NaN and inf too)."""
    return document(Twist, header={"stamp": stamp, "seq": seq}, v=v, w=w)


def pose(x: float, y: float, yaw: float, stamp: float = 0.0, seq: int = 1) -> bytes:
    """A PoseStamped payload with any x, y, yaw."""
    return document(
        PoseStamped, header={"stamp": stamp, "seq": seq}, pose={"x": x, "y": y, "yaw": yaw}
    )


def non_finite_twists() -> list[bytes]:
    """Every way a Twist can be non-finite: v, w or both NaN, +inf or -inf."""
    out = []
    for bad in NON_FINITE:
        out += [twist(bad, 0.0), twist(0.5, bad), twist(bad, bad)]
    return out


def non_finite_poses() -> list[bytes]:
    out = []
    for bad in NON_FINITE:
        out += [pose(bad, 0.0, 0.0), pose(0.0, bad, 0.0), pose(0.0, 0.0, bad)]
    return out


def oversized(expected: type[Message], size: int) -> bytes:
    """``expected``'s type tag and ``size`` bytes of bin in a field it does not have."""
    return document(expected, junk=bytes(size))


def garbage(rng: random.Random, expected: type[Message]) -> bytes:
    """One payload that is no valid ``expected`` message: random bytes, a valid message of
    another type, a field of the wrong type, a NaN/inf Twist or pose."""
    kind = rng.randrange(6)
    if kind == 0:
        return rng.randbytes(rng.randrange(1, 200))
    if kind == 1:  # a real message, valid, of a type other than the key's
        return encode(rng.choice([s for s in SAMPLES if type(s) is not expected]))
    if kind == 2:
        return rng.choice(non_finite_twists())
    if kind == 3:
        return rng.choice(non_finite_poses())
    if kind == 4:  # a field of the wrong type
        return document(Twist, header={"stamp": "now", "seq": -1}, v=[1], w={"x": 2})
    return pack(rng.choice([[1, 2, 3], "text", 3.5, None, {"_type": 7}, {}]))
