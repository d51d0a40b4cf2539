"""The one wire codec: every message as a MessagePack map.

Layout of a payload::

    {"_type": "PoseStamped/2", "header": {"stamp": 1.5, "seq": 7}, "pose": {"x": .., ...}}

The type tag is ``"<TypeName>/<WIRE_VERSION>"``. WIRE_VERSION goes up whenever a release
changes the layout of any message, so that a payload from another release is recognised as
such (:class:`ReleaseMismatch`) rather than failing on some field. Release 1 sent the bare type
name; such a tag counts as wire version 1.

Field names are the dataclass field names; nested parts are maps without a type tag; a tuple
of parts is a list of maps; a pair is a 2-list; ``bytes`` is MessagePack bin; an array is the
map ``{"dtype": "<f8", "shape": [n, 2], "data": <bin, C order, little-endian>}``.

:func:`decode` trusts nothing: a payload that is not exactly one well-formed message of the
asked-for type (type tag, field set, field types, finite numbers, array dtype/shape/size, size
bounds, enum values) raises :class:`DecodeError` with one line naming the type and the field;
the right type from another release raises its subclass :class:`ReleaseMismatch`. No other
exception escapes it for any bytes.
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import msgpack
import numpy as np

from common.messages import (
    MAX_MAP_SIDE,
    MAX_OBSTACLES,
    MAX_STR,
    ArraySpec,
    Message,
    MessageError,
    WireField,
    wire_fields,
)

M = TypeVar("M", bound=Message)

TYPE_KEY = "_type"
# Bump on any change to any message's layout or type name (1: bare-name tags; 3: PathMsg).
WIRE_VERSION = 4
_MAX_DIM = 2**31 - 1  # [-] largest size of any one array dimension
_MAX_BIN = (
    MAX_MAP_SIDE * MAX_MAP_SIDE
)  # [bytes] largest bin: a full map (a 1e6-point array is less)
MAX_PAYLOAD = 2 * _MAX_BIN + 1024 * 1024  # [bytes] a PathMsg with both arrays full, plus slack
_MAX_NESTING = 8  # maps inside maps; the deepest message needs 3


class DecodeError(ValueError):
    """A payload is not a valid message of the expected type."""

    def __init__(self, type_name: str, field_name: str, reason: str) -> None:
        self.type_name = type_name
        self.field_name = " ".join(field_name.split())  # dotted path; "" = the whole payload
        self.reason = " ".join(reason.split())  # always one line
        where = f"{type_name}.{self.field_name}" if self.field_name else type_name
        super().__init__(f"{where}: {self.reason}")


class ReleaseMismatch(DecodeError):
    """A payload of the expected type, but from a release with another wire version."""

    def __init__(self, type_name: str, version: int) -> None:
        self.version = version  # theirs; ours is WIRE_VERSION
        super().__init__(
            type_name,
            TYPE_KEY,
            f"from another release (wire version {version}, ours {WIRE_VERSION})",
        )


def type_tag(cls: type[Message]) -> str:
    """The ``_type`` value of ``cls`` on the wire."""
    return f"{cls.__name__}/{WIRE_VERSION}"


def _check_tag(name: str, tag: Any) -> None:
    """Accept only this release's tag of ``name``; tell another release's apart."""
    want = f"{name}/{WIRE_VERSION}"
    if tag == want:
        return
    if isinstance(tag, str):
        tag_name, slash, version = tag.partition("/")
        if tag_name == name and not slash:
            raise ReleaseMismatch(name, 1)
        # canonical decimal only ("3", not "03" or "³"): one version, one tag; short, for int()
        canonical = version.isascii() and version.isdigit() and len(version) < 10
        if tag_name == name and canonical and str(int(version)) == version:
            raise ReleaseMismatch(name, int(version))
    raise DecodeError(name, TYPE_KEY, f"type tag must be {want!r}, got {str(tag)[:40]!r}")


def _wire_dtype(spec: ArraySpec) -> np.dtype[Any]:
    return np.dtype(spec.dtype).newbyteorder("<")


def _encode_value(wf: WireField, value: Any) -> Any:
    if value is None:
        return None
    if wf.kind == "message":
        return _encode_fields(value)
    if wf.kind == "messages":
        return [_encode_fields(item) for item in value]
    if wf.kind == "pair":
        return [value[0], value[1]]
    if wf.kind == "array":
        assert wf.array is not None
        dtype = _wire_dtype(wf.array)
        arr = np.ascontiguousarray(value, dtype=dtype)
        return {"dtype": dtype.str, "shape": list(arr.shape), "data": arr.tobytes()}
    return value


def _encode_fields(msg: Message) -> dict[str, Any]:
    return {wf.name: _encode_value(wf, getattr(msg, wf.name)) for wf in wire_fields(type(msg))}


def encode(msg: Message) -> bytes:
    """The MessagePack payload of one message."""
    if not isinstance(msg, Message):
        raise TypeError(f"encode() needs a message from common.messages, got {type(msg).__name__}")
    doc: dict[str, Any] = {TYPE_KEY: type_tag(type(msg))}
    doc.update(_encode_fields(msg))
    payload = msgpack.packb(doc, use_bin_type=True)
    assert isinstance(payload, bytes)
    return payload


def _describe(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text[:120]}" if text else type(exc).__name__


def _kind_name(value: Any) -> str:
    return "nil" if value is None else type(value).__name__


class _Decoder:
    """Turns one unpacked document into a message; knows the top-level type for errors."""

    def __init__(self, top: str) -> None:
        self.top = top

    def fail(self, path: str, reason: str) -> DecodeError:
        return DecodeError(self.top, path, reason)

    def message(self, cls: type[M], doc: Any, path: str, depth: int) -> M:
        if depth > _MAX_NESTING:
            raise self.fail(path, "nested too deep")
        if not isinstance(doc, dict):
            raise self.fail(path, f"expected a map of {cls.__name__} fields, got {_kind_name(doc)}")
        fields = wire_fields(cls)
        names = {wf.name for wf in fields}
        prefix = f"{path}." if path else ""
        for key in doc:
            if key not in names and not (depth == 0 and key == TYPE_KEY):
                raise self.fail(f"{prefix}{str(key)[:40]}", f"unknown field of {cls.__name__}")
        kwargs: dict[str, Any] = {}
        for wf in fields:
            if wf.name not in doc:
                raise self.fail(prefix + wf.name, "missing")
            kwargs[wf.name] = self.value(wf, doc[wf.name], prefix + wf.name, depth)
        try:
            return cls(**kwargs)
        except MessageError as exc:
            raise self.fail(prefix + exc.field_name, exc.reason) from None
        except Exception as exc:  # a validator bug must still look like a bad payload
            raise self.fail(path, f"invalid ({_describe(exc)})") from None

    def value(self, wf: WireField, raw: Any, path: str, depth: int) -> Any:
        if raw is None:
            return None  # the constructor decides whether None is allowed
        if wf.kind == "message":
            assert wf.message is not None
            return self.message(wf.message, raw, path, depth + 1)
        if wf.kind == "messages":
            assert wf.message is not None
            if not isinstance(raw, list):
                raise self.fail(path, f"expected a list, got {_kind_name(raw)}")
            if len(raw) > wf.max_len:
                raise self.fail(path, f"more than {wf.max_len} items ({len(raw)})")
            return tuple(
                self.message(wf.message, item, f"{path}[{i}]", depth + 1)
                for i, item in enumerate(raw)
            )
        if wf.kind == "pair":
            if not isinstance(raw, list):
                raise self.fail(path, f"expected a 2-list, got {_kind_name(raw)}")
            return tuple(raw)
        if wf.kind == "array":
            assert wf.array is not None
            return self.array(wf.array, raw, path)
        if wf.kind == "bytes" and not isinstance(raw, bytes):
            raise self.fail(path, f"expected bin, got {_kind_name(raw)}")
        if wf.kind == "float" and isinstance(raw, float) and not math.isfinite(raw):
            raise self.fail(path, f"must be finite, got {raw}")
        return raw  # scalars: the constructor checks type and range

    def array(self, spec: ArraySpec, raw: Any, path: str) -> Any:
        if not isinstance(raw, dict) or set(raw) != {"dtype", "shape", "data"}:
            raise self.fail(path, "expected an array map {dtype, shape, data}")
        dtype = _wire_dtype(spec)
        if raw["dtype"] != dtype.str:
            raise self.fail(path, f"dtype must be {dtype.str!r}, got {str(raw['dtype'])[:20]!r}")
        shape = raw["shape"]
        if (
            not isinstance(shape, list)
            or len(shape) != len(spec.shape)
            or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape)
        ):
            raise self.fail(path, f"shape must be {len(spec.shape)} sizes >= 0, got {shape!r:.40}")
        for i, (want, got) in enumerate(zip(spec.shape, shape, strict=True)):
            if want != -1 and want != got:
                raise self.fail(path, f"shape[{i}] must be {want}, got {got}")
        if shape[0] > spec.max_len:
            raise self.fail(path, f"more than {spec.max_len} rows ({shape[0]})")
        if max(shape, default=0) > _MAX_DIM:  # with a 0 beside it the data would check out
            raise self.fail(path, f"a size over {_MAX_DIM} ({max(shape)})")
        data = raw["data"]
        if not isinstance(data, bytes):
            raise self.fail(path, f"data must be bin, got {_kind_name(data)}")
        need = math.prod(shape) * dtype.itemsize
        if len(data) != need:
            raise self.fail(path, f"data has {len(data)} bytes, shape {tuple(shape)} needs {need}")
        return np.frombuffer(data, dtype=dtype).reshape(shape)


def decode(cls: type[M], payload: bytes) -> M:
    """The message of type ``cls`` in ``payload``; :class:`DecodeError` if it is not one."""
    if not (isinstance(cls, type) and issubclass(cls, Message)):
        raise TypeError(f"decode() needs a message type from common.messages, got {cls!r}")
    name = cls.__name__
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise DecodeError(name, "", f"payload must be bytes, got {type(payload).__name__}")
    if len(payload) > MAX_PAYLOAD:
        raise DecodeError(name, "", f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    try:
        doc = msgpack.unpackb(
            payload,
            raw=False,
            use_list=True,
            strict_map_key=True,
            max_str_len=4 * MAX_STR,  # UTF-8: up to 4 bytes per character
            max_bin_len=_MAX_BIN,
            max_array_len=max(MAX_OBSTACLES, 16),
            max_map_len=64,
            max_ext_len=0,
        )
    except Exception as exc:  # msgpack raises ValueError subclasses, UnicodeError, ...
        raise DecodeError(name, "", f"not valid MessagePack ({_describe(exc)})") from None
    if not isinstance(doc, dict):
        raise DecodeError(name, "", f"expected a map, got {_kind_name(doc)}")
    _check_tag(name, doc.get(TYPE_KEY))
    decoder = _Decoder(name)
    try:
        return decoder.message(cls, doc, "", 0)
    except DecodeError:
        raise
    except Exception as exc:  # defensive: never let anything else out
        raise DecodeError(name, "", f"invalid payload ({_describe(exc)})") from None
