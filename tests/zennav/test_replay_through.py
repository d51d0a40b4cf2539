"""`zennav replay FILE --through local_planner|global_planner`: the node re-run on a recorded
drive (the lockstep runner's, recorded as the recorder writes files) reports no difference
when unchanged, and the difference a changed weight makes."""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable
from pathlib import Path

import pytest

from common.bus import MemoryBus
from common.messages import Message
from common.topics import REGISTRY, Topics
from services.recorder.mcap_file import RecordingWriter
from sim.scenario import load_scenario
from zennav.cli import main
from zennav.lab import lockstep
from zennav.replay_cmd import compare, difference

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "zennav" / "scenarios" / "paper_fusion.yaml"
SIM_SECONDS = 12.0  # [s] of the paper's drive: the first plan, key points, movers, candidates


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first seconds of the paper scenario through the real nodes, recorded."""
    out = tmp_path_factory.mktemp("drive") / "drive.mcap"
    writer = RecordingWriter(out)
    order = itertools.count()

    def tap(bus: MemoryBus, topics: Topics, now: Callable[[], float]) -> None:
        for spec in REGISTRY:
            key = topics.status_all if spec.name == "status" else topics.key(spec.name)

            def on_msg(msg: Message, name: str = spec.name, key: str = key) -> None:
                # log time: the sim time, then the order of delivery within a step
                writer.write(name, key, msg, now() + next(order) * 1e-7)

            bus.subscribe(key, spec.type, on_msg)

    lockstep.run(load_scenario(PAPER), lockstep.Arm.FUSION, tap=tap, max_time=SIM_SECONDS)
    writer.close()
    return out


def through(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, object]:
    assert main(["replay", *args, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert isinstance(doc, dict)
    return doc


def test_the_unchanged_local_planner_reproduces_its_recorded_outputs(
    drive: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = through(capsys, str(drive), "--through", "local_planner")
    keys = doc["keys"]
    assert isinstance(keys, dict)
    assert keys["cmd_vel"]["recorded"] > 100  # 10 Hz for 12 s
    assert keys["cmd_vel"]["recorded"] == keys["cmd_vel"]["rerun"]
    assert keys["candidates"]["recorded"] > 10
    for key, d in keys.items():
        assert d["max_diff"] == 0.0, (key, d)
        assert d["first_divergence_s"] is None, (key, d)
    assert doc["same"] is True


def test_a_changed_weight_shows_as_a_difference_from_where_it_starts(
    drive: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = through(
        capsys,
        str(drive),
        "--through",
        "local_planner",
        "--set",
        "local_planner.dwa.heading_weight=0.5",
    )
    assert doc["same"] is False
    cmd = doc["keys"]["cmd_vel"]  # type: ignore[index]
    assert cmd["max_diff"] != 0.0
    assert 0.0 <= cmd["first_divergence_s"] < SIM_SECONDS


def test_the_unchanged_global_planner_reproduces_its_paths(
    drive: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = through(capsys, str(drive), "--through", "global_planner")
    keys = doc["keys"]
    assert isinstance(keys, dict)
    assert keys["path"]["recorded"] >= 1
    assert doc["same"] is True, keys
    changed = through(
        capsys, str(drive), "--through", "global_planner", "--set", "global_planner.algorithm=astar"
    )
    assert changed["same"] is False


def test_a_bad_set_is_one_line_and_exit_2(drive: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["replay", str(drive), "--through", "local_planner", "--set", "dwa.bogus=1"])
    assert code == 2
    assert "expected local_planner.KEY=VALUE" in capsys.readouterr().err
    code = main(
        ["replay", str(drive), "--through", "local_planner", "--set", "local_planner.bogus=1"]
    )
    assert code == 2
    assert "unknown key 'bogus'" in capsys.readouterr().err


def test_differences_pair_messages_in_order_and_count_what_is_missing() -> None:
    from common.messages import Header, Twist

    a = [Twist(Header(1.0, 1), 0.5, 0.1), Twist(Header(2.0, 2), 0.5, 0.2)]
    b = [Twist(Header(1.0, 9), 0.5, 0.1), Twist(Header(2.0, 2), 0.25, 0.2)]
    assert difference(a[0], b[0]) == 0.0  # the header is not compared
    d = compare(a, b)
    assert (d.recorded, d.rerun, d.max_diff, d.first_divergence) == (2, 2, 0.25, 2.0)
    short = compare(a, b[:1])
    assert short.max_diff == float("inf")
    assert short.first_divergence == 2.0
