"""The JSON form and JSON Schema of every wire type (common/json_form.py)."""

from __future__ import annotations

import json
import math

import jsonschema
import numpy as np
import pytest

from common import messages as m
from common.json_form import JsonFormError, from_json, json_schema, schema_name, to_json

H = m.Header(12.5, 3)


def samples() -> list[m.Message]:
    rng = np.random.default_rng(4)
    return [
        H,
        m.Pose2D(1.5, -2.25, math.pi),
        m.TrackedObstacle(7, 1.0, 2.0, -0.5, 0.25, 0.3),
        m.PoseStamped(H, m.Pose2D(3.0, 4.0, -0.5)),
        m.Twist(H, 0.8, -1.2),
        m.MapMsg(H, 5, 3, 0.05, (-1.0, 2.5), bytes(rng.integers(0, 2, 15, dtype=np.uint8)), 4),
        m.Path(H, rng.normal(size=(5, 2)), rng.normal(size=(2, 2)), 3, 9),
        m.Path(H, np.zeros((0, 2)), np.zeros((0, 2))),
        m.KeyPoint(H, 2, 1.0, 2.0, 0.25, 12.5, "blocked"),
        m.Scan(H, -math.pi, 0.5, 8.0, rng.uniform(0, 8, 12).astype(np.float32)),
        m.TrackedObstacles(H, (m.TrackedObstacle(1, 0, 0, 0, 0, 0.2),) * 2),
        m.Goal(H, 10.0, -3.0),
        m.Goal(H, 10.0, -3.0, 1.25, 77),
        m.GoalStatus(H, 77, 10.0, -3.0, None, "aborted", "no_path: walled in"),
        m.SimOutcome(H, "collision", "moving:1", 3.0, 4.0, 2.5, 0.75),
        m.ReplanRequest(H, "obstacle on the path: ünïcödé ✓"),
        m.PlanResult(H, "ok", "", 17.3, 1234, 5.5, rng.normal(size=(3, 2)), 77),
        m.Candidates(
            H,
            rng.normal(size=(3, 4, 2)).astype(np.float32),
            rng.uniform(0, 1, 3).astype(np.float32),
            np.array([1, 0, 1], dtype=np.uint8),
            2,
        ),
        m.ServiceStatus(H, "local_planner", 42, "host-1", "ready", 3.5, 2, "stopped: pose stale"),
        m.VehicleStatus(
            H,
            "up",
            0.4,
            "tcp:127.0.0.1:5760",
            "GUIDED",
            1,
            3,
            12.6,
            87.0,
            120,
            1,
            4,
            0,
            0.5,
            -0.25,
            "",
            "mode MANUAL -> GUIDED",
        ),
    ]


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
    good = to_json(SAMPLES[13])
    validator = jsonschema.Draft202012Validator(schema)
    assert validator.is_valid(good)
    assert not validator.is_valid(good | {"state": "finished"})  # not in the enum
    assert not validator.is_valid(good | {"extra": 1})  # additionalProperties
    assert not validator.is_valid({k: v for k, v in good.items() if k != "id"})  # required
    assert not validator.is_valid(good | {"x": "east"})
    path = to_json(SAMPLES[6])
    assert not jsonschema.Draft202012Validator(json_schema(m.Path)).is_valid(
        path | {"poses": [[1.0, 2.0, 3.0]]}  # rows of two
    )


def test_a_bad_object_is_one_line_naming_the_field() -> None:
    good = to_json(SAMPLES[3])
    with pytest.raises(JsonFormError, match=r"^PoseStamped\.pose\.yaw: missing$"):
        from_json(m.PoseStamped, good | {"pose": {"x": 1.0, "y": 2.0}})
    with pytest.raises(JsonFormError, match=r"^MapMsg\.data: not base64$"):
        from_json(m.MapMsg, to_json(SAMPLES[5]) | {"data": "***"})
    with pytest.raises(JsonFormError, match=r"^Twist\.v: must be finite"):
        from_json(m.Twist, to_json(SAMPLES[4]) | {"v": float("nan")})
