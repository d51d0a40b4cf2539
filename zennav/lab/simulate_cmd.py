"""`zennav simulate SCENARIO.yaml`: one scenario, one planner, in process.

``--record FILE.mcap`` writes every message of the run as the recorder writes a live one
(services/recorder/mcap_file.py), its log time the sim time: a recording that `zennav replay
FILE --through NODE` re-runs exactly, the node's cycles in a fixed order with its inputs."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from common.bus import MemoryBus
from common.messages import Message
from common.topics import REGISTRY, Key, Topics
from services.recorder.mcap_file import RecordingWriter
from sim.scenario import load_scenario
from zennav.errors import CliError
from zennav.lab.lockstep import Arm, default_settings, run

ORDER = 1e-7  # [s] log time between two messages of one step: their order of delivery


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
    p.add_argument(
        "--record",
        metavar="FILE.mcap",
        type=Path,
        help="record every message of the run (for zennav replay FILE --through NODE)",
    )
    p.set_defaults(func=run_cmd)


def recording_tap(
    writer: RecordingWriter,
) -> Callable[[MemoryBus, Topics, Callable[[], float]], None]:
    """A lockstep tap that writes every key into ``writer``, logged at the sim time and, within
    a step, in the order of delivery."""

    def tap(bus: MemoryBus, topics: Topics, now: Callable[[], float]) -> None:
        last, n = -math.inf, 0  # the sim time of the last message, and how many came before

        def log_time() -> float:
            nonlocal last, n
            t = now()
            n = n + 1 if t == last else 0
            last = t
            return t + n * ORDER

        for spec in REGISTRY:
            # Key is invariant in its type: the status wildcard's Key[ServiceStatus] is taken
            # as the registry's Key[Message] the tap subscribes every topic with
            key: Key[Message] = (
                Key(topics.status_all, spec.type)
                if spec.name == "status"
                else topics.key(spec.name)
            )

            def on_msg(msg: Message, name: str = spec.name, key: str = key) -> None:
                writer.write(name, key, msg, log_time())

            bus.subscribe(key, spec.type, on_msg)

    return tap


def run_cmd(args: argparse.Namespace) -> int:
    if args.seed is not None and args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    sc = load_scenario(args.scenario)
    if args.seed is not None:
        spec = dataclasses.replace(
            sc.spec, scanner=dataclasses.replace(sc.spec.scanner, seed=args.seed)
        )
        sc = dataclasses.replace(sc, spec=spec)
    arm = Arm(args.planner)
    writer = RecordingWriter(args.record) if args.record is not None else None
    try:
        tap = recording_tap(writer) if writer is not None else None
        r = run(sc, arm, default_settings(args.config), tap=tap)
    finally:
        if writer is not None:
            writer.close()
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
