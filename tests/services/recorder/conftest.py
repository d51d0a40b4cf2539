"""Fixtures of the recorder tests: Foxglove's JSON schemas from ../shared/schemas/foxglove, to
validate view messages against (a test that uses them skips cleanly where ../shared is absent)."""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema
import pytest

SCHEMAS = Path(__file__).resolve().parents[4] / "shared" / "schemas" / "foxglove"


@functools.cache
def _validator(name: str) -> jsonschema.protocols.Validator | None:
    path = SCHEMAS / f"{name.removeprefix('foxglove.')}.json"
    if not path.is_file():
        return None
    schema = json.loads(path.read_text())
    assert schema["title"] == name
    cls = jsonschema.validators.validator_for(schema)
    return cls(schema, format_checker=jsonschema.FormatChecker())  # type: ignore[no-any-return]


def validate(doc: Any, name: str) -> None:
    """``doc`` against foxglove-sdk's schema ``name`` (foxglove.Grid, ...); skip without it."""
    v = _validator(name)
    if v is None:
        pytest.skip(f"no Foxglove schemas at {SCHEMAS}")
    v.validate(doc)


@pytest.fixture
def foxglove() -> Callable[[Any, str], None]:
    """:func:`validate`: a view message against its Foxglove schema."""
    return validate
