"""`experiment fusion` draws its random scenarios for the robot of the stack config in use."""

from __future__ import annotations

from pathlib import Path

import pytest

from common.kinematics import RobotParams
from zennav.lab import fusion_scenarios
from zennav.lab.experiments import fusion
from zennav.lab.fusion_scenarios import random_scenario
from zennav.lab.lockstep import default_settings


def test_an_indoor_scenario_is_drawn_for_the_robots_disc() -> None:
    default = random_scenario(3, "rooms")
    assert random_scenario(3, "rooms", robot=RobotParams()).spec == default.spec
    assert default.spec.route_length == 52.373
    wide = random_scenario(3, "rooms", robot=RobotParams(radius=0.45))
    assert wide.spec.route_length == 53.074  # the wider disc keeps further from the walls


def wide_config(tmp_path: Path) -> Path:
    cfg = tmp_path / "wide.yaml"
    cfg.write_text(
        "services: [global_planner]\ntime_base: sim\nrobot: {radius: 0.45}\nglobal_planner: {}\n"
    )
    return cfg


def test_the_runs_scenarios_take_the_configs_robot(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = default_settings(wide_config(tmp_path))
    assert settings.robot.radius == 0.45
    drawn: list[RobotParams | None] = []
    real = fusion_scenarios.random_scenario

    def spy(
        seed: int, map_class: fusion_scenarios.MapClass, spacing: float, robot: RobotParams
    ) -> fusion_scenarios.Scenario:
        drawn.append(robot)
        return real(seed, map_class, spacing, robot)

    monkeypatch.setattr(fusion, "random_scenario", spy)
    assert fusion._run_seed(fusion.Job(3, "paper", 4.0, (), None, settings)) == []
    assert fusion._run_seed(fusion.Job(3, "paper", 4.0, (), None, None)) == []
    assert drawn == [settings.robot, RobotParams()]
