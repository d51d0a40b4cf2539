"""configs/rover-emulator.yaml end to end: `zennav up --headless --until-goal` starts the rover
emulator (its `vehicle`), the MAVLink bridge, world_sim in sensors_only mode and the planners,
and the emulated rover reaches the paper scenario's goal over MAVLink, car-like (the config as
it is: the SITL car's turning and lag) and skid-steer (robot.kinematics unicycle, which the
emulator's --kinematics follows, answering as the SITL skid does, the planners as
configs/sitl-skid.yaml has them). Each run is a copy of the config with a free TCP port for
the vehicle and the scenario paths made absolute. Real time: about 60 s a run."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import astuple
from pathlib import Path
from typing import Any

import pytest
import yaml

from common.stack import free_port_base
from sim.rover_emulator import SITL_RESPONSE, SITL_TURN_RADIUS

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "rover-emulator.yaml"


def variant(tmp_path: Path, kinematics: str) -> Path:
    doc: dict[str, Any] = yaml.safe_load(CONFIG.read_text())
    port = free_port_base(1)
    args = list(doc["vehicle"]["args"])
    args[args.index("--tcp") + 1] = f"127.0.0.1:{port}"
    if kinematics == "skid":  # as configs/sitl-skid.yaml, against the SITL skid's answer
        args[args.index("--kinematics") + 1] = "unicycle"
        args[args.index("--response") + 1] = ",".join(map(str, astuple(SITL_RESPONSE["unicycle"])))
        doc["robot"] = {"kinematics": "unicycle"}
        doc["keypoint_manager"] = {}
        doc["local_planner"] = {}
    doc["vehicle"]["args"] = args
    doc["mavlink_bridge"]["connection"] = f"tcp:127.0.0.1:{port}"
    for name, key in (("map_server", "map"), ("world_sim", "scenario")):
        doc[name][key] = str((CONFIG.parent / doc[name][key]).resolve())
    path = tmp_path / f"rover-emulator-{kinematics}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_the_config_runs_the_emulator_as_its_vehicle() -> None:
    doc = yaml.safe_load(CONFIG.read_text())
    assert doc["vehicle"]["module"] == "sim.rover_emulator"
    assert doc["robot"]["kinematics"] == "car"
    args = doc["vehicle"]["args"]
    assert args[args.index("--kinematics") + 1] == "car"
    # the planners plan a car no tighter than the emulator's (the SITL's) turns
    assert float(args[args.index("--min-turn-radius") + 1]) == SITL_TURN_RADIUS
    assert doc["robot"]["min_turn_radius"] >= SITL_TURN_RADIUS
    response = tuple(float(x) for x in args[args.index("--response") + 1].split(","))
    assert response == astuple(SITL_RESPONSE["car"])
    dwa = doc["local_planner"]["dwa"]
    assert (dwa["speed_tau"], dwa["yaw_tau"]) == (response[1], response[3])
    assert doc["mavlink_bridge"]["connection"] == f"tcp:{args[args.index('--tcp') + 1]}"
    assert doc["world_sim"]["sensors_only"] is True
    assert doc["time_base"] == "wall"


SITL = ROOT.parent / "shared" / "sitl" / "ardurover"


@pytest.mark.slow
@pytest.mark.parametrize("kinematics", ["car", "skid"])
def test_up_drives_the_emulated_rover_to_the_paper_goal(tmp_path: Path, kinematics: str) -> None:
    if kinematics == "skid" and SITL.is_file():
        # The real thing drives the skid course (tests/integration/test_sitl.py); the
        # emulated run stands in for it where there is no SITL.
        pytest.skip("the SITL skid rover drives this course in test_sitl.py")
    config = variant(tmp_path, kinematics)
    out = tmp_path / "out"
    argv = ["up", "--config", str(config), "--headless", "--until-goal", "--json", "--out"]
    r = subprocess.run(
        [sys.executable, "-m", "zennav", *argv, str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=400,  # the config's own timeout (300 s) ends a run that never gets there
        check=False,
    )
    logs = "\n".join(f"--- {p.name}\n{p.read_text()[-1500:]}" for p in sorted(out.glob("*/*.log")))
    assert r.returncode == 0, r.stderr[-3000:] + logs
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["reached"] is True
    assert summary["collisions"] == 0
    assert summary["goal"]["state"] == "succeeded"
    assert all(s["state"] == "ready" for s in summary["services"].values()), summary
    v = summary["vehicle"]  # heard, driving (GUIDED and armed) and moving, in that order
    assert 0 < v["heard_s"] < v["driving_s"] < v["first_motion_s"], v
