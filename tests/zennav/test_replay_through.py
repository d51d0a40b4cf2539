"""`zennav replay FILE --through local_planner|global_planner`: the node re-run on a recorded
drive (the lockstep runner's, recorded as `zennav simulate --record` records it) reports no
difference when unchanged, exit 0, and the difference a changed weight makes, exit 1. The
same drive as a live recorder receives it (its own wall clock, each key delayed on its own,
a recorder held off the CPU taking in a second at once) replays as exactly: the inputs go in
by their stamps. A recording that lacks what the node needs is refused, exit 3, in one line
that says what to record instead."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from common.messages import Header, ServiceStatus, Twist
from services.recorder.mcap_file import RecordingWriter
from sim.scenario import load_scenario
from zennav.cli import main
from zennav.lab import lockstep
from zennav.lab.simulate_cmd import recording_tap
from zennav.recording import Recorded, read_recording
from zennav.replay_cmd import CANNOT, DIFFERENT, EXIT_CODES, SAME_EXIT, compare, difference

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "zennav" / "scenarios" / "paper_fusion.yaml"
SIM_SECONDS = 12.0  # [s] of the paper's drive: the first plan, key points, movers, candidates
WALL0 = 1.766e9  # [s] Unix time: a live recorder logs its receipt on its wall clock
BURSTS = ((2.0, 0.9), (6.5, 1.2))  # [s] sim (start, length): the recorder off the CPU
STEP_KEYS = ("clock", "obstacles", "scan", "odom", "pose", "sim_outcome")


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first seconds of the paper scenario through the real nodes, recorded."""
    out = tmp_path_factory.mktemp("drive") / "drive.mcap"
    writer = RecordingWriter(out)
    tap = recording_tap(writer)
    lockstep.run(load_scenario(PAPER), lockstep.Arm.FUSION, tap=tap, max_time=SIM_SECONDS)
    writer.close()
    return out


def receipt_times(records: list[Recorded], seed: int = 5) -> list[float]:
    """[s] Unix: when a live recorder receives each message. Each key arrives in its own
    order (as Zenoh keeps a publisher's), late by its own jitter; in a burst the recorder
    takes in one key's queue after another, the node's commands first, world_sim's last."""
    rng = np.random.default_rng(seed)
    last: dict[str, float] = {}
    drain = {"cmd_vel": 0, "candidates": 1, "keypoint": 2, "path": 3, "goal_status": 4}
    out = []
    for r in records:
        stamp = r.publish_time / 1e9
        at = WALL0 + stamp + float(rng.uniform(0.0, 0.04))
        for start, length in BURSTS:
            if start <= stamp < start + length:
                at = WALL0 + start + length + drain.get(r.topic, 9) * 1e-3 + stamp * 1e-4
        at = max(at, last.get(r.key, -np.inf) + 1e-6)
        last[r.key] = at
        out.append(at)
    return out


@pytest.fixture(scope="module")
def live(drive: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The drive as a live recording: logged when a live recorder would receive each message,
    with the local planner's heartbeats beside it."""
    out = tmp_path_factory.mktemp("live") / "live.mcap"
    records = list(read_recording(drive))
    key = records[0].key.rsplit("/", 1)[0]
    with RecordingWriter(out) as w:
        for r, at in zip(records, receipt_times(records), strict=True):
            w.write(r.topic, r.key, r.msg, at)
        for i in range(int(SIM_SECONDS)):
            beat = ServiceStatus(Header(float(i), i + 1), "local_planner", 7, "h", "ready", i, 0)
            w.write("status/local_planner", f"{key}/status/local_planner", beat, WALL0 + i)
    return out


def through(capsys: pytest.CaptureFixture[str], code: int, *args: str) -> dict[str, object]:
    assert main(["replay", *args, "--json"]) == code
    doc = json.loads(capsys.readouterr().out)
    assert isinstance(doc, dict)
    return doc


def test_the_unchanged_local_planner_reproduces_its_recorded_outputs(
    drive: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = through(capsys, SAME_EXIT, str(drive), "--through", "local_planner")
    keys = doc["keys"]
    assert isinstance(keys, dict)
    assert keys["cmd_vel"]["recorded"] > 100  # 10 Hz for 12 s
    assert keys["cmd_vel"]["recorded"] == keys["cmd_vel"]["rerun"]
    assert keys["candidates"]["recorded"] > 10
    for key, d in keys.items():
        assert (d["differing"], d["max_diff"], d["first_divergence_s"]) == (0, 0.0, None), key
    assert (doc["same"], doc["live"], doc["why"]) == (True, False, None)


def test_a_live_recording_out_of_receipt_order_replays_exactly_by_its_stamps(
    live: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    records = list(read_recording(live))
    clock_logged = {r.publish_time: r.log_time for r in records if r.topic == "clock"}
    early = [
        r for r in records if r.topic == "cmd_vel" and r.log_time < clock_logged[r.publish_time]
    ]
    assert early, "some command is logged before the clock it was made at, as in a burst"
    doc = through(capsys, SAME_EXIT, str(live), "--through", "local_planner")
    assert (doc["same"], doc["live"], doc["why"]) == (True, True, None)
    cmd = doc["keys"]["cmd_vel"]  # type: ignore[index]
    assert cmd["recorded"] == cmd["rerun"] > 100
    assert doc == through(capsys, SAME_EXIT, str(live), "--through", "local_planner")


def test_a_changed_weight_differs_from_where_it_starts_and_exits_1(
    live: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    weight = "local_planner.dwa.heading_weight=0.5"
    args = ["replay", str(live), "--through", "local_planner", "--set", weight, "--json"]
    assert main(args) == DIFFERENT
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["same"] is False
    cmd = doc["keys"]["cmd_vel"]
    assert cmd["differing"] > 0
    assert isinstance(cmd["max_diff"], float)
    assert 0.0 < cmd["max_diff"] < 10.0
    assert 0.0 <= cmd["first_divergence_s"] < SIM_SECONDS
    # it ran live: one line says its differences may be races, and what to record instead
    assert doc["why"] is not None
    assert err == f"zennav replay: {doc['why']}\n"
    assert "zennav simulate SCENARIO.yaml --record FILE.mcap" in err


def test_the_unchanged_global_planner_reproduces_its_paths(
    drive: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = through(capsys, SAME_EXIT, str(drive), "--through", "global_planner")
    keys = doc["keys"]
    assert isinstance(keys, dict)
    assert keys["path"]["recorded"] >= 1
    assert doc["same"] is True, keys
    changed = through(
        capsys,
        DIFFERENT,
        str(drive),
        "--through",
        "global_planner",
        "--set",
        "global_planner.algorithm=astar",
    )
    assert changed["same"] is False


@pytest.mark.parametrize(
    ("keys", "says"),
    [
        ("clock,pose,scan,map,cmd_vel,candidates", "holds no keypoint"),
        ("pose,scan,map,keypoint,cmd_vel", "holds no clock: its stack ran on time_base: wall"),
        ("clock,pose,scan,map,keypoint", "holds none of local_planner's outputs"),
    ],
)
def test_a_recording_without_what_the_node_needs_is_one_line_and_exit_3(
    drive: Path, capsys: pytest.CaptureFixture[str], keys: str, says: str
) -> None:
    code = main(["replay", str(drive), "--through", "local_planner", "--keys", keys])
    assert code == CANNOT
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1
    assert "cannot replay through local_planner" in lines[0]
    assert says in lines[0]
    assert "zennav record without --keys" in lines[0] or "zennav simulate" in lines[0]


def test_the_exit_codes_are_in_the_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["replay", "--help"])
    assert EXIT_CODES in " ".join(capsys.readouterr().out.split())


def test_a_bad_set_is_one_line_and_exit_2(drive: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["replay", str(drive), "--through", "local_planner", "--set", "dwa.bogus=1"])
    assert code == 2
    assert "expected local_planner.KEY=VALUE" in capsys.readouterr().err
    code = main(
        ["replay", str(drive), "--through", "local_planner", "--set", "local_planner.bogus=1"]
    )
    assert code == 2
    assert "unknown key 'bogus'" in capsys.readouterr().err


def test_differences_pair_messages_by_stamp_and_count_what_is_missing() -> None:
    a = [Twist(Header(1.0, 1), 0.5, 0.1), Twist(Header(2.0, 2), 0.5, 0.2)]
    b = [Twist(Header(1.0, 9), 0.5, 0.1), Twist(Header(2.0, 2), 0.25, 0.2)]
    assert difference(a[0], b[0]) == 0.0  # the header is not compared
    d = compare(a, b)
    assert (d.recorded, d.rerun, d.differing, d.max_diff, d.first_divergence) == (
        2,
        2,
        1,
        0.25,
        2.0,
    )
    short = compare(a, b[:1])  # the re-run lacks the cycle at 2.0 s
    assert (short.differing, short.max_diff, short.first_divergence) == (1, 0.0, 2.0)
    extra = [b[0], Twist(Header(1.5, 3), 0.5, 0.1), b[1]]  # one cycle more shifts nothing
    shifted = compare(a, extra)
    assert (shifted.differing, shifted.max_diff, shifted.first_divergence) == (2, 0.25, 1.5)
