"""MAVLink 2 signing on ArduPilot's own Rover firmware (../shared/sitl/ardurover).

One SITL for the module, in a network namespace with loopback only (conftest.py's
``module_loopback_host``), booted at ``--speedup 10`` until its EKF uses GPS and in real time
after (tests/integration/sitl_gcs.py fastboot, on SERIAL0, TCP 5760: its first connection
starts the simulation). Its key is set by `zennav vehicle sign` over SERIAL1 (TCP 5762), the
bridge's port. The peers (tests/integration/sitl_signing_peer.py) run in the namespace too:
a ground station's commands, signed or not, and the bridge with its stack's Zenoh session.

What ArduPilot does, as these tests hold it to: before a key, anything is taken on any port;
once keyed, it signs all it sends and drops, with no COMMAND_ACK and no effect, every
message not signed with its key, on every port but SERIAL0 (channel 0, taken as a secure
USB link: there, unsigned commands are still acknowledged and obeyed). The tests run in file
order on the one vehicle: the bridge with the key leaves it GUIDED and armed for the last.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

import common

ROOT = Path(common.__file__).resolve().parents[1]
SITL_DIR = ROOT.parent / "shared" / "sitl"
ARDUROVER = SITL_DIR / "ardurover"
GCS = Path(__file__).with_name("sitl_gcs.py")
PEER = Path(__file__).with_name("sitl_signing_peer.py")
HOME = "-35.363261,149.165230,584,45"
SERIAL0, SERIAL1, SERIAL2 = 5760, 5762, 5763  # TCP ports of the SITL's serial links (-I0)
MAV_CMD_DO_SET_MODE, MAV_CMD_COMPONENT_ARM_DISARM = "176", "400"
GUIDED = 15
STILL = 0.2  # [m] moved less: not moved (at rest its position wanders by centimetres)
RUN_TIMEOUT = 150.0  # [s] wall, for one peer's run; reached only on failure

pytestmark = pytest.mark.skipif(
    not ARDUROVER.is_file(), reason=f"no ArduPilot Rover SITL at {ARDUROVER}"
)


@dataclass
class SignedSitl:
    host: Any
    tmp: Path
    key: Path  # the vehicle's signing key file
    bridges: int = 0

    def run(self, argv: list[str], what: str) -> dict[str, Any]:
        """``argv`` run to its end in the namespace; its JSON line."""
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        r = self.host.run(argv, timeout=RUN_TIMEOUT, cwd=ROOT, env=env)
        assert r.returncode == 0, f"{what}: exit {r.returncode}\n{r.stdout}\n{r.stderr[-3000:]}"
        doc: dict[str, Any] = json.loads(r.stdout.strip().splitlines()[-1])
        return doc

    def probe(self, port: int, *args: str) -> dict[str, Any]:
        return self.run([sys.executable, str(PEER), "probe", str(port), *args], f"probe {port}")

    def bridge(self, key: Path | None, until: str, seconds: float) -> dict[str, Any]:
        """The bridge on SERIAL1 (signing_key ``key``), watched from SERIAL2."""
        self.bridges += 1
        base = 17440 + 10 * self.bridges  # a fresh namespace: every port is free
        section: dict[str, Any] = {"connection": f"tcp:127.0.0.1:{SERIAL1}", "arm": True}
        if key is not None:
            section["signing_key"] = str(key)
        doc = {
            "namespace": "signed",
            "time_base": "wall",
            "services": ["mavlink_bridge"],
            "endpoints": {
                "up": f"tcp/127.0.0.1:{base}",
                "mavlink_bridge": f"tcp/127.0.0.1:{base + 1}",
            },
            "robot": {"kinematics": "unicycle", "max_speed": 1.0},
            "mavlink_bridge": section,
        }  # fmt: skip
        config = self.tmp / f"bridge-{self.bridges}.yaml"
        config.write_text(yaml.safe_dump(doc, sort_keys=False))
        argv = [sys.executable, str(PEER), "bridge", str(config), str(SERIAL2), until, str(seconds)]
        return self.run(argv, f"bridge {self.bridges}")


@pytest.fixture(scope="module")
def sitl(module_loopback_host: Any, tmp_path_factory: pytest.TempPathFactory) -> SignedSitl:
    host = module_loopback_host
    tmp = tmp_path_factory.mktemp("sitl-signing")
    folder = tmp / "sitl"
    folder.mkdir()
    defaults = ",".join(str(SITL_DIR / p) for p in ("rover.parm", "rover-skid.parm"))
    with (folder / "sitl.log").open("wb") as log:
        host.popen(
            [str(ARDUROVER), "--model", "rover-skid", "--speedup", "10", "-I0",
             "--defaults", defaults, "--home", HOME],
            cwd=folder, stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip
    run = SignedSitl(host, tmp, tmp / "signing.key")
    boot = run.run([sys.executable, str(GCS), "fastboot", str(SERIAL0)], "fastboot")
    assert boot["ack"], boot
    # no key yet: an unsigned command on SERIAL2 is taken (the probe sees acks)
    before = run.probe(SERIAL2, "--mode", "MANUAL")
    assert before["acks"] == {MAV_CMD_DO_SET_MODE: 0}, before
    assert before["signed"].startswith("0/"), before
    run.key.write_text(os.urandom(32).hex() + "\n")
    sign = [sys.executable, "-m", "zennav", "vehicle", "sign", "--connection",
            f"tcp:127.0.0.1:{SERIAL1}", "--key", str(run.key), "--json"]  # fmt: skip
    signed = run.run(sign, "zennav vehicle sign")
    assert signed["ok"], signed
    assert signed["signing"] == "on", signed
    return run


def test_once_keyed_the_rover_ignores_unsigned_commands_but_on_serial0(sitl: SignedSitl) -> None:
    """An unsigned ground station on SERIAL2 asks for GUIDED, arms and sends 2 s of 1 m/s
    targets: no COMMAND_ACK, no GUIDED, not armed, not moved, though it hears the rover.
    The same port takes the same command signed with the key; SERIAL0 takes it unsigned."""
    stranger = sitl.probe(SERIAL2, "--mode", "GUIDED", "--arm", "--drive", "2")
    assert stranger["heard"], stranger  # the rover's messages are signed, and readable
    signed, frames = map(int, stranger["signed"].split("/"))
    assert signed == frames > 0, stranger
    assert stranger["acks"] == {}, stranger
    assert GUIDED not in stranger["modes"], stranger
    assert stranger["armed"] is False, stranger
    assert stranger["moved_m"] < STILL, stranger
    keyed = sitl.probe(SERIAL2, "--key", str(sitl.key), "--mode", "MANUAL")
    assert keyed["acks"] == {MAV_CMD_DO_SET_MODE: 0}, keyed
    channel0 = sitl.probe(SERIAL0, "--mode", "MANUAL")
    assert channel0["acks"] == {MAV_CMD_DO_SET_MODE: 0}, channel0
    print(f"unsigned on SERIAL2: {stranger}; signed: {keyed}; unsigned on SERIAL0: {channel0}")


@pytest.mark.parametrize(
    ("key", "says"),
    [
        ("another", "refused for their signature"),
        (None, "no signing_key is set"),
    ],
)
def test_a_bridge_without_the_key_cannot_drive_it_and_says_why(
    sitl: SignedSitl, key: str | None, says: str
) -> None:
    """The bridge with another key hears nothing it accepts (the rover signs with its own),
    and says so; without a key it hears the rover but its requests are dropped, and it says
    that. Commanded 0.5 m/s all along, the rover never goes GUIDED, never arms, never moves."""
    path = None
    if key is not None:
        path = sitl.tmp / "another.key"
        path.write_text(os.urandom(32).hex() + "\n")
    out = sitl.bridge(path, says, 3.0)
    assert out["reached"], out  # its preflight said why, in those words
    assert "driving" not in out["stages"], out
    assert out["sent"] == 0, out  # not one velocity target went out
    vehicle = out["vehicle"]
    assert vehicle["heard"], out
    assert GUIDED not in vehicle["modes"], out
    assert vehicle["armed"] is False, out
    assert vehicle["moved_m"] < STILL, out
    print(f"bridge, key {key}: stages {out['stages']}, preflight {out['preflight']!r}")


def test_the_bridge_with_the_key_takes_the_rover_and_drives_it(sitl: SignedSitl) -> None:
    """signing_key: the vehicle's key. The bridge gets GUIDED, arms, and 4 s of 0.5 m/s
    move the rover at least 1 m."""
    out = sitl.bridge(sitl.key, "driving", 4.0)
    assert out["reached"], out
    assert "driving" in out["stages"], out
    vehicle = out["vehicle"]
    assert GUIDED in vehicle["modes"], out
    assert vehicle["armed"] is True, out
    assert vehicle["moved_m"] >= 1.0, out
    print(f"signed bridge: stages {out['stages']}, moved {vehicle['moved_m']} m")


def test_a_stranger_cannot_drive_the_rover_the_bridge_left_guided_and_armed(
    sitl: SignedSitl,
) -> None:
    """Left GUIDED and armed by the bridge, the rover would follow any velocity target it took:
    a stranger's unsigned 1 m/s targets for 2 s on SERIAL2 do not move it; the same signed
    with the key do."""
    stranger = sitl.probe(SERIAL2, "--drive", "2")
    assert stranger["modes"] == [GUIDED], stranger
    assert stranger["armed"] is True, stranger
    assert stranger["moved_m"] < STILL, stranger
    keyed = sitl.probe(SERIAL2, "--key", str(sitl.key), "--drive", "2")
    assert keyed["moved_m"] >= 0.5, keyed
    print(f"GUIDED, armed: unsigned moved {stranger['moved_m']} m, signed {keyed['moved_m']} m")
