"""`zennav simulate --config STACK.yaml`: the run takes the config's robot profile (here a car's)
and planner sections; without it, every default."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from zennav.cli import main

REPO = Path(__file__).resolve().parents[3]
PAPER = REPO / "zennav" / "scenarios" / "paper_fusion.yaml"


def simulate(capsys: pytest.CaptureFixture[str], *extra: str) -> dict[str, object]:
    assert main(["simulate", str(PAPER), "--json", *extra]) == 0
    doc: dict[str, object] = json.loads(capsys.readouterr().out)
    return doc


def test_simulate_takes_the_configs_robot_profile(capsys: pytest.CaptureFixture[str]) -> None:
    default = simulate(capsys)
    same = simulate(capsys, "--config", str(REPO / "configs" / "stack.yaml"))
    car = simulate(capsys, "--config", str(REPO / "configs" / "rover-emulator.yaml"))
    assert default == same  # configs/stack.yaml overrides nothing
    assert car["outcome"] == "reached"
    assert car["collisions"] == 0
    assert car["path_length"] != default["path_length"]  # a car drives another path


def test_a_bad_config_is_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: {kinematics: tank}\n")
    assert main(["simulate", str(PAPER), "--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert f"{bad}.robot.kinematics: expected one of" in err[0]


def test_a_recorded_run_is_the_same_run_and_replays_through_exactly(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "run.mcap"
    recorded = simulate(capsys, "--record", str(out))
    assert recorded == simulate(capsys)  # recording changes nothing of the run
    assert main(["replay", str(out), "--through", "local_planner", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["same"] is True
    assert doc["keys"]["cmd_vel"]["recorded"] > 300  # the whole drive, at 10 Hz
