"""`zennav defaults`: every tunable default with its unit, read from the dataclasses themselves
(their source comments carry the units), so the documentation cannot drift from the code."""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import re
from typing import Any

from common.kinematics import RobotParams
from services.keypoint_manager.manager import KeypointConfig
from services.local_planner.controller import ControllerConfig
from services.local_planner.dwa import DwaConfig
from zennav.scenario import ScannerSpec

SECTIONS: dict[str, type[Any]] = {
    "robot": RobotParams,
    "dwa": DwaConfig,
    "controller": ControllerConfig,
    "keypoints": KeypointConfig,
    "scanner": ScannerSpec,
}


def field_comments(cls: type[Any]) -> dict[str, str]:
    """``name: type = default  # comment`` lines of a dataclass body, comment by field name."""
    out: dict[str, str] = {}
    for line in inspect.getsource(cls).splitlines():
        m = re.match(r"\s+(\w+): [^=]+= .*?#\s*(.*)$", line)
        if m:
            out[m.group(1)] = m.group(2).strip()
    return out


def markdown() -> str:
    lines = []
    for section, cls in SECTIONS.items():
        notes = field_comments(cls)
        lines += [
            f"`{section}:` ({cls.__module__}.{cls.__name__})",
            "",
            "| key | default | meaning |",
            "|---|---|---|",
        ]
        for f in dataclasses.fields(cls):
            note = notes.get(f.name, "").replace("|", "\\|")
            lines.append(f"| {f.name} | {f.default!r} | {note} |")
        lines.append("")
    return "\n".join(lines)


def add_parser(sub: Any) -> None:
    p = sub.add_parser("defaults", help="print the robot and planner defaults with their units")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(markdown())
    return 0
