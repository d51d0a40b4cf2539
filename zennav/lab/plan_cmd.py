"""`zennav plan`: one or many queries on one map, as a table, JSON or a picture."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from common.maps import load_map, load_scenarios
from services.global_planner.errors import PlanningError
from services.global_planner.planner import (
    ALGORITHMS,
    Cell,
    Diagonal,
    GridPlan,
    GridPlanner,
    Heuristic,
    PlannerOptions,
    with_overrides,
)
from zennav.errors import CliError
from zennav.progress import Progress


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "plan",
        help="plan paths on a map",
        description="Plan on MAP (.map, ROS .yaml or ASCII .txt). Cells are x = column, "
        "y = row, (0,0) the top-left cell, as in Moving AI.",
    )
    p.add_argument("map", metavar="MAP", type=Path)
    q = p.add_mutually_exclusive_group(required=True)
    q.add_argument("--start", metavar="X,Y", type=parse_cell, help="start cell")
    q.add_argument("--scen", metavar="FILE.scen", type=Path, help="every query of a scenario file")
    p.add_argument("--goal", metavar="X,Y", type=parse_cell, help="goal cell (with --start)")
    p.add_argument("--algorithm", choices=sorted(ALGORITHMS), default="improved")
    p.add_argument("--diagonal", choices=[d.value for d in Diagonal])
    p.add_argument("--heuristic", choices=[h.value for h in Heuristic])
    p.add_argument("--weight", metavar="W|paper", type=parse_weight)
    p.add_argument(
        "--repeat",
        metavar="N",
        type=parse_positive,
        default=1,
        help="run each query N times; plan_ms is the fastest",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--png",
        metavar="OUT.png",
        type=parse_png,
        help="draw the map, searched cells and path (the first query)",
    )
    p.set_defaults(func=run)


def parse_cell(text: str) -> Cell:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in whole cells, got {text!r}") from None


def parse_png(text: str) -> Path:
    if not text.lower().endswith(".png"):
        raise argparse.ArgumentTypeError(
            f"the picture is written as PNG: name it *.png, not {text!r}"
        )
    return Path(text)


def parse_weight(text: str) -> str:
    if text == "paper":
        return text
    try:
        w = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number >= 1 or 'paper', got {text!r}"
        ) from None
    if not w >= 1.0 or w == float("inf"):
        raise argparse.ArgumentTypeError(f"weight must be a finite number >= 1, got {text!r}")
    return text


def parse_positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return n


def run(args: argparse.Namespace) -> int:
    grid = load_map(args.map)
    if args.scen is not None:
        if args.goal is not None:
            raise CliError("--goal goes with --start, not with --scen")
        scenarios = load_scenarios(args.scen)
        for sc in scenarios:
            if (sc.width, sc.height) != (grid.width, grid.height):
                raise CliError(
                    f"{args.scen}: scenarios are for a {sc.width}x{sc.height} map, "
                    f"{args.map} is {grid.width}x{grid.height}"
                )
        queries = [(sc.start, sc.goal) for sc in scenarios]
    else:
        if args.goal is None:
            raise CliError("--start needs --goal")
        queries = [(args.start, args.goal)]

    options = with_overrides(
        ALGORITHMS[args.algorithm],
        diagonal=args.diagonal,
        heuristic=args.heuristic,
        weight=args.weight,
    )
    planner = GridPlanner(grid)
    entries: list[dict[str, Any]] = []
    progress = Progress("plan", len(queries), enabled=len(queries) > 20)
    for i, (start, goal) in enumerate(queries):
        entry, result = plan_one(planner, start, goal, options, args.repeat)
        if i == 0 and args.png is not None:
            draw_first(args.png, planner, result, start, goal)
        entries.append(entry)
        progress.step()
    progress.done()

    if args.json:
        json.dump({"results": entries}, sys.stdout, separators=(",", ":"))
        sys.stdout.write("\n")
    else:
        print_table(entries, options)
    return 0


def plan_one(
    planner: GridPlanner, start: Cell, goal: Cell, options: PlannerOptions, repeat: int
) -> tuple[dict[str, Any], GridPlan | None]:
    try:
        best: GridPlan | None = None
        for _ in range(repeat):
            r = planner.plan(start, goal, options)
            if best is None or r.plan_ms < best.plan_ms:
                best = r
        assert best is not None
    except PlanningError as exc:
        return {
            "start": list(start),
            "goal": list(goal),
            "found": False,
            "error": str(exc),
            "status": exc.status,
            "raw_length": None,
            "length": None,
            "expanded": None,
            "generated": None,
            "turns": None,
            "plan_ms": None,
            "weight": None,
            "obstacle_rate": None,
            "path": [],
            "key_points": [],
        }, None
    return result_json(best), best


def result_json(r: GridPlan) -> dict[str, Any]:
    return {
        "start": list(r.start),
        "goal": list(r.goal),
        "found": True,
        "raw_length": round(r.raw_length, 6),
        "length": round(r.length, 6),
        "expanded": r.expanded,
        "generated": r.generated,
        "turns": r.turns,
        "plan_ms": round(r.plan_ms, 4),
        "weight": round(r.weight, 6),
        "obstacle_rate": round(r.obstacle_rate, 6),
        "path": r.path.tolist(),
        "key_points": r.key_points.tolist(),
    }


def draw_first(
    out: Path, planner: GridPlanner, result: GridPlan | None, start: Cell, goal: Cell
) -> None:
    from zennav.lab.draw import draw_plan

    searched = planner.searched_cells() if result is not None else None
    draw_plan(out, planner.grid, result, start, goal, searched)


def print_table(entries: list[dict[str, Any]], options: PlannerOptions) -> None:
    print(
        f"diagonal={options.diagonal.value} heuristic={options.heuristic.value} "
        f"weight={options.weight} remove_redundant={options.remove_redundant}"
    )
    head = [
        "start",
        "goal",
        "raw_length[m]",
        "length[m]",
        "expanded",
        "generated",
        "turns",
        "plan_ms",
    ]
    rows: list[list[str]] = []
    for e in entries:
        cells = [f"{e['start'][0]},{e['start'][1]}", f"{e['goal'][0]},{e['goal'][1]}"]
        if e["found"]:
            cells += [
                f"{e['raw_length']:.3f}",
                f"{e['length']:.3f}",
                str(e["expanded"]),
                str(e["generated"]),
                str(e["turns"]),
                f"{e['plan_ms']:.3f}",
            ]
        else:
            cells += ["no path: " + e["error"]]
        rows.append(cells)
    widths = [len(h) for h in head]
    for r in rows:
        if len(r) == len(head):
            widths = [max(w, len(c)) for w, c in zip(widths, r, strict=True)]
    print("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
    for r in rows:
        if len(r) == len(head):
            print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
        else:
            print("  ".join(c.rjust(w) for c, w in zip(r[:2], widths, strict=False)) + "  " + r[2])
