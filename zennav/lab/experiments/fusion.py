"""`zennav experiment fusion`: the paper's section 5.2, reproduced and then stress-tested.

1. The paper's scenario (zennav/scenarios/paper_fusion.yaml): a 20 m map with one moving and
   two unknown static obstacles, where a DWA guided by the goal alone is trapped in a local
   optimum and the fusion reaches the goal.
2. N random scenarios from a seed (zennav.lab.fusion_scenarios), each run with every arm.

Rates are shares of the N scenarios; mean_time_s and mean_path_length are over the runs that
reached the goal; mean_min_clearance over all runs (the robot disc's closest approach to any
obstacle, negative on a collision).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from common.config import ConfigError
from common.kinematics import RobotParams
from sim.obstacles import rasterize_unknown
from sim.scenario import Scenario, load_scenario, save_scenario
from zennav.errors import CliError
from zennav.figure import RunPanel, draw_runs
from zennav.lab.fusion_scenarios import MAP_CLASSES, MOVER_SPACING, MapClass, random_scenario
from zennav.lab.lockstep import Arm, Outcome, RunResult, StackSettings, default_settings, run
from zennav.progress import Progress

DEFAULT_ARMS = (Arm.FUSION, Arm.DWA_GOAL)


def paper_scenario() -> Scenario:
    ref = resources.files("zennav").joinpath("scenarios/paper_fusion.yaml")
    with resources.as_file(ref) as path:
        return load_scenario(path)


@dataclass(frozen=True)
class Record:
    """One run, without its trajectory (cheap to send between processes)."""

    scenario: str
    map_class: str
    seed: int
    arm: str
    outcome: str
    time_s: float  # [s]
    path_length: float  # [m]
    min_clearance: float  # [m]
    collisions: int
    hit: str | None
    replans: int
    min_clearance_static: float  # [m] to walls and static obstacles
    min_clearance_movers: float  # [m] to moving obstacles (inf: the scenario has none)
    route_flips: int
    refused: int  # commands the final clearance check replaced by braking


def record(sc: Scenario, map_class: str, seed: int, arm: Arm, r: RunResult) -> Record:
    return Record(
        sc.name,
        map_class,
        seed,
        arm.value,
        r.outcome.value,
        r.time_s,
        r.path_length,
        r.min_clearance,
        r.collisions,
        r.hit,
        r.replans,
        r.min_clearance_static,
        r.min_clearance_movers,
        r.route_flips,
        r.refused,
    )


class Job(NamedTuple):
    """One random scenario to run under every arm, in a worker process."""

    seed: int
    map_class: MapClass
    mover_spacing: float  # [m]
    arms: tuple[str, ...]  # Arm values
    draw: Path | None  # the directory its figure goes into, if drawn
    settings: StackSettings | None


def _run_seed(job: Job) -> list[Record]:
    """One random scenario under every arm; drawn into ``draw`` (a directory) if given, so that
    the figures need no second run."""
    sc = random_scenario(job.seed, job.map_class, job.mover_spacing, _robot(job.settings))
    runs = {Arm(a): run(sc, Arm(a), job.settings) for a in job.arms}
    if job.draw is not None:
        draw_runs(job.draw / f"{sc.name}.png", [panel(sc, a, r) for a, r in runs.items()])
    return [record(sc, job.map_class, job.seed, a, r) for a, r in runs.items()]


def _run_paper(arm: Arm, settings: StackSettings | None = None) -> RunResult:
    return run(paper_scenario(), arm, settings)


def summarise(records: list[Record]) -> dict[str, float]:
    """Rates and means; the closest approach to a mover per run, over the runs with movers
    (its 5th to 75th percentiles); the route flips, in all and in runs that timed out."""
    n = max(len(records), 1)
    reached = [r for r in records if r.outcome == Outcome.REACHED]
    movers = [r.min_clearance_movers for r in records if np.isfinite(r.min_clearance_movers)]
    return {
        "runs": len(records),
        "success_rate": len(reached) / n,
        "collision_rate": sum(r.outcome == Outcome.COLLISION for r in records) / n,
        "timeout_rate": sum(r.outcome == Outcome.TIMEOUT for r in records) / n,
        "stuck_rate": sum(r.outcome == Outcome.STUCK for r in records) / n,
        "mean_time_s": _mean([r.time_s for r in reached]),
        "mean_path_length": _mean([r.path_length for r in reached]),
        "mean_min_clearance": _mean([r.min_clearance for r in records]),
        "median_min_clearance_static": _median([r.min_clearance_static for r in records]),
        **{f"mover_approach_p{q}": _percentile(movers, q) for q in (5, 25, 50, 75)},
        "route_flips": float(sum(r.route_flips for r in records)),
        "timeouts_with_flips": float(
            sum(r.outcome == Outcome.TIMEOUT and r.route_flips > 0 for r in records)
        ),
        "refused_commands": float(sum(r.refused for r in records)),
    }


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else float("nan")


def _percentile(values: list[float], q: int) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def panel(sc: Scenario, arm: Arm, r: RunResult) -> RunPanel:
    g = sc.grid
    return RunPanel(
        title=f"{sc.name}: {arm.value}, {r.outcome.value} at {r.time_s:.1f} s",
        blocked=g.blocked,
        unknown=rasterize_unknown(g, sc.unknown),
        resolution=g.resolution,
        origin=g.origin,
        start=sc.start,
        goal=sc.goal,
        trajectory=r.trajectory,
        global_paths=r.global_paths,
        trails=list(r.obstacle_trails.values()),
        radii=[m.radius for m in sc.moving],
    )


def add_parser(sub: Any) -> None:
    p = sub.add_parser("fusion", help="Figure 6 and random scenarios: fusion vs goal-only DWA")
    p.add_argument("--scenarios", type=int, default=200, help="random scenarios (N)")
    p.add_argument("--seed", type=int, default=0, help="scenario i is random_scenario(S + i)")
    p.add_argument(
        "--classes",
        default="paper",
        help=f"comma-separated map classes, of {', '.join(MAP_CLASSES)} (N scenarios each)",
    )
    p.add_argument(
        "--mover-spacing",
        type=float,
        default=MOVER_SPACING,
        metavar="M",
        help=f"[m] least distance between movers' crossings of the path (default {MOVER_SPACING}; "
        "0: movers may cross together, the grouped sets)",
    )
    p.add_argument("--out", type=Path, default=Path("out/fusion"), help="where files go")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--save-scenarios",
        type=Path,
        metavar="DIR",
        help="also write every scenario as a file `zennav simulate` replays",
    )
    p.add_argument(
        "--arms",
        default=",".join(a.value for a in DEFAULT_ARMS),
        help=f"comma-separated, of {', '.join(a.value for a in Arm)}",
    )
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    p.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="a stack config whose robot and planner sections the runs use (default: defaults)",
    )
    p.add_argument(
        "--figures",
        type=int,
        default=4,
        help="random scenarios drawn (plus every failure of the first arm, up to 8)",
    )
    p.set_defaults(func=run_cmd)


def run_cmd(args: argparse.Namespace) -> int:
    try:
        arms = tuple(Arm(a.strip()) for a in args.arms.split(",") if a.strip())
    except ValueError:
        raise CliError(
            f"--arms takes {', '.join(a.value for a in Arm)}; got {args.arms!r}"
        ) from None
    if not arms or args.scenarios < 0 or args.jobs < 1:
        raise CliError("--arms must name at least one arm; --scenarios >= 0; --jobs >= 1")
    if not args.mover_spacing >= 0.0:
        raise CliError(f"--mover-spacing must be >= 0 m; got {args.mover_spacing}")
    spacing: float = args.mover_spacing
    classes: list[MapClass] = []
    for c in (c.strip() for c in args.classes.split(",") if c.strip()):
        if c not in MAP_CLASSES:
            raise CliError(f"--classes takes {', '.join(MAP_CLASSES)}; got {c!r}")
        classes.append(c)
    if not classes:
        raise CliError("--classes must name at least one map class")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    paper = paper_scenario()
    seeds = [args.seed + i for i in range(args.scenarios)]
    settings = _settings(args.config)
    if args.save_scenarios is not None:
        for c in classes:
            for s in seeds:
                sc = random_scenario(s, c, spacing, _robot(settings))
                save_scenario(sc, args.save_scenarios / f"{sc.name}.yaml")
        save_scenario(paper, args.save_scenarios / "paper_fusion.yaml")
    drawn = set(seeds[: args.figures])
    names = tuple(a.value for a in arms)
    jobs: list[Job] = [
        Job(s, c, spacing, names, out if s in drawn else None, settings)
        for c in classes
        for s in seeds
    ]
    progress = Progress("experiment fusion", len(jobs))
    records: list[Record] = []
    paper_arms = (Arm.DWA_GOAL, Arm.FUSION)
    if args.jobs == 1:
        paper_runs = {a: _run_paper(a, settings) for a in paper_arms}
        for recs in map(_run_seed, jobs):
            records += recs
            progress.step(_note(recs))
    else:
        # The paper's scenario runs in the pool beside the random ones.
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            paper_futures = {a: pool.submit(_run_paper, a, settings) for a in paper_arms}
            for recs in pool.map(_run_seed, jobs, chunksize=1):
                records += recs
                progress.step(_note(recs))
            paper_runs = {a: f.result() for a, f in paper_futures.items()}
    progress.done()
    draw_runs(out / "paper_scenario.png", [panel(paper, a, r) for a, r in paper_runs.items()])
    print(
        "paper scenario: "
        + ", ".join(
            f"{a.value} {r.outcome.value} at {r.time_s:.1f} s" for a, r in paper_runs.items()
        ),
        file=sys.stderr,
    )

    by_class = {
        c: {a.value: [r for r in records if r.arm == a.value and r.map_class == c] for a in arms}
        for c in classes
    }
    summary: dict[str, dict[str, dict[str, float]]] = {
        c: {a: summarise(rs) for a, rs in arms_.items()} for c, arms_ in by_class.items()
    }
    write_csv(out / "runs.csv", records)
    text = markdown(summary, paper_runs, len(seeds), args.seed, spacing)
    (out / "summary.md").write_text(text)
    first = [r for r in records if r.arm == arms[0].value]
    _draw_failures(out, drawn, arms, first, settings, spacing)
    if args.json:
        doc = {
            "scenarios": len(seeds),
            "seed": args.seed,
            "mover_spacing": spacing,
            "classes": {
                c: {a: {k: _num(v) for k, v in s.items()} for a, s in per.items()}
                for c, per in summary.items()
            },
            "paper_scenario": {
                a.value: {"outcome": r.outcome.value, "time_s": round(r.time_s, 3)}
                for a, r in paper_runs.items()
            },
        }
        if len(classes) == 1:  # one class: its figures also under "planners", as before
            doc["planners"] = doc["classes"][classes[0]]
        json.dump(doc, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(text)
        print(f"wrote {out}/summary.md, runs.csv and figures")
    return 0


def _num(v: float) -> float | None:
    return None if v != v else round(v, 6)  # NaN (no run reached) -> null


def _note(recs: list[Record]) -> str:
    return recs[0].scenario + " " + " ".join(f"{r.arm}={r.outcome}" for r in recs)


def _settings(path: Path | None) -> StackSettings | None:
    """The runs' settings from a stack config file (one-line error for a bad one), else None."""
    if path is None:
        return None
    try:
        return default_settings(path)
    except (ConfigError, OSError) as exc:
        raise CliError(f"--config {path}: {exc}") from None


def _robot(settings: StackSettings | None) -> RobotParams:
    """The robot the runs drive: the --config's, else the defaults (as lockstep.run's)."""
    return (settings if settings is not None else default_settings()).robot


def _draw_failures(
    out: Path,
    drawn: set[int],
    arms: tuple[Arm, ...],
    first: list[Record],
    settings: StackSettings | None,
    spacing: float,
) -> None:
    """The first arm's failures (up to 8) not drawn already: run again, with trajectories."""
    failed = [r for r in first if r.outcome != Outcome.REACHED]
    for r in [r for r in failed[:8] if r.seed not in drawn or r.map_class != "paper"]:
        sc = random_scenario(r.seed, r.map_class, spacing, _robot(settings))  # type: ignore[arg-type]
        draw_runs(out / f"{sc.name}.png", [panel(sc, a, run(sc, a, settings)) for a in arms])


def write_csv(path: Path, records: list[Record]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "scenario",
                "map_class",
                "seed",
                "arm",
                "outcome",
                "time_s",
                "path_length_m",
                "min_clearance_m",
                "collisions",
                "hit",
                "replans",
                "min_clearance_static_m",
                "min_clearance_movers_m",
                "route_flips",
                "refused_commands",
            ]
        )
        for r in records:
            w.writerow(
                [
                    r.scenario,
                    r.map_class,
                    r.seed,
                    r.arm,
                    r.outcome,
                    f"{r.time_s:.2f}",
                    f"{r.path_length:.3f}",
                    f"{r.min_clearance:.4f}",
                    r.collisions,
                    r.hit or "",
                    r.replans,
                    f"{r.min_clearance_static:.4f}",
                    f"{r.min_clearance_movers:.4f}",
                    r.route_flips,
                    r.refused,
                ]
            )


def markdown(
    summary: dict[str, dict[str, dict[str, float]]],
    paper: dict[Arm, RunResult],
    n: int,
    seed: int,
    spacing: float,
) -> str:
    lines = [
        "Paper scenario: "
        + ", ".join(
            f"{a.value} **{r.outcome.value}** at {r.time_s:.1f} s" for a, r in paper.items()
        ),
        "",
        f"{n} random scenarios per map class from seed {seed}, movers' crossings at least "
        f"{spacing:g} m apart:",
        "",
        "| class | planner | success | collision | timeout | stuck | mean time to goal [s] "
        "| mean path [m] | mean min clearance [m] | walls, median [m] "
        "| movers, median (25-75%) [m] | route flips |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for arm, s in ((f"{c} | {a}", s) for c, per in summary.items() for a, s in per.items()):
        lines.append(
            f"| {arm} | {s['success_rate']:.1%} | {s['collision_rate']:.1%} "
            f"| {s['timeout_rate']:.1%} | {s['stuck_rate']:.1%} | {s['mean_time_s']:.1f} "
            f"| {s['mean_path_length']:.1f} | {s['mean_min_clearance']:.3f} "
            f"| {s['median_min_clearance_static']:.3f} "
            f"| {s['mover_approach_p50']:.2f} ({s['mover_approach_p25']:.2f}-"
            f"{s['mover_approach_p75']:.2f}) | {s['route_flips']:.0f} |"
        )
    return "\n".join(lines) + "\n"
