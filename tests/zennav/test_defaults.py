"""Every key of a stack config documents its unit, as `zennav defaults` prints it."""

import dataclasses

import pytest

from common.kinematics import RobotParams
from common.stack import StackConfig
from zennav.config_reference import REQUIRED
from zennav.defaults_cmd import (
    SECTIONS,
    STACK,
    default_text,
    field_comments,
    keys,
    markdown,
)
from zennav.registry import SERVICE_CONFIGS


def test_every_config_class_is_a_section() -> None:
    assert SECTIONS[STACK] is StackConfig
    assert SECTIONS["robot"] is RobotParams
    for name, cls in SERVICE_CONFIGS.items():
        assert SECTIONS[name] is cls
    assert "local_planner.dwa" in SECTIONS
    assert "local_planner.controller" in SECTIONS


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_every_field_has_a_unit(section: str) -> None:
    cls = SECTIONS[section]
    notes = field_comments(cls)
    missing = [
        f"{cls.__module__}.{cls.__name__}.{f.name}"
        for f in keys(cls)
        if not notes.get(f.name, "").startswith("[")
    ]
    assert not missing, f"no `# [unit] meaning` comment on: {', '.join(missing)}"


def test_markdown_lists_every_key_of_every_section_once() -> None:
    text = markdown()
    for section, cls in SECTIONS.items():
        if section != STACK:
            assert text.count(f"`{section}:` ({cls.__module__}.{cls.__name__})") == 1
        block = text.split(f"({cls.__module__}.{cls.__name__})", 1)[1].split("\n\n", 2)[1]
        for f in keys(cls):
            assert block.count(f"| {f.name} | {default_text(f)} |") == 1, (section, f.name)


def test_defaults_are_written_as_in_yaml() -> None:
    by_name = {f.name: f for f in dataclasses.fields(StackConfig)}
    assert default_text(by_name["services"]) == REQUIRED
    assert default_text(by_name["goal"]) == "null"
    assert default_text(by_name["endpoints"]) == "{}"
    assert default_text(by_name["namespace"]) == '"robot0"'
    mode = {f.name: f for f in dataclasses.fields(SECTIONS["local_planner"])}["mode"]
    assert default_text(mode) == '"improved"'  # a StrEnum by its value
