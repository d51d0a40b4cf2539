"""The bridge node on the in-memory bus, ticked by the test, against the emulator's vehicle
served in a thread on a loopback TCP port: the wiring between the MAVLink link, the core and
the bus (pose and odom per LOCAL_POSITION_NED, cmd_vel to targets, VehicleStatus served)."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from common.bus import MemoryBus, MemoryNetwork
from common.clock import WallClock
from common.kinematics import RobotParams
from common.messages import Header, PoseStamped, Twist, VehicleStatus
from common.node import NodeContext
from common.stack import free_port_base
from common.topics import Topics
from services.mavlink_bridge.config import MavlinkBridgeConfig
from services.mavlink_bridge.node import MavlinkBridgeNode
from sim.rover_emulator import EmulatorConfig, EmulatorServer, RoverModel
from tests.common import bad_payloads

T = Topics("node-test")
TIMEOUT = 20.0  # [s] reached only on failure


@pytest.fixture
def vehicle() -> Iterator[tuple[EmulatorServer, int, list[str]]]:
    port = free_port_base(1)
    server = EmulatorServer(
        RoverModel(EmulatorConfig(arm_delay=0.0, origin_delay=0.0, heading=90.0)),
        ("127.0.0.1", port),
        None,
    )
    got: list[str] = []
    server.on_received = lambda msg, _at: got.append(msg.get_type())
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    yield server, port, got
    server.stop = True
    thread.join(timeout=2.0)
    server.close()


def run_until(node: MavlinkBridgeNode, pred: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not pred():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        node.tick()
        node.wake.wait(node.tick_period)
        node.wake.clear()


def test_the_node_wires_the_vehicle_to_the_bus(
    vehicle: tuple[EmulatorServer, int, list[str]],
) -> None:
    server, port, got = vehicle
    net = MemoryNetwork()
    planner = MemoryBus(net)
    poses: list[PoseStamped] = []
    odom: list[Twist] = []
    planner.subscribe(T.pose, PoseStamped, poses.append)
    planner.subscribe(T.odom, Twist, odom.append)
    status: list[VehicleStatus] = []
    planner.subscribe(T.vehicle, VehicleStatus, status.append)
    cfg = MavlinkBridgeConfig(connection=f"tcp:127.0.0.1:{port}", arm=True, map_origin=(5.0, 5.0))
    ctx = NodeContext(
        "mavlink_bridge",
        MemoryBus(net),
        T,
        WallClock(),
        cfg,
        RobotParams(),
        "wall",
        Path.cwd(),
        logging.getLogger("test.mavlink_bridge"),
    )
    node = MavlinkBridgeNode(ctx)
    node.start()
    try:
        assert node.waiting_for() == ["vehicle heartbeat"]
        run_until(node, lambda: bool(poses), "a pose")
        # home, heading east (90 deg clockwise from north): ENU yaw 0, at the map origin
        p = poses[-1].pose
        assert (p.x, p.y, p.yaw) == pytest.approx((5.0, 5.0, 0.0), abs=1e-6)
        run_until(node, lambda: node.core.armed and node.detail == "", "GUIDED and armed")
        assert node.waiting_for() == []  # ready: able to drive
        seq = 0

        def commanded() -> bool:
            nonlocal seq
            seq += 1
            planner.publish(T.cmd_vel, Twist(Header(time.monotonic(), seq), 0.5, 0.0))
            return server.model.state.v > 0.2

        run_until(node, commanded, "the rover to speed up")
        assert "SET_POSITION_TARGET_LOCAL_NED" in got
        run_until(node, lambda: odom[-1].v > 0.2 and poses[-1].pose.x > 5.01, "odom and motion")
        assert math.isclose(poses[-1].pose.y, 5.0, abs_tol=1e-3)  # east is the map's +x
        run_until(node, lambda: bool(status) and status[-1].commands_sent > 0, "counted sends")
        served = planner.get(T.vehicle, VehicleStatus, timeout=1.0)
        assert served == status[-1]  # late joiners get the newest
        assert (served.link, served.mode, served.armed) == ("up", "GUIDED", 1)
        assert served.connection == cfg.connection
    finally:
        node.close()


def test_a_non_finite_command_never_reaches_the_vehicle(
    vehicle: tuple[EmulatorServer, int, list[str]],
) -> None:
    """NaN/inf Twists on cmd_vel, between good ones: dropped and counted on the bus (the
    codec's finiteness rule), so the core never sees them and no target sent is non-finite."""
    server, port, _got = vehicle
    targets: list[tuple[float, float]] = []
    server.on_received = lambda msg, _at: (
        targets.append((msg.vx, msg.yaw_rate))
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        else None
    )
    net = MemoryNetwork()
    planner = MemoryBus(net)
    cfg = MavlinkBridgeConfig(connection=f"tcp:127.0.0.1:{port}", arm=True)
    bus = MemoryBus(net)
    ctx = NodeContext("mavlink_bridge", bus, T, WallClock(), cfg, RobotParams(), "wall", Path.cwd())
    node = MavlinkBridgeNode(ctx)
    node.start()
    bad = bad_payloads.non_finite_twists()
    sent = 0
    try:
        run_until(node, lambda: node.core.armed and node.detail == "", "GUIDED and armed")

        def commanded() -> bool:
            nonlocal sent
            planner.publish(T.cmd_vel, Twist(Header(time.monotonic(), sent + 1), 0.5, 0.0))
            planner.publish_raw(T.cmd_vel, bad[sent % len(bad)])
            sent += 1
            return server.model.state.v > 0.2 and sent >= 2 * len(bad)

        run_until(node, commanded, "the rover to speed up on the good commands")
        assert bus.dropped == {T.cmd_vel: sent}
        assert node.core.refused == 0  # nothing non-finite got as far as the core
        assert targets
        assert all(math.isfinite(vx) and math.isfinite(r) for vx, r in targets)
        assert max(vx for vx, _ in targets) == pytest.approx(0.5)
    finally:
        node.close()
