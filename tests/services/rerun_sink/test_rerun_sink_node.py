"""services.rerun_sink.node on the in-memory bus: what it hears goes to the .rrd (read back
with `rerun rrd`), throttled per topic; without rerun-sdk it says so once and stays up."""

from __future__ import annotations

import logging
import socket
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import services.rerun_sink
from common import messages as m
from common.bus import MemoryBus, MemoryNetwork
from common.clock import SimClock
from common.kinematics import RobotParams
from common.node import NodeContext
from common.topics import Topics
from services.rerun_sink.config import RerunSinkConfig, ThrottleConfig
from services.rerun_sink.node import NO_RERUN, RerunSinkNode, SinkFailed

T = Topics()


def make(tmp_path: Path, network: MemoryNetwork, **cfg: Any) -> RerunSinkNode:
    config = RerunSinkConfig(rrd=str(tmp_path / "run.rrd"), **cfg)
    bus = MemoryBus(network)
    log = logging.getLogger("zennav.test.rerun_sink")
    ctx = NodeContext("rerun_sink", bus, T, SimClock(), config, RobotParams(), "sim", tmp_path, log)
    return RerunSinkNode(ctx)


def drive(pub: MemoryBus, seconds: float) -> None:
    """20 Hz poses and scans, 10 Hz movers and commands, a map, a path and candidates."""
    grid = np.zeros((10, 20), dtype=np.uint8)
    pub.publish(T.map, m.MapMsg(m.Header(0.0, 1), 20, 10, 0.5, (0.0, 0.0), grid.tobytes(), 1))
    kp = [[0.5, 0.5], [9.0, 4.0]]
    pub.publish(T.path, m.PathMsg(m.Header(0.0, 1), kp, kp, 1, 1))
    traj = np.zeros((2, 3, 2), dtype=np.float32)
    pub.publish(T.candidates, m.Candidates(m.Header(0.0, 1), traj, [1.0, 2.0], [1, 1], 1))
    for i in range(round(seconds * 20)):
        t = i / 20
        pub.publish(T.pose, m.PoseStamped(m.Header(t, i + 1), m.Pose2D(0.5 + 0.05 * i, 0.5, 0.0)))
        pub.publish(T.scan, m.Scan(m.Header(t, i + 1), -0.5, 0.5, 5.0, [1.0, 2.0, 5.0]))
        if i % 2 == 0:
            mover = (m.TrackedObstacle(1, 5.0, 4.0 - 0.1 * i, 0.0, -1.0, 0.3),)
            pub.publish(T.obstacles, m.TrackedObstacles(m.Header(t, i + 1), mover))
            pub.publish(T.cmd_vel, m.Twist(m.Header(t, i + 1), 0.5, 0.0))


def test_the_bus_goes_to_an_rrd_with_every_entity_of_the_view(
    tmp_path: Path, rrd_reader: Any
) -> None:
    network = MemoryNetwork()
    node = make(tmp_path, network)
    node.start()
    assert node.where == str(tmp_path / "run.rrd")
    drive(MemoryBus(network), 2.0)
    node.tick()
    node.close()
    rrd_reader.verify(tmp_path / "run.rrd")
    rows = rrd_reader.entities(tmp_path / "run.rrd")
    for entity in (
        "/world/map",
        "/world/path",
        "/world/path/key_points",
        "/world/robot",
        "/world/robot/heading",
        "/world/scan",
        "/world/obstacles",
        "/world/obstacles/trails",
        "/world/candidates",
        "/world/candidates/best",
        "/plots/v",
        "/plots/w",
        "/plots/loop_latency_ms",
    ):
        assert entity in rows, (entity, sorted(rows))
    # 40 poses at 20 Hz, throttled to one per 0.05 s of stamps: all of them; 40 scans to 10 Hz
    assert rows["/world/robot"] == 40
    assert rows["/world/scan"] == 20
    assert node.queue.counts.throttled == 20
    assert node.queue.counts.dropped == 0


def test_a_full_queue_drops_the_oldest_and_counts_what_it_dropped(tmp_path: Path) -> None:
    network = MemoryNetwork()
    node = make(tmp_path, network, queue=10, throttle=ThrottleConfig(pose=0.0, scan=0.0))
    node.start()
    drive(MemoryBus(network), 1.0)  # 3 + 20 + 20 + 10 + 10 messages, nothing logged meanwhile
    assert len(node.queue) == 10
    assert node.queue.counts.dropped == 63 - 10
    node.close()


def test_without_rerun_sdk_the_sink_says_so_once_and_stays_up(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)  # `import rerun` raises ImportError
    monkeypatch.delitem(sys.modules, "services.rerun_sink.rr_log", raising=False)
    monkeypatch.delattr(services.rerun_sink, "rr_log", raising=False)
    network = MemoryNetwork()
    node = make(tmp_path, network)
    with caplog.at_level(logging.WARNING, logger="zennav.test.rerun_sink"):
        node.start()
        drive(MemoryBus(network), 0.5)
        for _ in range(3):
            node.tick()
        node.close()
    assert [r.getMessage() for r in caplog.records] == [NO_RERUN]
    assert node.waiting_for() == []  # ready: the stack does not wait for a viewer
    assert node.detail == "idle: rerun-sdk is not installed"
    assert len(node.queue) == 0  # nothing subscribed, nothing held
    assert not (tmp_path / "run.rrd").exists()


def test_a_served_viewer_nobody_watches_never_holds_the_sink_up(tmp_path: Path) -> None:
    from common.stack import free_port_base

    port = free_port_base(1)
    network = MemoryNetwork()
    node = make(tmp_path, network, sink="serve", grpc_port=port, memory_limit="8MB")
    node.start()
    assert node.where == f"rerun+http://127.0.0.1:{port}/proxy"  # loopback unless told
    for _ in range(5):  # 10 s of the drive, no viewer connected, a small server buffer
        drive(MemoryBus(network), 2.0)
        while node.drain(node.cfg.batch):
            pass
    node.close()
    assert node.queue.counts.dropped == 0  # the sink kept up: nothing waited on a viewer
    assert node.logged > 300


def test_a_served_viewer_whose_port_is_taken_is_an_error_not_a_quiet_rrd(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        node = make(tmp_path, MemoryNetwork(), sink="serve", grpc_port=port, memory_limit="8MB")
        with pytest.raises(SinkFailed, match=f"cannot start the serve sink: .*{port}"):
            node.start()
    assert not (tmp_path / "run.rrd").exists()  # no fallback file in the viewer's place
