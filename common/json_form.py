"""Every wire type as JSON, and its JSON Schema, both derived from the message definitions.

What the coming recorder writes for tools that read JSON (the Foxglove app cannot decode
MessagePack), and reads back for replay. Nothing here is written twice by hand: the form and
the schema follow :func:`common.messages.wire_fields`, so a new field shows up in both.

The form: a message is an object of its fields; a nested part is an object; a tuple of parts
an array of objects; a pair a 2-array; ``bytes`` a base64 string; an array field nested arrays
of numbers in its shape. :func:`from_json` validates through the message constructors, as the
binary codec does.
"""

from __future__ import annotations

import base64
import binascii
from typing import Any, TypeVar

import numpy as np

from common.messages import MAX_STR, Message, MessageError, WireField, wire_fields

M = TypeVar("M", bound=Message)

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def schema_name(cls: type[Message]) -> str:
    """The schema's name in a recording: ``zennav.<Type>``."""
    return f"zennav.{cls.__name__}"


def _value_to_json(wf: WireField, value: Any) -> Any:
    if value is None:
        return None
    if wf.kind == "message":
        return to_json(value)
    if wf.kind == "messages":
        return [to_json(item) for item in value]
    if wf.kind == "pair":
        return [value[0], value[1]]
    if wf.kind == "bytes":
        return base64.b64encode(value).decode("ascii")
    if wf.kind == "array":
        return np.asarray(value).tolist()
    return value


def to_json(msg: Message) -> dict[str, Any]:
    """The message as a JSON-ready object (floats, ints, strings, lists, dicts)."""
    return {wf.name: _value_to_json(wf, getattr(msg, wf.name)) for wf in wire_fields(type(msg))}


class JsonFormError(ValueError):
    """A JSON object is not a valid message of the expected type (one line, with the field)."""


def _value_from_json(cls: type[Message], wf: WireField, raw: Any) -> Any:
    if raw is None:
        return None
    if wf.kind == "message":
        assert wf.message is not None
        return from_json(wf.message, raw, f"{cls.__name__}.{wf.name}")
    if wf.kind == "messages":
        assert wf.message is not None
        if not isinstance(raw, list):
            raise JsonFormError(f"{cls.__name__}.{wf.name}: expected an array")
        return tuple(
            from_json(wf.message, item, f"{cls.__name__}.{wf.name}[{i}]")
            for i, item in enumerate(raw)
        )
    if wf.kind == "bytes":
        if not isinstance(raw, str):
            raise JsonFormError(f"{cls.__name__}.{wf.name}: expected a base64 string")
        try:
            return base64.b64decode(raw, validate=True)
        except (binascii.Error, ValueError):
            raise JsonFormError(f"{cls.__name__}.{wf.name}: not base64") from None
    if wf.kind == "array":
        assert wf.array is not None
        arr = np.array(raw, dtype=np.float64 if wf.array.dtype.startswith("float") else None)
        if arr.size == 0:
            arr = arr.reshape((0, *[max(d, 0) for d in wf.array.shape[1:]]))
        return arr
    if wf.kind == "pair" and isinstance(raw, list):
        return tuple(raw)
    return raw


def from_json(cls: type[M], doc: Any, where: str = "") -> M:
    """The ``cls`` message in ``doc`` (what :func:`to_json` made); JsonFormError if not."""
    name = where or cls.__name__
    if not isinstance(doc, dict):
        raise JsonFormError(f"{name}: expected an object")
    fields = wire_fields(cls)
    unknown = set(doc) - {wf.name for wf in fields}
    if unknown:
        raise JsonFormError(f"{name}.{sorted(unknown)[0]}: unknown field")
    kwargs: dict[str, Any] = {}
    for wf in fields:
        if wf.name not in doc:
            raise JsonFormError(f"{name}.{wf.name}: missing")
        kwargs[wf.name] = _value_from_json(cls, wf, doc[wf.name])
    try:
        return cls(**kwargs)
    except MessageError as exc:
        raise JsonFormError(f"{name}.{exc.field_name}: {exc.reason}") from None


def _array_schema(dims: tuple[int, ...], number: str, max_len: int) -> dict[str, Any]:
    if not dims:
        return {"type": number}
    inner = _array_schema(dims[1:], number, max_len)
    out: dict[str, Any] = {"type": "array", "items": inner}
    if dims[0] >= 0:
        out |= {"minItems": dims[0], "maxItems": dims[0]}
    else:
        out["maxItems"] = max_len
    return out


def _field_schema(wf: WireField) -> dict[str, Any]:
    s: dict[str, Any]
    if wf.kind == "float":
        s = {"type": "number"}
    elif wf.kind == "int":
        s = {"type": "integer"}
    elif wf.kind == "str":
        s = {"type": "string", "maxLength": MAX_STR}
    elif wf.kind == "choice":
        s = {"type": "string", "enum": sorted(wf.choices)}
    elif wf.kind == "bytes":
        s = {"type": "string", "contentEncoding": "base64"}
    elif wf.kind == "pair":
        s = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
    elif wf.kind == "message":
        assert wf.message is not None
        s = _object_schema(wf.message)
    elif wf.kind == "messages":
        assert wf.message is not None
        s = {"type": "array", "items": _object_schema(wf.message), "maxItems": wf.max_len}
    else:
        assert wf.array is not None
        number = "integer" if wf.array.dtype.startswith(("uint", "int")) else "number"
        s = _array_schema(wf.array.shape, number, wf.array.max_len)
    if wf.optional:
        s = {"anyOf": [s, {"type": "null"}]}
    return s


def _object_schema(cls: type[Message]) -> dict[str, Any]:
    fields = wire_fields(cls)
    return {
        "type": "object",
        "title": schema_name(cls),
        "properties": {wf.name: _field_schema(wf) for wf in fields},
        "required": [wf.name for wf in fields],
        "additionalProperties": False,
    }


def json_schema(cls: type[Message]) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of ``cls``'s JSON form."""
    return {"$schema": SCHEMA_DIALECT, **_object_schema(cls)}
