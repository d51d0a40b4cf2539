"""`zennav bench ...`: speed measurements. Tests never time anything; these do."""

from __future__ import annotations

from typing import Any


def add_parser(sub: Any) -> None:
    from zennav.lab.bench import astar, bridge, bus, dwa, record, scale

    p = sub.add_parser("bench", help="measure speed")
    b = p.add_subparsers(dest="bench", required=True, parser_class=type(p))
    astar.add_parser(b)
    dwa.add_parser(b)
    bus.add_parser(b)
    record.add_parser(b)
    bridge.add_parser(b)
    scale.add_parser(b)
