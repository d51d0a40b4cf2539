"""The rover configs load and validate as `zennav up` does before it starts anything, and say
what they are for: configs/rover-emulator.yaml (the emulator as the config's vehicle; its
runs are tests/integration/test_rover_emulator_stack.py), configs/sitl.yaml and
configs/sitl-skid.yaml (an ArduPilot Rover SITL on tcp:127.0.0.1:5760, GUIDED, armed)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from common.stack import load_stack
from services.mavlink_bridge.config import MavlinkBridgeConfig
from services.world_sim.config import WorldSimConfig
from sim.rover_emulator import config_of, parser
from zennav.up_cmd import validate

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"


@pytest.mark.parametrize(
    ("name", "kinematics", "connection", "vehicle"),
    [
        ("rover-emulator.yaml", "car", "tcp:127.0.0.1:5770", "sim.rover_emulator"),
        ("sitl.yaml", "car", "tcp:127.0.0.1:5760", None),
        ("sitl-skid.yaml", "unicycle", "tcp:127.0.0.1:5760", None),
    ],
)
def test_a_rover_config_validates(
    name: str, kinematics: str, connection: str, vehicle: str | None
) -> None:
    plan = validate(load_stack(CONFIGS / name))
    cfg = plan.loaded.config
    assert cfg.time_base == "wall"
    assert cfg.robot.kinematics == kinematics
    assert (cfg.vehicle.module if cfg.vehicle is not None else None) == vehicle
    bridge = plan.sections["mavlink_bridge"]
    assert isinstance(bridge, MavlinkBridgeConfig)
    assert (bridge.connection, bridge.set_guided, bridge.arm) == (connection, True, True)
    sim = plan.sections["world_sim"]
    assert isinstance(sim, WorldSimConfig)
    assert sim.sensors_only
    assert plan.scenario is not None
    assert plan.scenario.name == "paper_fusion"
    assert plan.goal == plan.scenario.goal


def test_the_emulator_drives_the_kinematics_the_planners_plan_for() -> None:
    """configs/rover-emulator.yaml states the kinematics once, in robot; the emulator's command
    line takes that value (a YAML alias), so setting the one sets both."""
    text = (CONFIGS / "rover-emulator.yaml").read_text()
    for kinematics in ("car", "unicycle"):
        doc = yaml.safe_load(text.replace("&kinematics car", f"&kinematics {kinematics}"))
        emulator = config_of(parser().parse_args(doc["vehicle"]["args"]))
        assert doc["robot"]["kinematics"] == emulator.robot.kinematics == kinematics


def test_up_check_validates_and_starts_nothing(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "zennav", "up", "--config", str(CONFIGS / "sitl.yaml"), "--check"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"ok: {CONFIGS / 'sitl.yaml'}\n"
    assert list(tmp_path.iterdir()) == []
