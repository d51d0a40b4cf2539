"""world_sim's checkpoint: the world's running state and the run's, in a small JSON file that
is replaced whole (write, then rename), so a process killed mid-write leaves the last one.

It names the scenario it belongs to (its file's SHA-256 and the robot profile): a checkpoint
of another scenario or robot is refused, never resumed into the wrong world.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.kinematics import RobotParams, RobotState
from common.messages import SimState
from sim.world import WorldSnapshot

FORMAT = 1  # [-] the file's layout


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed: unreadable, of another layout or another world."""


@dataclass(frozen=True)
class Checkpoint:
    """The world and the run at one step."""

    world: WorldSnapshot
    state: SimState  # the run's
    hit: str  # what the robot hit ("" unless collision)
    goal: tuple[float, float]  # [m] ENU
    d0: float  # [m] the start-goal distance progress is measured over


def fingerprint(scenario_file: Path, robot: RobotParams, placed: str = "") -> str:
    """What a checkpoint must match to be resumed: the scenario file's bytes, the robot, and
    ``placed``: where the section puts it (a fleet's robot has its own start and goal)."""
    h = hashlib.sha256(scenario_file.read_bytes())
    h.update(repr(robot).encode())
    h.update(placed.encode())
    return h.hexdigest()


def save(path: Path, cp: Checkpoint, world_of: str) -> None:
    """Write ``cp`` to ``path`` atomically (a temporary file beside it, then renamed)."""
    w = cp.world
    doc = {
        "format": FORMAT,
        "world_of": world_of,
        "steps": w.steps,
        "time": w.time,
        "robot": dataclasses.astuple(w.state),
        "hit": w.hit,
        "lag": [list(c) for c in w.lag],
        "lag_before": list(w.lag_before),
        "state": cp.state.value,
        "run_hit": cp.hit,
        "goal": list(cp.goal),
        "d0": cp.d0,
    }
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(doc))
    os.replace(tmp, path)


def load(path: Path, world_of: str) -> Checkpoint | None:
    """The checkpoint in ``path``; None when there is none; CheckpointError (naming the file)
    when it cannot be resumed."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise CheckpointError(f"{path}: {exc.strerror or exc}") from None
    try:
        doc: dict[str, Any] = json.loads(text)
        if doc.get("format") != FORMAT:
            raise CheckpointError(f"{path}: layout {doc.get('format')!r}, ours {FORMAT}")
        if doc.get("world_of") != world_of:
            raise CheckpointError(
                f"{path}: a checkpoint of another scenario or robot (remove it to start over)"
            )
        numbers = [doc["time"], doc["d0"], *doc["robot"], *doc["goal"], *doc["lag_before"]]
        numbers += [x for c in doc["lag"] for x in c]
        if not all(isinstance(x, int | float) and math.isfinite(x) for x in numbers):
            raise CheckpointError(f"{path}: a number that is not finite")
        hit = doc["hit"]
        world = WorldSnapshot(
            int(doc["steps"]),
            float(doc["time"]),
            RobotState(*(float(x) for x in doc["robot"])),
            None if hit is None else str(hit),
            tuple((float(t), float(v), float(w)) for t, v, w in doc["lag"]),
            tuple(float(x) for x in doc["lag_before"]),  # type: ignore[arg-type]
        )
        gx, gy = (float(x) for x in doc["goal"])
        return Checkpoint(world, SimState(doc["state"]), str(doc["run_hit"]), (gx, gy), doc["d0"])
    except CheckpointError:
        raise
    except (ValueError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{path}: not a world_sim checkpoint ({exc})") from None


def remove(path: Path) -> None:
    """The run ended cleanly: nothing to resume."""
    path.unlink(missing_ok=True)
