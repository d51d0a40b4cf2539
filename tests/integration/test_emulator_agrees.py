"""The rover emulator answers a velocity command as ArduPilot's Rover SITL does.

`zennav experiment vehicle`'s plan (the start of it: a speed step, a full-steering turn,
straight again) drives the emulator, with the response fitted to the SITL
(sim.rover_emulator.SITL_RESPONSE), through the bridge's own core over TCP; its figures are
held against the SITL's, recorded by the same command on ../shared/sitl/ardurover
(tests/data/sitl_response.json). The emulator is first-order: the SITL car's 33% speed
overshoot is not compared.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from common.kinematics import RobotParams
from common.stack import free_port_base
from sim.rover_emulator import (
    SITL_RESPONSE,
    SITL_TURN_RADIUS,
    EmulatorConfig,
    EmulatorServer,
    RoverModel,
)
from zennav.lab.experiments.vehicle import PLAN, analyse, drive

RECORDED = json.loads((Path(__file__).parents[1] / "data" / "sitl_response.json").read_text())
STEPS = PLAN[:4]  # rest, the 1 m/s speed step, the full turn at 1 m/s, straight again
# what "agrees" means: the steady state, the radius, and the timing of the answer
SPEED_TOL, YAW_TOL, RADIUS_TOL, TIME_TOL = 0.05, 0.1, 0.10, 0.2  # [m/s, rad/s, -, s]


@pytest.mark.parametrize("kind", ["car"])
def test_the_emulator_answers_steps_as_the_sitl_did(kind: str) -> None:
    wide = RobotParams(
        max_speed=3.0,
        min_speed=-1.0,
        max_yaw_rate=3.0,
        max_accel=5.0,
        max_brake=5.0,
        max_yaw_accel=20.0,
        kinematics=kind,  # type: ignore[arg-type]
        min_turn_radius=SITL_TURN_RADIUS,
    )  # the answer, not the limits, rules
    cfg = EmulatorConfig(robot=wide, arm_delay=0.0, origin_delay=0.0,
                         response=SITL_RESPONSE[kind])  # type: ignore[index]  # fmt: skip
    port = free_port_base(1)
    server = EmulatorServer(RoverModel(cfg), ("127.0.0.1", port), None)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        ours = analyse(drive(f"tcp:127.0.0.1:{port}", STEPS, ready_timeout=30.0), STEPS)
    finally:
        server.stop = True
        thread.join(timeout=5.0)
        server.close()
    sitl = RECORDED[kind][: len(STEPS)]
    for a, b in zip(ours, sitl, strict=True):
        assert a.name == b["name"]
        assert a.v == pytest.approx(b["v"], abs=SPEED_TOL), a.name
        assert a.w == pytest.approx(b["w"], abs=YAW_TOL), a.name
        assert a.changed == b["changed"], a.name
        if b["radius"] is not None:
            assert a.radius == pytest.approx(b["radius"], rel=RADIUS_TOL), a.name
        if b["changed"]:
            assert a.dead_time == pytest.approx(b["dead_time"], abs=TIME_TOL), a.name
            assert a.rise_time == pytest.approx(b["rise_time"], abs=TIME_TOL), a.name
