"""`zennav bench astar`: plan time and expansions on the Moving AI maps, beside pyastar2d.

Per map: the N longest scenarios (by the file's optimal length), each planned R times with the
fastest kept (the usual way to take scheduling noise out of a short timing), then the median
over the N. pyastar2d runs in the same process on the same queries, called as a Python user
calls it (float32 weights, inf for blocked cells, 8-connected). Note that it plans a different
problem: its diagonal steps cost 1, not sqrt(2), so its lengths are not comparable; only its
time is.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.maps import load_movingai_map, load_scenarios
from services.global_planner.planner import IMPROVED, TRADITIONAL, GridPlanner
from zennav.errors import CliError
from zennav.paths import default_movingai_dir, movingai_maps
from zennav.progress import Progress


@dataclass(frozen=True)
class MapBench:
    name: str
    width: int
    height: int
    scenarios: int
    traditional_ms: float  # median over scenarios of the fastest of R runs
    traditional_expanded: float
    improved_ms: float
    improved_expanded: float
    pyastar2d_ms: float | None  # None when pyastar2d is not installed


def add_parser(sub: Any) -> None:
    p = sub.add_parser("astar", help="global planner speed vs pyastar2d on Moving AI maps")
    p.add_argument(
        "--movingai",
        type=Path,
        default=None,
        help="folder of Moving AI .map and .map.scen files (default ../shared/benchmarks/movingai)",
    )
    p.add_argument("--scenarios", type=int, default=5, help="longest scenarios per map")
    p.add_argument("--repeat", type=int, default=5, help="runs per query; the fastest counts")
    p.add_argument("--maps", nargs="*", default=None, help="only these map names")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def _pyastar() -> Any:
    try:
        import pyastar2d
    except ImportError:
        return None
    return pyastar2d


def bench_map(name: str, map_path: Path, scen_path: Path, n: int, repeat: int) -> MapBench:
    grid = load_movingai_map(map_path)
    scenarios = sorted(load_scenarios(scen_path), key=lambda s: -s.optimal_length)[:n]
    planner = GridPlanner(grid)
    pa = _pyastar()
    weights = np.where(grid.blocked, np.inf, 1.0).astype(np.float32)
    t_ms, t_exp, i_ms, i_exp, p_ms = [], [], [], [], []
    for sc in scenarios:
        trad = [planner.plan(sc.start, sc.goal, TRADITIONAL) for _ in range(repeat)]
        impr = [planner.plan(sc.start, sc.goal, IMPROVED) for _ in range(repeat)]
        t_ms.append(min(r.plan_ms for r in trad))
        t_exp.append(trad[0].expanded)
        i_ms.append(min(r.plan_ms for r in impr))
        i_exp.append(impr[0].expanded)
        if pa is not None:
            (sx, sy), (gx, gy) = sc.start, sc.goal
            best = float("inf")
            for _ in range(repeat):
                t0 = time.perf_counter()
                path = pa.astar_path(weights, (sy, sx), (gy, gx), allow_diagonal=True)
                best = min(best, (time.perf_counter() - t0) * 1e3)
            if path is None:
                raise RuntimeError(f"pyastar2d found no path for {name} {sc.start}->{sc.goal}")
            p_ms.append(best)
    med = statistics.median
    return MapBench(
        name=name,
        width=grid.width,
        height=grid.height,
        scenarios=len(scenarios),
        traditional_ms=med(t_ms),
        traditional_expanded=med(t_exp),
        improved_ms=med(i_ms),
        improved_expanded=med(i_exp),
        pyastar2d_ms=med(p_ms) if p_ms else None,
    )


def run(args: argparse.Namespace) -> int:
    root = args.movingai if args.movingai is not None else default_movingai_dir()
    maps = movingai_maps(root) if root.is_dir() else []
    if not maps:
        raise CliError(f"no Moving AI maps with .scen files under {root}; pass --movingai DIR")
    if args.maps:
        wanted = set(args.maps)
        maps = [m for m in maps if m[0] in wanted]
        missing = wanted - {m[0] for m in maps}
        if missing:
            raise CliError(f"no such map under {root}: {', '.join(sorted(missing))}")
    if args.scenarios < 1 or args.repeat < 1:
        raise CliError("--scenarios and --repeat must be at least 1")
    progress = Progress("bench astar", len(maps))
    results = []
    for name, map_path, scen_path in maps:
        results.append(bench_map(name, map_path, scen_path, args.scenarios, args.repeat))
        progress.step(name)
    progress.done()
    if args.json:
        json.dump(
            {
                "scenarios_per_map": args.scenarios,
                "repeat": args.repeat,
                "pyastar2d": _pyastar() is not None,
                "maps": [to_json(r) for r in results],
            },
            sys.stdout,
        )
        sys.stdout.write("\n")
    else:
        print(markdown(results, args.scenarios, args.repeat))
    return 0


def to_json(r: MapBench) -> dict[str, Any]:
    return {
        "name": r.name,
        "width": r.width,
        "height": r.height,
        "scenarios": r.scenarios,
        "traditional": {"plan_ms": round(r.traditional_ms, 4), "expanded": r.traditional_expanded},
        "improved": {"plan_ms": round(r.improved_ms, 4), "expanded": r.improved_expanded},
        "pyastar2d": {"plan_ms": None if r.pyastar2d_ms is None else round(r.pyastar2d_ms, 4)},
    }


def markdown(results: list[MapBench], n: int, repeat: int) -> str:
    lines = [
        f"Median over the {n} longest scenarios per map of the fastest of {repeat} runs.",
        "",
        "| map | size | traditional ms | expanded | improved ms | expanded | pyastar2d ms "
        "| improved / pyastar2d | traditional / pyastar2d |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        if r.pyastar2d_ms is not None:
            py = f"{r.pyastar2d_ms:.2f}"
            ri = f"{r.improved_ms / r.pyastar2d_ms:.2f}"
            rt = f"{r.traditional_ms / r.pyastar2d_ms:.2f}"
        else:
            py = ri = rt = "n/a"
        lines.append(
            f"| {r.name} | {r.width}x{r.height} | {r.traditional_ms:.2f} "
            f"| {r.traditional_expanded:.0f} | {r.improved_ms:.2f} | {r.improved_expanded:.0f} "
            f"| {py} | {ri} | {rt} |"
        )
    if results and results[0].pyastar2d_ms is None:
        lines += ["", "pyastar2d is not installed: pip install 'zennav[bench]'"]
    return "\n".join(lines)
