"""`zennav simulate SCENARIO.yaml`: one scenario, one planner, in process."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from sim.scenario import load_scenario
from zennav.lab.lockstep import Arm, default_settings, run


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="run one scenario file",
        description="Run one scenario (see sim/scenario.py for the format).",
    )
    p.add_argument("scenario", metavar="SCENARIO.yaml", type=Path)
    p.add_argument("--planner", choices=[a.value for a in Arm], default=Arm.FUSION.value)
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of the scanner's noise (only matters with scanner.noise_std > 0)",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="a stack config whose robot profile and planners' sections to use "
        "(default: every default)",
    )
    p.add_argument("--json", action="store_true")
    p.add_argument("--png", metavar="OUT.png", type=Path, help="draw the run like Figure 6")
    p.set_defaults(func=run_cmd)


def run_cmd(args: argparse.Namespace) -> int:
    sc = load_scenario(args.scenario)
    if args.seed is not None:
        spec = dataclasses.replace(
            sc.spec, scanner=dataclasses.replace(sc.spec.scanner, seed=args.seed)
        )
        sc = dataclasses.replace(sc, spec=spec)
    arm = Arm(args.planner)
    r = run(sc, arm, default_settings(args.config))
    if args.png is not None:
        from zennav.figure import draw_runs
        from zennav.lab.experiments.fusion import panel

        draw_runs(args.png, [panel(sc, arm, r)])
    doc = {
        "outcome": r.outcome.value,
        "time_s": round(r.time_s, 3),
        "path_length": round(r.path_length, 4),
        "min_clearance": round(r.min_clearance, 4),
        "collisions": r.collisions,
    }
    if args.json:
        json.dump(doc, sys.stdout)
        sys.stdout.write("\n")
    else:
        hit = f" ({r.hit})" if r.hit else ""
        print(
            f"{sc.name}: {arm.value} {r.outcome.value}{hit} at {r.time_s:.1f} s, "
            f"path {r.path_length:.2f} m, min clearance {r.min_clearance:.3f} m, "
            f"{r.replans} replans"
        )
    return 0
