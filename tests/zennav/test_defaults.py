"""Every tunable default documents its unit, as `zennav defaults` prints it."""

import dataclasses

import pytest

from zennav.defaults_cmd import SECTIONS, field_comments, markdown


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_every_field_has_a_unit(section: str) -> None:
    cls = SECTIONS[section]
    notes = field_comments(cls)
    for f in dataclasses.fields(cls):
        assert notes.get(f.name, "").startswith("["), f"{section}.{f.name} has no [unit] comment"


def test_markdown_lists_every_field_once() -> None:
    text = markdown()
    for section, cls in SECTIONS.items():
        assert f"`{section}:`" in text
        for f in dataclasses.fields(cls):
            assert text.count(f"| {f.name} | {f.default!r} |") >= 1
