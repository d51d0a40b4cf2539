"""`zennav experiment movingai`: the global planner's quality on the Moving AI benchmark.

Three questions, every map, every scenario (or a deterministic sample):

* exact: does traditional A* with no corner cutting, the octile heuristic and weight 1
  reproduce each scenario's optimal length, to the file's rounding?
* does the improved A*'s key-point path stay clear of every blocked cell, and how long is it
  against the octile optimum?
* how many nodes does the improved A* expand against the paper's traditional A*?

The expansion figure: per map, the median of the improved A*'s expansions over the map's
scenarios divided by the median of the traditional A*'s; then the median of that ratio over
the maps, so each map counts once whatever its number of scenarios (maze512 has 11960).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import statistics
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from common.clearance import obstacle_distance
from common.kinematics import RobotParams
from common.maps import Scenario, load_movingai_map, load_scenarios
from services.global_planner import smoothing
from services.global_planner.planner import (
    IMPROVED,
    TRADITIONAL,
    Diagonal,
    GridPlanner,
    Heuristic,
    PlannerOptions,
    for_costmap,
)
from zennav.errors import CliError
from zennav.paths import default_movingai_dir, movingai_maps
from zennav.progress import Progress

# The search the .scen optimal lengths were made with.
EXACT = replace(
    TRADITIONAL, diagonal=Diagonal.NO_CORNER_CUTTING, heuristic=Heuristic.OCTILE, weight=1.0
)


def scenario_tolerance(sc: Scenario) -> float:
    """How far a correct length may sit from the printed one [cells].

    Half a unit in the last printed place, plus 2e-6 relative: the files' generator summed in
    single precision, so some printed lengths are not the correctly rounded exact sums (14 of
    8room_000's 1940 differ from the exact octile sum by 0.000502, over half of 0.001).
    """
    return sc.tolerance + 2e-6 * sc.optimal_length


@dataclass(frozen=True)
class MapQuality:
    name: str
    scenarios: int
    exact_max_error: float  # [cells] largest |A* length - file's optimal length|
    exact_failures: int  # scenarios beyond scenario_tolerance
    unsafe_key_paths: int  # improved key-point paths with a segment within D_st of a blocked cell
    improved_length_ratio: float  # mean over scenarios of improved length / optimal length
    improved_clearance: float  # [cells] mean over scenarios of the key path's least clearance
    traditional_expanded_median: float
    improved_expanded_median: float

    @property
    def expanded_ratio(self) -> float:
        return self.improved_expanded_median / max(self.traditional_expanded_median, 1.0)


def sample(scenarios: list[Scenario], n: int | None) -> list[Scenario]:
    """Every scenario, or n spread evenly over the file (its buckets run short to long)."""
    if n is None or n >= len(scenarios):
        return scenarios
    idx = np.unique(np.linspace(0, len(scenarios) - 1, n).round().astype(int))
    return [scenarios[i] for i in idx]


def key_path_is_safe(planner: GridPlanner, points: np.ndarray) -> bool:
    padded, stride = planner.padded_grid()
    return all(
        smoothing.segment_is_safe(
            padded, stride, *map(float, points[i]), *map(float, points[i + 1])
        )
        for i in range(len(points) - 1)
    )


def least_clearance(distance: np.ndarray, points: np.ndarray) -> float:
    """[cells] The smallest obstacle distance (``obstacle_distance`` at 1 cell/unit) met along
    a key-point polyline, sampled every 0.1 cell, start and goal cells left out (a scenario
    may start beside a wall)."""
    least = math.inf
    pts = points.astype(np.float64)
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        n = max(2, math.ceil(math.hypot(x1 - x0, y1 - y0) / 0.1) + 1)
        t = np.linspace(0.0, 1.0, n)
        cx = np.floor(x0 + t * (x1 - x0) + 0.5).astype(np.int64)
        cy = np.floor(y0 + t * (y1 - y0) + 0.5).astype(np.int64)
        ends = ((cx == pts[0, 0]) & (cy == pts[0, 1])) | ((cx == pts[-1, 0]) & (cy == pts[-1, 1]))
        if (~ends).any():
            least = min(least, float(distance[cy[~ends], cx[~ends]].min()))
    return least if math.isfinite(least) else 0.0


def evaluate_map(
    name: str, map_path: Path, scen_path: Path, n: int | None, options: PlannerOptions = IMPROVED
) -> MapQuality:
    grid = load_movingai_map(map_path)
    planner = GridPlanner(grid)
    distance = obstacle_distance(grid.blocked, 1.0)
    scenarios = [s for s in sample(load_scenarios(scen_path), n) if s.start != s.goal]
    max_err = 0.0
    failures = 0
    unsafe = 0
    ratios = []
    clearances = []
    t_exp = []
    i_exp = []
    for sc in scenarios:
        exact = planner.plan(sc.start, sc.goal, EXACT)
        err = abs(exact.raw_length - sc.optimal_length)
        max_err = max(max_err, err)
        failures += err > scenario_tolerance(sc)
        trad = planner.plan(sc.start, sc.goal, TRADITIONAL)
        impr = planner.plan(sc.start, sc.goal, options)
        unsafe += not key_path_is_safe(planner, impr.key_points)
        ratios.append(impr.length / sc.optimal_length)
        clearances.append(least_clearance(distance, impr.key_points))
        t_exp.append(trad.expanded)
        i_exp.append(impr.expanded)
    return MapQuality(
        name=name,
        scenarios=len(scenarios),
        exact_max_error=max_err,
        exact_failures=failures,
        unsafe_key_paths=unsafe,
        improved_length_ratio=float(np.mean(ratios)),
        improved_clearance=float(np.mean(clearances)),
        traditional_expanded_median=float(statistics.median(t_exp)),
        improved_expanded_median=float(statistics.median(i_exp)),
    )


def add_parser(sub: Any) -> None:
    p = sub.add_parser("movingai", help="global planner quality on the Moving AI benchmark")
    p.add_argument(
        "--movingai",
        type=Path,
        default=None,
        help="folder of .map and .map.scen files (default ../shared/benchmarks/movingai)",
    )
    p.add_argument(
        "--sample",
        type=int,
        default=None,
        help="scenarios per map, spread over the file (default: all)",
    )
    p.add_argument(
        "--costmap",
        choices=("paper", "inflated"),
        default="paper",
        help="the improved A* for a point (the paper's) or robot-sized, the default robot "
        "profile's radius in cells (inflation)",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


@dataclass(frozen=True)
class Summary:
    maps: list[MapQuality]

    @property
    def scenarios(self) -> int:
        return sum(m.scenarios for m in self.maps)

    @property
    def mean_length_ratio(self) -> float:
        """Mean improved length / optimum over every scenario evaluated."""
        total = sum(m.improved_length_ratio * m.scenarios for m in self.maps)
        return total / max(self.scenarios, 1)

    @property
    def median_expanded_ratio(self) -> float:
        return float(statistics.median(m.expanded_ratio for m in self.maps))


def run(args: argparse.Namespace) -> int:
    root = args.movingai if args.movingai is not None else default_movingai_dir()
    maps = movingai_maps(root) if root.is_dir() else []
    if not maps:
        raise CliError(f"no Moving AI maps with .scen files under {root}; pass --movingai DIR")
    if args.sample is not None and args.sample < 1:
        raise CliError("--sample must be at least 1")
    # Moving AI maps have no scale: a cell is a unit, and the robot's radius is in units.
    options = for_costmap(IMPROVED, args.costmap, RobotParams().radius)
    progress = Progress("experiment movingai", len(maps))
    results = []
    for name, map_path, scen_path in maps:
        results.append(evaluate_map(name, map_path, scen_path, args.sample, options))
        progress.step(name)
    progress.done()
    summary = Summary(results)
    if args.json:
        json.dump(to_json(summary), sys.stdout)
        sys.stdout.write("\n")
    else:
        print(markdown(summary))
    return 0


def to_json(s: Summary) -> dict[str, Any]:
    return {
        "scenarios": s.scenarios,
        "mean_length_ratio": round(s.mean_length_ratio, 6),
        "median_expanded_ratio": round(s.median_expanded_ratio, 6),
        "exact_failures": sum(m.exact_failures for m in s.maps),
        "unsafe_key_paths": sum(m.unsafe_key_paths for m in s.maps),
        "maps": [
            {
                "name": m.name,
                "scenarios": m.scenarios,
                "exact_max_error": round(m.exact_max_error, 7),
                "exact_failures": m.exact_failures,
                "unsafe_key_paths": m.unsafe_key_paths,
                "improved_length_ratio": round(m.improved_length_ratio, 6),
                "improved_clearance": round(m.improved_clearance, 6),
                "traditional_expanded_median": m.traditional_expanded_median,
                "improved_expanded_median": m.improved_expanded_median,
                "expanded_ratio": round(m.expanded_ratio, 6),
            }
            for m in s.maps
        ],
    }


def markdown(s: Summary) -> str:
    lines = [
        "| map | scenarios | exact: max error | exact: failures | unsafe key paths "
        "| improved length / optimum | least clearance [cells] "
        "| median expanded, traditional | improved | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in s.maps:
        lines.append(
            f"| {m.name} | {m.scenarios} | {m.exact_max_error:.6f} | {m.exact_failures} "
            f"| {m.unsafe_key_paths} | {m.improved_length_ratio:.4f} "
            f"| {m.improved_clearance:.3f} "
            f"| {m.traditional_expanded_median:.0f} | {m.improved_expanded_median:.0f} "
            f"| {m.expanded_ratio:.3f} |"
        )
    lines += [
        "",
        f"{s.scenarios} scenarios: improved length / optimum, mean {s.mean_length_ratio:.4f}; "
        f"median over maps of the expansion ratio {s.median_expanded_ratio:.3f}.",
    ]
    return "\n".join(lines)
