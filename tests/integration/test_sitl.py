"""The stack on ArduPilot's own Rover firmware (../shared/sitl/ardurover), not our emulator.

Each test has its own folder and its own network namespace with loopback only (conftest.py's
``loopback_host``: the SITL listens on every interface). The SITL, `zennav up` and a second
MAVLink client (tests/integration/sitl_gcs.py, the pilot's ground station) all run inside it;
the test reads what they leave: up's progress and --json summary, and the recording (MCAP,
read back) of the bus, with the bridge's VehicleStatus in it.

The SITL boots at ``--speedup 10`` until its EKF uses GPS, and then runs in real time
(sitl_gcs.py fastboot sets SIM_SPEEDUP to 1): the autopilot's own boot, with the refused mode
change, MANUAL and the refused arming in the same order, in a tenth of the wall time. The
drive itself is in real time. The README's start-up figures come from runs at speedup 1.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

import common
from common.messages import Goal, VehicleStatus
from zennav.recording import read_recording

ROOT = Path(common.__file__).resolve().parents[1]
SITL_DIR = ROOT.parent / "shared" / "sitl"
ARDUROVER = SITL_DIR / "ardurover"
GCS = Path(__file__).with_name("sitl_gcs.py")
HOME = "-35.363261,149.165230,584,45"  # heading 45 deg: the paper scenario's start_yaw
PILOT_PORT = 5762  # SERIAL1: the pilot's ground station (the bridge has SERIAL0, 5760)
BOOT_PORT = 5763  # SERIAL2: fastboot
BOOT_SPEEDUP = 10
EMULATOR_PORT = 5770
RUN_TIMEOUT = 300.0  # [s] wall, for a whole run; reached only on failure

pytestmark = pytest.mark.skipif(
    not ARDUROVER.is_file(), reason=f"no ArduPilot Rover SITL at {ARDUROVER}"
)

MODELS = {
    "skid": ("rover-skid", ["rover.parm", "rover-skid.parm"], "sitl-skid.yaml"),
    "car": ("rover", ["rover.parm"], "sitl.yaml"),
}


def wait_for(predicate: Callable[[], bool], what: str, timeout: float = RUN_TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out after {timeout:g} s waiting for {what}"
        time.sleep(0.1)


class SitlRun:
    """One SITL (started, killed, started again on the same port) and one `zennav up`."""

    def __init__(self, host: Any, tmp: Path, kind: str, bridge: dict[str, Any]) -> None:
        self.host, self.tmp, self.kind = host, tmp, kind
        model, parms, config = MODELS[kind]
        self.model, self.parms = model, parms
        self.sitl: subprocess.Popen[bytes] | None = None
        self.boots = 0
        doc = yaml.safe_load((ROOT / "configs" / config).read_text())
        doc["world_sim"]["scenario"] = str(ROOT / "zennav" / "scenarios" / "paper_fusion.yaml")
        doc["map_server"]["map"] = str(ROOT / "maps" / "paper_fusion.yaml")
        doc["services"] = [*doc["services"], "recorder"]
        doc["recorder"] = {"cpu_policy": "normal"}
        doc["mavlink_bridge"] |= bridge
        self.config = tmp / "stack.yaml"
        self.config.write_text(yaml.safe_dump(doc, sort_keys=False))
        self.out = tmp / "out"
        self.up_err = tmp / "up.err"
        self.up: subprocess.Popen[str] | None = None

    def start_sitl(self) -> None:
        """The SITL in its own folder (eeprom.bin kept across a restart, as a vehicle's)."""
        folder = self.tmp / "sitl"
        folder.mkdir(exist_ok=True)
        self.boots += 1
        log = (folder / f"sitl-{self.boots}.log").open("wb")
        defaults = ",".join(str(SITL_DIR / p) for p in self.parms)
        argv = [
            str(ARDUROVER),
            "--model",
            self.model,
            "--speedup",
            str(BOOT_SPEEDUP),
            "-I0",
            "--defaults",
            defaults,
            "--home",
            HOME,
        ]
        self.sitl = self.host.popen(argv, cwd=folder, stdout=log, stderr=subprocess.STDOUT)
        log.close()
        boot_log = (folder / f"fastboot-{self.boots}.log").open("wb")
        self.host.popen(
            [sys.executable, str(GCS), "fastboot", str(BOOT_PORT)],
            stdout=boot_log,
            stderr=subprocess.STDOUT,
        )
        boot_log.close()

    def kill_sitl(self) -> None:
        assert self.sitl is not None
        self.sitl.kill()
        self.sitl.wait(timeout=10)

    def start_up(self) -> None:
        err = self.up_err.open("w")
        argv = [
            sys.executable,
            "-m",
            "zennav",
            "up",
            "--config",
            str(self.config),
            "--headless",
            "--until-goal",
            "--json",
            "--out",
            str(self.out),
        ]
        self.up = self.host.popen(argv, cwd=self.tmp, stdout=subprocess.PIPE, stderr=err, text=True)
        err.close()

    def progress(self) -> str:
        return self.up_err.read_text() if self.up_err.exists() else ""

    def summary(self) -> dict[str, Any]:
        assert self.up is not None
        try:
            out, _ = self.up.communicate(timeout=RUN_TIMEOUT)
        except subprocess.TimeoutExpired:
            self.up.kill()
            out, _ = self.up.communicate()
        lines = out.strip().splitlines()
        assert lines, f"zennav up printed no summary\n{self.tail()}"
        doc: dict[str, Any] = json.loads(lines[-1])
        return doc

    def gcs(self, *args: str) -> dict[str, Any]:
        r = self.host.run([sys.executable, str(GCS), *args], timeout=60)
        assert r.returncode == 0, r.stdout + r.stderr
        doc: dict[str, Any] = json.loads(r.stdout.strip().splitlines()[-1])
        return doc

    def distances(self) -> list[float]:
        """[m] to the goal, from up's progress lines so far."""
        return [float(d) for d in re.findall(r"dist +([0-9.]+) m", self.progress())]

    def distance_left(self) -> float:
        """[m] to the goal, from up's newest progress line (inf before one)."""
        found = self.distances()
        return found[-1] if found else float("inf")

    def stop_up(self) -> dict[str, Any]:
        """Ctrl-C to `zennav up`: it stops the stack (the recording finished) and sums up."""
        assert self.up is not None
        self.up.send_signal(signal.SIGINT)
        return self.summary()

    def vehicle(self) -> list[tuple[int, VehicleStatus]]:
        """The bridge's VehicleStatus messages of the recording, with their log time [ns]."""
        return [
            (r.log_time, r.msg)
            for r in read_recording(self.out / "recording.mcap")
            if isinstance(r.msg, VehicleStatus)
        ]

    def goals(self) -> list[int]:
        return [r.log_time for r in read_recording(self.out) if isinstance(r.msg, Goal)]

    def tail(self) -> str:
        logs = self.out / "logs"
        bridge = logs / "mavlink_bridge.log"
        text = bridge.read_text()[-3000:] if bridge.exists() else "(no bridge log)"
        return f"--- up\n{self.progress()[-3000:]}\n--- bridge\n{text}"


def stages(statuses: list[tuple[int, VehicleStatus]]) -> list[str]:
    """The bridge's stages in order, each once per stretch."""
    out: list[str] = []
    for _, st in statuses:
        if not out or out[-1] != st.stage:
            out.append(st.stage)
    return out


def assert_reached(run: SitlRun, summary: dict[str, Any]) -> None:
    assert summary["reached"] is True, run.tail()
    assert summary["collisions"] == 0, run.tail()
    assert summary["cross_track"] is not None


def test_started_before_the_sitl_the_stack_takes_the_car_and_drives_it_to_the_goal(
    loopback_host: Any, tmp_path: Path
) -> None:
    """The stack first, then the SITL car (--model rover, configs/sitl.yaml): the bridge waits
    out the boot, gets GUIDED and arms, and only then is the goal sent. The car follows its
    plan (the key points joined by arcs it can turn, the local planner's rollouts answering
    as the car does) to the paper scenario's goal with no collision, within 1 m of its route."""
    run = SitlRun(loopback_host, tmp_path, "car", {})
    run.start_up()
    wait_for(lambda: "waiting for: vehicle heartbeat" in run.progress(), "the stack, no vehicle")
    run.start_sitl()
    summary = run.summary()
    seen = stages(run.vehicle())
    # the autopilot's boot as it is: the bridge waits it out, asks for GUIDED, arms, drives
    assert "booting" in seen, seen
    assert seen.index("mode") < seen.index("arming") < seen.index("driving"), seen
    first_driving = next(t for t, st in run.vehicle() if st.stage == "driving")
    assert run.goals()[0] > first_driving  # the goal went out once the vehicle could move
    assert "the scenario's timeout passed" not in run.progress()
    assert_reached(run, summary)
    assert summary["cross_track"]["max_m"] < 1.0, summary["cross_track"]
    # up's summary times the start-up: heard, then driving, then moving
    v = summary["vehicle"]
    assert 0 < v["heard_s"] < v["driving_s"] < v["first_motion_s"], v
    print(f"car: start-up {v}, to the goal in {summary['time_s']:.1f} s,"
          f" cross-track {summary['cross_track']}")  # fmt: skip


def test_a_pilots_hold_then_a_sitl_killed_and_started_again_and_the_rover_drives_on(
    loopback_host: Any, tmp_path: Path
) -> None:
    """The SITL first, then the stack. Mid-run a pilot's ground station sets HOLD: commanding
    stops at once and the status says so; it gives GUIDED back and, as the config allows
    (resume_after_pilot), the bridge takes the rover again. Later the SITL is killed and
    started again on the same port (the same eeprom: a vehicle that rebooted): the bridge
    reconnects, re-arms, and the rover drives from home to the goal with no collision."""
    run = SitlRun(loopback_host, tmp_path, "skid", {"resume_after_pilot": True})
    run.start_sitl()
    run.start_up()
    # early in the course: the restart sends the rover back to home, to drive it all again
    wait_for(lambda: run.distance_left() < 22.0, "the robot under way")
    hold = run.gcs("mode", str(PILOT_PORT), "HOLD")
    assert hold["result"] == 0  # accepted
    held = "the pilot has it (mode HOLD"
    wait_for(lambda: run.progress().count(held) >= 3, "three progress lines with the pilot's")
    run.gcs("mode", str(PILOT_PORT), "GUIDED")
    back = run.progress().count("dist")
    left = run.distance_left()
    wait_for(lambda: run.progress().count("dist") > back + 3, "the drive going on")
    wait_for(lambda: run.distance_left() < left - 1.0, "the robot under way again")
    run.kill_sitl()
    wait_for(lambda: "no heartbeat" in run.progress()[-2000:], "up to say the vehicle is gone")
    run.start_sitl()  # the same port, the same eeprom
    summary = run.summary()
    statuses = run.vehicle()
    seen = stages(statuses)
    pilot = [(t, st) for t, st in statuses if st.stage == "pilot"]
    assert pilot, seen
    assert pilot[0][1].mode == "HOLD"
    assert "the pilot has it (mode HOLD" in pilot[0][1].preflight
    # commanding stopped at once: no velocity target went out while the pilot had it
    sent = {st.commands_sent for _, st in pilot}
    assert len(sent) == 1, sorted(sent)
    after_pilot = seen[seen.index("pilot") :]
    assert after_pilot[1] == "driving", seen  # taken back (resume_after_pilot: true)
    # the restart: the link gone, then the start-up again, and driving once more
    assert "no_link" in after_pilot, seen
    assert after_pilot[after_pilot.index("no_link") :].count("driving") == 1, seen
    # the rover rebooted at home and drives the paper scenario to the goal from there: the
    # skid rover's whole course on the autopilot (a goal aborted with why would be the other
    # outcome the issue allows; with vehicle_wait 180 s and a boot of seconds it is not this)
    assert_reached(run, summary)
    print(f"skid: to the goal in {summary['time_s']:.1f} s, cross-track {summary['cross_track']}")


# The live comparison: the plan's first steps (rest, the 1 m/s speed step, the full turn at
# 1 m/s, straight again), and what "alike" means, as tests/integration/test_emulator_agrees.py
# holds the emulator to the SITL's recorded figures.
COMPARE_STEPS = 4
SPEED_TOL, YAW_TOL, RADIUS_TOL, TIME_TOL = 0.05, 0.1, 0.10, 0.2  # [m/s, rad/s, -, s]
# The emulator as configs/rover-emulator.yaml runs it, limits wide enough that its answer
# (not the profile) rules, as the SITL's own.
EMULATOR = [
    "--kinematics", "car", "--min-turn-radius", "0.92", "--response", "0.35,0.6,0.15,0.3",
    "--max-speed", "3", "--min-speed", "-1", "--max-yaw-rate", "3", "--max-accel", "5",
    "--max-brake", "5", "--max-yaw-accel", "20", "--arm-delay", "2", f"--home={HOME}",
]  # fmt: skip


def test_the_emulator_and_the_sitl_answer_the_same_commands_alike(
    loopback_host: Any, tmp_path: Path
) -> None:
    """The SITL car and the rover emulator driven at once by the same command sequence, each
    by `zennav experiment vehicle` (the bridge's own core): their start-ups go through the
    same stages, each refusing to arm at first in the autopilot's words, and each step's
    steady speed and yaw rate, turning radius and dead and rise times agree within the
    stated tolerances."""
    run = SitlRun(loopback_host, tmp_path, "car", {})
    run.start_sitl()
    emulator_log = (tmp_path / "emulator.log").open("wb")
    loopback_host.popen(
        [sys.executable, "-m", "sim.rover_emulator", "--tcp", f"127.0.0.1:{EMULATOR_PORT}",
         *EMULATOR], cwd=ROOT, stdout=emulator_log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    emulator_log.close()
    experiments = {}
    for name, port in (("sitl", 5760), ("emulator", EMULATOR_PORT)):  # each its first client
        err = (tmp_path / f"{name}.err").open("w")
        argv = ["experiment", "vehicle", "--connection", f"tcp:127.0.0.1:{port}", "--steps",
                str(COMPARE_STEPS), "--json"]  # fmt: skip
        experiments[name] = loopback_host.popen(
            [sys.executable, "-m", "zennav", *argv],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=err, text=True,
        )  # fmt: skip
        err.close()
    docs = {}
    for name, proc in experiments.items():
        out, _ = proc.communicate(timeout=RUN_TIMEOUT)
        assert proc.returncode == 0, (tmp_path / f"{name}.err").read_text()[-3000:]
        docs[name] = json.loads(out.strip().splitlines()[-1])
    sitl, ours = docs["sitl"], docs["emulator"]

    def order(doc: dict[str, Any]) -> list[str]:
        """The stages in order, from the first heartbeat on."""
        stages = [e["stage"] for e in doc["timeline"] if not e["said"]]
        return stages[1:] if stages[:1] == ["no_link"] else stages

    def refusals(doc: dict[str, Any]) -> list[str]:
        """What the vehicle said against arming, while the bridge was arming it."""
        said = [e["said"] for e in doc["timeline"] if e["stage"] == "arming"]
        return [t for t in said if t.startswith(("Arm: ", "PreArm: "))]

    # The same start-up: INITIALISING waited out, GUIDED asked for and taken, arming refused
    # at first, then driving. A GUIDED taken within 0.5 s of the boot's end is lost once to
    # the RC mode switch and asked for again: the emulator (in real time) always asks that
    # soon; the SITL, booting at 10x, nearly always (its 0.5 s are 50 ms here).
    lost = ["booting", "mode", "arming", "mode", "arming", "driving"]
    kept = ["booting", "mode", "arming", "driving"]
    assert order(ours) == lost, order(ours)
    assert order(sitl) in (lost, kept), order(sitl)
    for doc in (sitl, ours):
        assert refusals(doc), doc["timeline"]
    for a, b in zip(ours["steps"], sitl["steps"], strict=True):
        assert a["name"] == b["name"]
        assert a["v"] == pytest.approx(b["v"], abs=SPEED_TOL), a["name"]
        assert a["w"] == pytest.approx(b["w"], abs=YAW_TOL), a["name"]
        assert a["changed"] == b["changed"], a["name"]
        if b["radius"] is not None:
            assert a["radius"] == pytest.approx(b["radius"], rel=RADIUS_TOL), a["name"]
        if b["changed"]:
            assert a["dead_time"] == pytest.approx(b["dead_time"], abs=TIME_TOL), a["name"]
            assert a["rise_time"] == pytest.approx(b["rise_time"], abs=TIME_TOL), a["name"]
