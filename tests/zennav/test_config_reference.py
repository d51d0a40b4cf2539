"""docs/configuration.md is the reference rendered from the config classes, and render() says
each key's name, type, default, unit and meaning from the source."""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from zennav.config_reference import HEADER, render
from zennav.defaults_cmd import reference_sections

DOC = Path(__file__).resolve().parents[2] / "docs" / "configuration.md"


class Mode(enum.StrEnum):
    FAST = "fast"
    SLOW = "slow"


@dataclass(frozen=True)
class Inner:
    """An inner section. These defaults are the only defaults."""

    depth: int = 2  # [-] how deep


@dataclass(frozen=True)
class Outer:
    """These defaults are the only defaults."""

    name: str  # [-] what it is called
    speed: float = 1.0  # [m/s] forward
    mode: Mode = Mode.FAST  # [-] how
    wrapped: float = 0.5  # [s] a comment long enough that its line comes near the line length, so
    # it goes on here.
    # The side it keeps to.
    side: Literal["left", "right"] = "left"  # [-] a side
    span: tuple[float, float] | None = None  # [m] ends (an open
    # parenthesis goes on)
    near: float = 1.0  # [m] a comment that ends no sentence and reaches far enough across it
    # A capital begins the next key's block, however near the line length the comment came.
    far: float = 2.0  # [m] beyond
    # The inner part.
    inner: Inner = field(default_factory=Inner)


EXPECTED = HEADER + (
    """
## The top level (tests.zennav.test_config_reference.Outer)

| key | type | default | unit | meaning |
|---|---|---|---|---|
| `name` | str | required | - | what it is called |
| `speed` | float | 1.0 | m/s | forward |
| `mode` | "fast" \\| "slow" | "fast" | - | how |
| `wrapped` | float | 0.5 | s | a comment long enough that its line comes near the line length, \
so it goes on here. |
| `side` | "left" \\| "right" | "left" | - | a side. The side it keeps to. |
| `span` | [float, float] \\| null | null | m | ends (an open parenthesis goes on) |
| `near` | float | 1.0 | m | a comment that ends no sentence and reaches far enough across it |
| `far` | float | 2.0 | m | beyond. A capital begins the next key's block, however near the \
line length the comment came. |

## `inner` (tests.zennav.test_config_reference.Inner)

The inner part.

An inner section.

| key | type | default | unit | meaning |
|---|---|---|---|---|
| `inner.depth` | int | 2 | - | how deep |
"""
).replace("tests.zennav.test_config_reference", __name__)


def test_render_gives_every_key_with_type_default_unit_and_meaning() -> None:
    assert render({"": Outer}) == EXPECTED


def test_a_prefix_names_the_keys_of_its_section() -> None:
    text = render({"tiny": Inner})
    assert f"## `tiny` ({__name__}.Inner)" in text
    assert "| `tiny.depth` | int | 2 | - | how deep |" in text


def test_every_key_of_every_section_is_in_the_reference() -> None:
    text = render(reference_sections())
    for prefix, cls in reference_sections().items():
        for f in dataclasses.fields(cls):
            name = f"{prefix}.{f.name}" if prefix else f.name
            assert f"`{name}`" in text, name


def test_docs_configuration_md_is_the_reference_of_the_current_classes() -> None:
    text = render(reference_sections())
    assert DOC.is_file(), "docs/configuration.md is missing: run `make docs`"
    assert DOC.read_text() == text, (
        "docs/configuration.md differs from the config classes: run `make docs`"
    )
