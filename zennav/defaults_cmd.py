"""`zennav defaults`: every key of a stack config with its default and unit, read from the
dataclasses themselves (their ``# [unit] meaning`` source comments), so the documentation
cannot drift from the code.

The sections: the launch keys at the top level (common.stack.StackConfig), the robot profile,
each service's own section (``services/<name>/config.py``, nested sections such as
``local_planner.dwa`` on their own) and a scenario file's scanner. A key with no default is
``required``.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from typing import Any

from common.stack import StackConfig
from sim.scenario import ScannerSpec
from zennav.config_reference import default_text, field_notes, render
from zennav.registry import SERVICE_CONFIGS

STACK = "stack"  # the section name of the top-level launch keys


def _sections() -> dict[str, type[Any]]:
    """Section path -> dataclass: the stack, its nested ones (robot), each service's."""
    out: dict[str, type[Any]] = {}

    def walk(path: str, cls: type[Any]) -> None:
        out[path] = cls
        for name, cls2 in nested(cls).items():
            walk(name if path == STACK else f"{path}.{name}", cls2)

    walk(STACK, StackConfig)
    for name, cls in SERVICE_CONFIGS.items():
        walk(name, cls)
    out["scenario: scanner"] = ScannerSpec
    return out


def nested(cls: type[Any]) -> dict[str, type[Any]]:
    """The fields of ``cls`` that are dataclasses themselves (sections of their own)."""
    hints = typing.get_type_hints(cls)
    return {
        f.name: hints[f.name]
        for f in dataclasses.fields(cls)
        if isinstance(hints[f.name], type) and dataclasses.is_dataclass(hints[f.name])
    }


def keys(cls: type[Any]) -> list[dataclasses.Field[Any]]:
    """The fields of ``cls`` that are keys (not nested sections)."""
    sub = nested(cls)
    return [f for f in dataclasses.fields(cls) if f.name not in sub]


def field_comments(cls: type[Any]) -> dict[str, str]:
    """Field name -> the comment beside it (``[unit] meaning``), over ``cls`` and its
    dataclass bases: the configuration reference's reading of the source."""
    return {name: note.beside for name, note in field_notes(cls).items()}


SECTIONS: dict[str, type[Any]] = _sections()


def markdown() -> str:
    lines = []
    for section, cls in SECTIONS.items():
        notes = field_comments(cls)
        title = "the top level" if section == STACK else f"`{section}:`"
        lines += [
            f"{title} ({cls.__module__}.{cls.__name__})",
            "",
            "| key | default | meaning |",
            "|---|---|---|",
        ]
        for f in keys(cls):
            note = notes.get(f.name, "").replace("|", "\\|")
            default = default_text(f).replace("|", "\\|")
            lines.append(f"| {f.name} | {default} | {note} |")
        lines.append("")
    return "\n".join(lines)


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "defaults",
        help="print every stack-config key with its default and unit",
        description="Every key of a stack config (launch keys, robot, each service's section).",
    )
    p.add_argument(
        "--markdown",
        action="store_true",
        help="the full reference, with types and whole comments (docs/configuration.md)",
    )
    p.set_defaults(func=run)


def reference_sections() -> dict[str, type[Any]]:
    """What docs/configuration.md documents: the launch keys (robot nested) and each service."""
    return {"": StackConfig, **SERVICE_CONFIGS}


def run(args: argparse.Namespace) -> int:
    if args.markdown:
        print(render(reference_sections()), end="")
    else:
        print(markdown())
    return 0
