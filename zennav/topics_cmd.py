"""`zennav topics`: every topic of a robot, from the registry (common.topics.REGISTRY).

One table: the key (with the namespace), the message type, the delivery (``reliable`` or
``droppable``), whether the newest value is also served to get() (late joiners), and what the
topic carries. ``--json`` prints ``{"topics": [{"name", "key", "type", "delivery", "served",
"doc"}]}``. It joins no bus: the registry is the contract, whatever runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from common.topics import REGISTRY, TopicError, Topics
from zennav.errors import CliError


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "topics",
        help="list every topic: key, message type, delivery",
        description="List the topic registry: key, message type, delivery, served, meaning.",
    )
    p.add_argument(
        "--robot",
        "--namespace",
        dest="robot",
        default="robot0",
        help="the namespace of the keys zennav/<robot>/... (default robot0)",
    )
    p.add_argument("--json", action="store_true", help='{"topics": [...]} on stdout')
    p.set_defaults(func=run_cmd)


def rows(robot: str) -> list[dict[str, Any]]:
    try:
        topics = Topics(robot)
    except TopicError as exc:
        raise CliError(str(exc)) from None
    return [
        {
            "name": t.name,
            "key": f"{topics.root}/{t.suffix}",
            "type": t.type.__name__,
            "delivery": t.delivery,
            "served": t.served,
            "doc": t.doc,
        }
        for t in REGISTRY
    ]


def table(items: list[dict[str, Any]]) -> str:
    head = ["KEY", "TYPE", "DELIVERY", "SERVED", "MEANING"]
    body = [
        [r["key"], r["type"], r["delivery"], "yes" if r["served"] else "no", r["doc"]]
        for r in items
    ]
    widths = [max(len(row[i]) for row in [head, *body]) for i in range(len(head))]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
        for row in [head, *body]
    )


def run_cmd(args: argparse.Namespace) -> int:
    items = rows(args.robot)
    if args.json:
        sys.stdout.write(json.dumps({"topics": items}) + "\n")
    else:
        print(table(items))
    return 0
