"""The JSON form and JSON Schema of every wire type (common/json_form.py)."""

from __future__ import annotations

import json

import jsonschema
import pytest

from common import messages as m
from common.json_form import JsonFormError, from_json, json_schema, schema_name, to_json
from tests.common.message_samples import first, samples

SAMPLES = samples()


def test_samples_cover_every_message_type() -> None:
    assert {type(s) for s in SAMPLES} == set(m.MESSAGE_TYPES)


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_round_trip_through_json_text(msg: m.Message) -> None:
    text = json.dumps(to_json(msg))
    back = from_json(type(msg), json.loads(text))
    assert m.messages_equal(back, msg)


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda s: type(s).__name__)
def test_every_json_form_is_valid_against_its_schema(msg: m.Message) -> None:
    schema = json_schema(type(msg))
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(to_json(msg), schema, cls=jsonschema.Draft202012Validator)
    assert schema["title"] == schema_name(type(msg)) == f"zennav.{type(msg).__name__}"


def test_the_schema_rejects_what_the_codec_would() -> None:
    schema = json_schema(m.GoalStatus)
    good = to_json(first(m.GoalStatus))
    validator = jsonschema.Draft202012Validator(schema)
    assert validator.is_valid(good)
    assert not validator.is_valid(good | {"state": "finished"})  # not in the enum
    assert not validator.is_valid(good | {"extra": 1})  # additionalProperties
    assert not validator.is_valid({k: v for k, v in good.items() if k != "id"})  # required
    assert not validator.is_valid(good | {"x": "east"})
    path = to_json(first(m.PathMsg))
    assert not jsonschema.Draft202012Validator(json_schema(m.PathMsg)).is_valid(
        path | {"poses": [[1.0, 2.0, 3.0]]}  # rows of two
    )


def test_a_bad_object_is_one_line_naming_the_field() -> None:
    good = to_json(first(m.PoseStamped))
    with pytest.raises(JsonFormError, match=r"^PoseStamped\.pose\.yaw: missing$"):
        from_json(m.PoseStamped, good | {"pose": {"x": 1.0, "y": 2.0}})
    with pytest.raises(JsonFormError, match=r"^MapMsg\.data: not base64$"):
        from_json(m.MapMsg, to_json(first(m.MapMsg)) | {"data": "***"})
    with pytest.raises(JsonFormError, match=r"^Twist\.v: must be finite"):
        from_json(m.Twist, to_json(first(m.Twist)) | {"v": float("nan")})
