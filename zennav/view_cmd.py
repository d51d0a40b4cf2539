"""`zennav view FILE.mcap [--rrd OUT] [--spawn]`: a recording as the live sink's Rerun view.

The same shapes (services/rerun_sink/scene.py) through the same logging code (rr_log.py) as
the live rerun_sink, fed from the recording in log_time order (zennav/recording.py: one file
or a split set), each message at its own stamp and "received" at its log time. Nothing is
throttled: a file has no viewer to protect. By default the .rrd goes beside the recording
(``FILE.rrd``); ``--spawn`` opens a viewer instead (where a display exists).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from common.kinematics import RobotParams
from common.stack import load_stack
from services.rerun_sink.scene import Scene
from zennav.errors import CliError
from zennav.recording import RecordingError, check_magic, read_recording, split_set


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "view",
        help="a recording as the live Rerun view (.rrd or a spawned viewer)",
        description="Turn an MCAP recording into the rerun_sink's view, through the same code.",
    )
    p.add_argument("file", type=Path, metavar="FILE.mcap", help="a recording, or a split set")
    p.add_argument("--rrd", type=Path, default=None, help="the .rrd to write (default FILE.rrd)")
    p.add_argument("--spawn", action="store_true", help="open a viewer instead of a file")
    p.add_argument(
        "--config", type=Path, default=None, help="stack YAML for the robot's radius (default)"
    )
    p.set_defaults(func=run_cmd)


def view(path: Path, rrd: Path | None, robot: RobotParams, spawn: bool = False) -> tuple[str, int]:
    """Log the recording at ``path``; (where it went, messages logged). CliError if the
    recording or rerun-sdk is missing."""
    try:
        from services.rerun_sink import rr_log
    except ImportError:
        raise CliError("zennav view needs rerun-sdk (pip install 'zennav[viz]')") from None
    try:  # every file must be a recording before anything is written
        for f in split_set(path):
            check_magic(f)
    except RecordingError as exc:
        raise CliError(str(exc)) from None
    scene = Scene(robot.radius)
    rec = rr_log.new_stream()
    out = rrd if rrd is not None else path.with_suffix(".rrd")
    where = rr_log.connect(rec, "spawn" if spawn else "rrd", out, 9876, "75%")
    n = 0
    failed: RecordingError | None = None
    try:
        for r in read_recording(path):
            frame = scene.frame(r.topic.split("/")[0], r.msg, r.log_time / 1e9)
            if frame is not None:
                rr_log.log_frame(rec, frame)
                n += 1
    except RecordingError as exc:
        failed = exc
    finally:
        rec.flush()
        rec.disconnect()
    if failed is not None:
        if not spawn:
            out.unlink(missing_ok=True)  # no stub .rrd of a view that failed
        raise CliError(str(failed)) from None
    return where, n


def run_cmd(args: argparse.Namespace) -> int:
    robot = load_stack(args.config).config.robot if args.config is not None else RobotParams()
    where, n = view(args.file, args.rrd, robot, args.spawn)
    print(f"zennav view: {n} messages from {args.file} -> {where}", file=sys.stderr)
    print(where)
    return 0
