"""`zennav experiment ...`: the paper's experiments, reproduced."""

from __future__ import annotations

from typing import Any


def add_parser(sub: Any) -> None:
    from zennav.lab.experiments import fusion, movingai, table1, vehicle

    p = sub.add_parser("experiment", help="run one of the paper's experiments")
    exp = p.add_subparsers(dest="experiment", required=True, parser_class=type(p))
    table1.add_parser(exp)
    movingai.add_parser(exp)
    fusion.add_parser(exp)
    vehicle.add_parser(exp)
