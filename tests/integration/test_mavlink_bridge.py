"""The MAVLink bridge against the rover emulator, each its own process, over real sockets
(MAVLink on loopback TCP or UDP; the stack's side over Zenoh on loopback).

What reached the vehicle is the emulator's ``--events`` log (one JSON line per target, mode
change, arming attempt, link change, each with the machine's monotonic time). Every wait is
on a predicate with a deadline.
"""

from __future__ import annotations

import itertools
import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msgpack
import pytest
import yaml

from common.bus import ZenohBus
from common.codec import type_tag
from common.messages import Header, PoseStamped, ServiceStatus, Twist, VehicleStatus
from common.node import delivery
from common.stack import UP, endpoint, free_port_base, mesh
from common.topics import Topics
from services.mavlink_bridge import protocol as p
from services.mavlink_bridge.link import MavLink, TcpClient

ROOT = Path(__file__).resolve().parents[2]
TIMEOUT = 30.0  # [s] for anything to happen; reached only on failure
RATE = 10.0  # [Hz] the bridge's command rate in these tests
DELIVERY = 0.15  # [s] allowed for a command to reach the bridge plus its target the vehicle


def wait_for(pred: Callable[[], bool], what: str, timeout: float = TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.02)


class Rig:
    """The emulator and the bridge as processes, and a Zenoh session of the test's own."""

    def __init__(
        self,
        tmp: Path,
        name: str,
        emulator: list[str],
        bridge: dict[str, Any],
        transport: str = "tcp",
    ) -> None:
        base = free_port_base(3)
        self.vehicle_port = base + 2
        self.events_file = tmp / f"{name}-events.jsonl"
        self.procs: list[subprocess.Popen[bytes]] = []
        self.logs: dict[str, Path] = {}
        where = f"127.0.0.1:{self.vehicle_port}"
        self.emulator = self._start(
            "emulator",
            [
                *(sys.executable, "-m", "sim.rover_emulator", f"--{transport}", where),
                *("--events", str(self.events_file), *emulator),
            ],
            tmp,
        )
        if transport == "tcp":
            wait_for(self._listening, "the emulator to listen")
        self.topics = Topics(name)
        endpoints = {UP: endpoint(base), "mavlink_bridge": endpoint(base + 1)}
        self.endpoints = endpoints
        section = {"connection": f"{'tcp' if transport == 'tcp' else 'udpout'}:{where}"}
        doc = {
            "namespace": name,
            "time_base": "wall",
            "services": ["mavlink_bridge"],
            "endpoints": endpoints,
            "robot": {"max_speed": 1.0, "max_yaw_rate": 1.5},
            "mavlink_bridge": {**section, "command_rate": RATE, **bridge},
        }
        cfg = tmp / f"{name}.yaml"
        cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
        self.lock = threading.Lock()
        self.poses: list[PoseStamped] = []
        self.status: list[VehicleStatus] = []
        listen, connect = mesh(endpoints, UP)
        self.bus = ZenohBus.open(listen, connect, qos=delivery(self.topics))
        self.bus.subscribe(self.topics.pose, PoseStamped, self._on_pose)
        self.bus.subscribe(self.topics.vehicle, VehicleStatus, self._on_status)
        self.heartbeats: list[ServiceStatus] = []
        self.bus.subscribe(self.topics.status("mavlink_bridge"), ServiceStatus, self._on_service)
        self.bridge = self._start(
            "bridge", [sys.executable, "-m", "services.mavlink_bridge", "--config", str(cfg)], tmp
        )

    def _start(self, name: str, argv: list[str], tmp: Path) -> subprocess.Popen[bytes]:
        log = tmp / f"{name}.log"
        self.logs[name] = log
        with log.open("wb") as out:
            proc = subprocess.Popen(
                argv, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT
            )
        self.procs.append(proc)
        return proc

    def _listening(self) -> bool:
        assert self.emulator.poll() is None, self.log("emulator")
        try:
            with socket.create_connection(("127.0.0.1", self.vehicle_port), timeout=0.2):
                return True
        except OSError:
            return False

    def _on_pose(self, msg: PoseStamped) -> None:
        with self.lock:
            self.poses.append(msg)

    def _on_status(self, msg: VehicleStatus) -> None:
        with self.lock:
            self.status.append(msg)

    def _on_service(self, msg: ServiceStatus) -> None:
        with self.lock:
            self.heartbeats.append(msg)

    def dropped(self) -> int:
        """Bad messages the bridge says it dropped."""
        with self.lock:
            return self.heartbeats[-1].dropped if self.heartbeats else 0

    def log(self, name: str) -> str:
        return self.logs[name].read_text(errors="replace")[-3000:]

    def latest(self) -> VehicleStatus | None:
        with self.lock:
            return self.status[-1] if self.status else None

    def wait_status(self, pred: Callable[[VehicleStatus], bool], what: str) -> VehicleStatus:
        def ok() -> bool:
            assert self.bridge.poll() is None, self.log("bridge")
            st = self.latest()
            return st is not None and pred(st)

        wait_for(ok, what)
        st = self.latest()
        assert st is not None
        return st

    def events(self, kind: str | None = None) -> list[dict[str, Any]]:
        if not self.events_file.exists():
            return []
        lines = self.events_file.read_text().splitlines()
        docs = [json.loads(line) for line in lines if line.endswith("}")]
        return [d for d in docs if kind is None or d["event"] == kind]

    def command(self, v: float, w: float, seconds: float) -> float:
        """cmd_vel at 20 Hz for ``seconds``; the monotonic time of the last one."""
        t = self.topics
        end = time.monotonic() + seconds
        seq = 0
        last = time.monotonic()
        while time.monotonic() < end:
            seq += 1
            self.bus.publish(t.cmd_vel, Twist(Header(time.monotonic(), seq), v, w))
            last = time.monotonic()
            time.sleep(0.05)
        return last

    def zennav_vehicle(self, *args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [
                *(sys.executable, "-m", "zennav", "vehicle", "--robot", self.topics.robot),
                *("--connect", self.endpoints["mavlink_bridge"], *args),
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
            check=False,
        )

    def close(self) -> None:
        self.bus.close()
        for proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture
def rigs(tmp_path: Path) -> Iterator[list[Rig]]:
    made: list[Rig] = []
    yield made
    for rig in made:
        rig.close()


def ready_to_drive(rig: Rig) -> VehicleStatus:
    return rig.wait_status(
        lambda s: s.link == "up" and s.mode == "GUIDED" and s.armed == 1 and s.preflight == "",
        "a GUIDED, armed vehicle with nothing in the way",
    )


def test_pose_arming_dead_man_and_what_reaches_the_vehicle(tmp_path: Path, rigs: list[Rig]) -> None:
    # The rover starts 2 m north, 3 m east of home heading east (90 deg clockwise from north);
    # the bridge puts the EKF origin at (10, 20) on the map, axes aligned.
    rig = Rig(
        tmp_path,
        "bridge-main",
        ["--arm-delay", "4", "--home=-35.36,149.16,584,90", "--start", "2,3"],
        {"arm": True, "arm_retry_first": 0.5, "map_origin": [10.0, 20.0], "map_heading": 0.0},
    )
    rigs.append(rig)

    # the NED -> ENU pose on the bus: x_enu = 20 + ... east 3 -> 13, north 2 -> 22, yaw east = 0
    wait_for(lambda: bool(rig.poses), "a pose on the bus")
    pose = rig.poses[-1].pose
    assert (pose.x, pose.y, pose.yaw) == pytest.approx((13.0, 22.0, 0.0), abs=1e-4)

    # arming: refused while the EKF settles, retried with a growing wait, then accepted
    ready_to_drive(rig)
    arms = [e for e in rig.events("arm") if e["sysid"] == 1]
    assert [e["accepted"] for e in arms][-1] is True
    refused = [e for e in arms if not e["accepted"]]
    assert len(refused) >= 2, arms
    gaps = [b["t"] - a["t"] for a, b in itertools.pairwise(arms)]
    assert all(later >= earlier - 0.05 for earlier, later in itertools.pairwise(gaps))

    # a command drives the rover; the dead-man stops it within 0.5 s of the last command
    last = rig.command(0.6, 0.3, 2.0)
    wait_for(lambda: any(e["mono"] > last + 1.0 for e in rig.events("target")), "targets after it")
    targets = rig.events("target")
    moving = [e for e in targets if e["vx"] != 0.0]
    assert moving, "no moving target reached the vehicle"
    assert all(e["vx"] == pytest.approx(0.6) and e["vy"] == 0.0 for e in moving)
    assert moving[-1]["yaw_rate"] == pytest.approx(-0.3)  # CCW 0.3 is clockwise -0.3
    # the last moving one within 0.5 s of the last command (on the bridge's clock, which this
    # side cannot read: allow for the two deliveries, test -> bridge and bridge -> vehicle)
    assert moving[-1]["mono"] <= last + 0.5 + DELIVERY
    after = [e for e in targets if e["mono"] > moving[-1]["mono"]]
    assert after[0]["mono"] <= last + 0.5 + DELIVERY  # the zero itself, not a period later
    assert len(after) >= 5  # and zero keeps being sent
    assert all(e["vx"] == 0.0 and e["yaw_rate"] == 0.0 for e in after)
    # the rover moved east (heading east), and its speed is measured on odom
    wait_for(lambda: rig.poses[-1].pose.x > 13.3, "the rover to have moved east")

    # a NaN command never reaches the vehicle: the bus drops the payload
    nan = msgpack.packb(
        {
            "_type": type_tag(Twist),
            "header": {"stamp": 1.0, "seq": 1},
            "v": math.nan,
            "w": 0.0,
        },
        use_bin_type=True,
    )
    for _ in range(5):
        rig.bus.publish_raw(rig.topics.cmd_vel, nan)
    wait_for(lambda: rig.dropped() >= 5, "the bridge to drop the NaN commands")
    every = rig.events("target")
    assert every
    for e in every:
        assert all(math.isfinite(e[k]) for k in ("vx", "vy", "yaw_rate")), e
        assert e["mode"] == "GUIDED", e  # nothing outside GUIDED
        assert e["armed"], e
        assert (e["frame"], e["type_mask"]) == (p.MAV_FRAME_BODY_NED, 1511)
        assert e["accepted"], e
    st = rig.wait_status(lambda s: s.commands_sent > 20, "the status counts")
    assert st.commands_refused == 0  # dropped on the bus, before the bridge
    assert st.battery_voltage == pytest.approx(12.6)
    assert st.gps_fix == 3


def test_a_pilots_mode_change_is_respected_and_reported(tmp_path: Path, rigs: list[Rig]) -> None:
    rig = Rig(
        tmp_path, "bridge-pilot", ["--arm-delay", "0"], {"arm": True, "resume_after_pilot": True}
    )
    rigs.append(rig)
    ready_to_drive(rig)
    pilot = MavLink(TcpClient("127.0.0.1", rig.vehicle_port), 255, 190)  # a ground station
    try:
        hold = pilot.mav.set_mode_encode(1, p.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, p.ROVER_MODE_HOLD)
        pilot.send(hold)
        st = rig.wait_status(lambda s: s.mode == "HOLD", "the bridge to see HOLD")
        # `zennav vehicle` says why it will not move (exit 3)
        r = rig.zennav_vehicle("--json")
        assert r.returncode == 3, r.stderr
        doc = json.loads(r.stdout)
        assert (doc["link"], doc["mode"], doc["armed"]) == ("up", "HOLD", True)
        assert doc["preflight"][0].startswith("the pilot has it (mode HOLD, armed)")
        switched = next(e["mono"] for e in rig.events("set_mode") if e["sysid"] == 255)
        rig.command(0.5, 0.0, 2.0)  # the planner keeps commanding
        st = rig.wait_status(lambda s: "by the pilot" in s.preflight, "the pilot's change reported")
        assert st.preflight.startswith(
            "the pilot has it (mode HOLD, armed): mode changed to HOLD by the pilot"
        )
        assert st.stage == "pilot"
        assert st.commands_suppressed > 0
        # The bridge learns the mode from the vehicle's heartbeat (asked for at 10 Hz): targets
        # already under way may arrive just after the switch, and Rover drops them; after one
        # heartbeat and one command period, nothing more is sent.
        late = [e for e in rig.events("target") if e["mono"] > switched]
        assert all(not e["accepted"] for e in late)
        assert all(e["mono"] <= switched + 0.1 + 1 / RATE + 0.1 for e in late), late
        after = [e for e in rig.events() if e["mono"] > switched]
        assert not [e for e in after if e["event"] == "set_mode" and e["sysid"] == 1]  # no override
        # the pilot hands back GUIDED: commanding resumes (resume_after_pilot: true)
        pilot.send(pilot.mav.set_mode_encode(1, 1, p.ROVER_MODE_GUIDED))
        rig.wait_status(lambda s: s.mode == "GUIDED" and s.preflight == "", "GUIDED again")
        r = rig.zennav_vehicle()
        assert r.returncode == 0, r.stderr
        assert "preflight:   ok, nothing in the way" in r.stdout
        assert "mode:        GUIDED" in r.stdout
        back = time.monotonic()
        wait_for(lambda: any(e["mono"] > back for e in rig.events("target")), "targets once GUIDED")
    finally:
        pilot.close()


def test_the_link_drops_and_the_bridge_reconnects(tmp_path: Path, rigs: list[Rig]) -> None:
    rig = Rig(tmp_path, "bridge-drop", ["--arm-delay", "0", "--drop-for", "2"], {"arm": True})
    rigs.append(rig)
    ready_to_drive(rig)
    rig.emulator.send_signal(signal.SIGUSR1)  # every link gone for 2 s, the vehicle unchanged
    st = rig.wait_status(lambda s: s.link == "down", "the bridge to report the drop")
    assert st.preflight.startswith("no heartbeat")
    assert st.reconnects >= 1
    st = ready_to_drive(rig)  # back by itself, GUIDED and armed as it was
    back = next(e["mono"] for e in rig.events("link_back"))
    drop = next(e["mono"] for e in rig.events("link_drop"))
    assert not [e for e in rig.events("target") if drop < e["mono"] < back]
    wait_for(lambda: any(e["mono"] > back for e in rig.events("target")), "targets again")
    assert "link down" in rig.log("bridge")


def test_udp_with_signing(tmp_path: Path, rigs: list[Rig]) -> None:
    key = tmp_path / "signing.key"
    key.write_text("a passphrase only these two know\n")
    rig = Rig(
        tmp_path,
        "bridge-udp",
        ["--arm-delay", "0", "--signing-key", str(key)],
        {"arm": True, "signing_key": str(key)},
        transport="udp",
    )
    rigs.append(rig)
    ready_to_drive(rig)
    wait_for(lambda: bool(rig.poses), "a pose over signed UDP")
    rig.command(0.4, 0.0, 0.5)
    wait_for(lambda: any(e["vx"] > 0 for e in rig.events("target")), "a signed target")
    # a bridge without the key: the vehicle ignores everything it sends
    unsigned = Rig(tmp_path, "bridge-unsigned", ["--arm-delay", "0", "--signing-key", str(key)], {})
    rigs.append(unsigned)
    unsigned.wait_status(
        lambda s: s.link == "up" and s.preflight.startswith("not in GUIDED (mode MANUAL)"),
        "the unsigned bridge to hear the vehicle",
    )
    wait_for(lambda: "asking for GUIDED" in unsigned.log("bridge"), "a GUIDED request")
    time_asked = time.monotonic()
    wait_for(
        lambda: unsigned.log("bridge").count("asking for GUIDED") >= 3, "repeated GUIDED requests"
    )
    assert time.monotonic() > time_asked
    assert unsigned.events("set_mode") == []  # unsigned: dropped before the vehicle handles it


def test_zennav_vehicle_without_a_bridge_says_so() -> None:
    port = free_port_base(1)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "zennav",
            "vehicle",
            "--connect",
            endpoint(port),
            "--timeout",
            "0.5",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        check=False,
    )
    assert r.returncode == 1
    assert r.stderr.strip() == "no vehicle status on the bus (is mavlink_bridge running?)"
    assert r.stdout == ""
