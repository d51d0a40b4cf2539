"""zennav.registry: every service's spec, the stack's graph over them, the lockstep order."""

from __future__ import annotations

import importlib
from pathlib import Path

from common.graph import edges, unproduced
from common.kinematics import RobotParams
from common.stack import StackConfig
from common.topics import REGISTRY
from zennav.goal_client import Deadline
from zennav.registry import (
    BY_NAME,
    EVERY_SERVICE,
    EXTERNAL,
    LATE,
    RECORDER,
    RERUN_SINK,
    SERVICE_CONFIGS,
    SPECS,
    deadline,
    lockstep_order,
    markdown,
    producers,
)

SERVICES = Path(__file__).resolve().parents[2] / "services"
FUSION = ["world_sim", "map_server", "keypoint_manager", "global_planner", "local_planner"]


def test_every_service_package_has_its_spec_and_the_registry_lists_each_once() -> None:
    packages = sorted(p.name for p in SERVICES.iterdir() if (p / "__main__.py").is_file())
    assert sorted(BY_NAME) == packages
    assert len(SPECS) == len(BY_NAME)
    for name in packages:
        spec = importlib.import_module(f"services.{name}.spec").SPEC
        assert BY_NAME[name] is spec
        assert spec.name == name
        main = (SERVICES / name / "__main__.py").read_text()
        assert f"from services.{name}.spec import SPEC" in main
    assert {s.name: s.config for s in SPECS} == SERVICE_CONFIGS


def test_every_consumed_topic_has_a_producer_or_comes_from_the_operator() -> None:
    missing = unproduced(SPECS)
    assert set(missing) == {*EXTERNAL, *EVERY_SERVICE}
    assert missing["status"] == ["recorder"]  # what only an observer records


def test_observers_consume_only_and_nothing_consumes_what_only_an_observer_sees() -> None:
    observers = [s for s in SPECS if s.role == "observer"]
    assert {s.name for s in observers} == {"recorder", "rerun_sink"}
    assert all(s.outputs == () for s in observers)
    assert RECORDER.inputs == tuple(t.name for t in REGISTRY)
    robot = [s for s in SPECS if s.role == "robot"]
    assert all(s.outputs for s in robot)  # a robot service feeds the loop


def test_the_lockstep_order_is_derived_from_the_graph() -> None:
    assert lockstep_order(FUSION) == [
        "map_server",
        "keypoint_manager",
        "global_planner",
        "keypoint_manager",
        "local_planner",
        "world_sim",
    ]
    assert lockstep_order(FUSION[::-1]) == lockstep_order(FUSION)  # the listing does not matter
    assert lockstep_order(["world_sim", "map_server", "local_planner"]) == [
        "map_server",
        "local_planner",
        "world_sim",
    ]


def test_every_late_edge_is_an_edge_of_the_stack() -> None:
    all_edges = edges(SPECS)
    for late in LATE:
        assert late.why
        assert any(late.covers(e) for e in all_edges), late


def test_the_overrides_zennav_up_passes_are_flags_of_the_service() -> None:
    assert RERUN_SINK.argv({"sink": "rrd", "rrd": "x.rrd"}) == ["--sink", "rrd", "--rrd", "x.rrd"]
    assert RECORDER.argv({"out": "r.mcap"}) == ["--out", "r.mcap"]
    assert RERUN_SINK.choices("sink") == ("rrd", "serve", "spawn")


def test_the_docs_table_has_every_service_and_the_order() -> None:
    text = markdown()
    for s in SPECS:
        assert text.count(f"| {s.name} | {s.role} |") == 1
    for late in LATE:
        assert late.why in text
    assert "map_server -> keypoint_manager -> global_planner -> keypoint_manager" in text


def test_a_service_waits_for_the_producers_of_what_it_consumes_only() -> None:
    stack = (
        "map_server",
        "global_planner",
        "keypoint_manager",
        "local_planner",
        "world_sim",
        "recorder",
        "rerun_sink",
    )
    assert producers("map_server", stack) == ("world_sim",)  # the scan and pose it senses with
    assert producers("world_sim", stack) == ("keypoint_manager", "local_planner")
    assert producers("local_planner", stack) == (
        "map_server",
        "global_planner",
        "keypoint_manager",
        "world_sim",
    )
    for name in stack:  # an observer produces nothing: nobody waits for it
        assert not {"recorder", "rerun_sink"} & set(producers(name, stack))
    # with a bridge instead of a sim, the bridge gives the pose
    assert producers("map_server", ("map_server", "mavlink_bridge")) == ("mavlink_bridge",)


def test_an_observers_heartbeat_deadline_is_its_own() -> None:
    cfg = StackConfig(("world_sim",), "sim", RobotParams(), hang_after=4.0, stuck_after=12.0)
    assert deadline(cfg, "local_planner") == Deadline(4.0, 12.0)
    late = cfg.observer_hang_after
    assert deadline(cfg, "recorder") == deadline(cfg, "rerun_sink") == Deadline(late, late)
    assert late > cfg.stuck_after > cfg.hang_after
