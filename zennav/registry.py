"""Every service zennav knows, as data: each service package's own spec
(``services/<name>/spec.py``, a common.node.ServiceSpec), and the stack's graph over them
(common/graph.py). `zennav up`, `zennav defaults`, the lockstep runner and the compose checks
read this; nothing else lists the services.

The graph's late edges are stated here, once: they break the robot's loop into the one order
the lockstep runner ticks (world_sim steps last, after every other node's tick).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from common.graph import Late, tick_order
from common.node import ServiceSpec
from common.stack import StackConfig
from services.global_planner.spec import SPEC as GLOBAL_PLANNER
from services.keypoint_manager.spec import SPEC as KEYPOINT_MANAGER
from services.local_planner.spec import SPEC as LOCAL_PLANNER
from services.map_server.spec import SPEC as MAP_SERVER
from services.mavlink_bridge.spec import SPEC as MAVLINK_BRIDGE
from services.recorder.spec import SPEC as RECORDER
from services.rerun_sink.spec import SPEC as RERUN_SINK
from services.world_sim.spec import SPEC as WORLD_SIM
from zennav.goal_client import Deadline

__all__ = [
    "BY_NAME",
    "EVERY_SERVICE",
    "EXTERNAL",
    "GLOBAL_PLANNER",
    "KEYPOINT_MANAGER",
    "LATE",
    "LOCAL_PLANNER",
    "MAP_SERVER",
    "MAVLINK_BRIDGE",
    "RECORDER",
    "RERUN_SINK",
    "SERVICE_CONFIGS",
    "SPECS",
    "WORLD_SIM",
    "deadline",
    "lockstep_order",
    "markdown",
    "of_the_robot",
    "producers",
]

SPECS: tuple[ServiceSpec[Any], ...] = (
    MAP_SERVER,
    GLOBAL_PLANNER,
    KEYPOINT_MANAGER,
    LOCAL_PLANNER,
    WORLD_SIM,
    MAVLINK_BRIDGE,
    RECORDER,
    RERUN_SINK,
)
"""Every service: ``python -m services.<name>`` runs it with its section of a stack config."""

BY_NAME: dict[str, ServiceSpec[Any]] = {s.name: s for s in SPECS}

SERVICE_CONFIGS: dict[str, type[Any]] = {s.name: s.config for s in SPECS}
"""Section name -> its config class (what `zennav defaults` documents)."""

EXTERNAL = ("goal",)
"""Topics no service produces: the operator sends them (`zennav up`, `zennav goal`)."""

EVERY_SERVICE = ("status",)
"""Topics every service publishes (common.node.Heartbeat), so no spec lists them."""

LATE: tuple[Late, ...] = (
    Late("world_sim", "*", "*", "next",
         "the world steps after every other node: its sensing is the next cycle's"),
    Late("local_planner", "replan", "global_planner", "next",
         "a stuck local planner's replan request is planned in the next cycle"),
    Late("global_planner", "path", "keypoint_manager", "again",
         "keypoint_manager adopts a new path before the local planner commands"),
    Late("global_planner", "plan_result", "keypoint_manager", "again",
         "keypoint_manager hears a failed plan in the cycle it was made"),
)  # fmt: skip


def producers(name: str, services: Sequence[str]) -> tuple[str, ...]:
    """The services of ``services`` whose outputs ``name`` consumes: what it waits for on the
    bus (its readiness is per dependency; an observer produces nothing, so it gates no one)."""
    wants = set(BY_NAME[name].inputs)
    return tuple(
        s for s in services if s != name and s in BY_NAME and wants & set(BY_NAME[s].outputs)
    )


def of_the_robot(name: str) -> bool:
    """Whether ``name`` is part of the robot's loop (it gates the goal), not an observer; a
    service zennav does not know (a remote one of ``endpoints``) counts as the robot's."""
    spec = BY_NAME.get(name)
    return spec is None or spec.role == "robot"


def deadline(cfg: StackConfig, name: str) -> Deadline:
    """How late ``name``'s heartbeat may be before it is hung: an observer's is longer (it
    runs on idle CPU only)."""
    spec = BY_NAME.get(name)
    if spec is not None and spec.role == "observer":
        return Deadline(cfg.observer_hang_after, cfg.observer_hang_after)
    return Deadline(cfg.hang_after, cfg.stuck_after)


def lockstep_order(names: Sequence[str]) -> list[str]:
    """The lockstep tick order of these services (world_sim last: it steps the world)."""
    return tick_order([BY_NAME[n] for n in names], LATE)


def markdown() -> str:
    """The stack's graph for the docs: each service with its role and topics, and the late
    edges that give the lockstep order."""
    lines = ["| service | role | consumes | publishes |", "|---|---|---|---|"]
    for s in SPECS:
        consumes, publishes = ", ".join(s.inputs) or "-", ", ".join(s.outputs) or "-"
        lines.append(f"| {s.name} | {s.role} | {consumes} | {publishes} |")
    lines += ["", "| from | topic | to | read | why |", "|---|---|---|---|---|"]
    lines += [
        f"| {lt.producer} | {lt.topic} | {lt.consumer} | {lt.when} | {lt.why} |" for lt in LATE
    ]
    order = lockstep_order(
        ["world_sim", "map_server", "keypoint_manager", "global_planner", "local_planner"]
    )
    lines += ["", f"The lockstep order: {' -> '.join(order)}.", ""]
    return "\n".join(lines)
