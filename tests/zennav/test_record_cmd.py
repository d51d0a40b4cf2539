"""`zennav record`: joins a stack's mesh (--connect), records until Ctrl-C or --duration, and
finishes the file; bad arguments are one line, exit 2."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Channel
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader

from common.bus import ZenohBus
from common.kinematics import RobotParams
from common.messages import Header, Pose2D, PoseStamped, Twist
from common.stack import endpoint, free_port_base
from common.topics import Topics
from zennav.record_cmd import stack_robot
from zennav.status_cmd import write_runtime

REPO_ROOT = Path(__file__).resolve().parents[2]
ZENNAV_RECORD = [sys.executable, "-m", "zennav", "record"]
TIMEOUT = 60.0  # [s] start-up on a loaded machine


def wait_for_subscriber(bus: ZenohBus, key: str, proc: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not bus.has_subscribers(key):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "zennav record never subscribed"
        time.sleep(0.05)


def test_record_until_ctrl_c_over_the_mesh(tmp_path: Path) -> None:
    t = Topics("rec-cmd")
    ep = endpoint(free_port_base(1))
    out = tmp_path / "r.mcap"
    with ZenohBus.open([ep], []) as bus:
        proc = subprocess.Popen(
            [
                *ZENNAV_RECORD,
                "--robot",
                t.robot,
                "--connect",
                ep,
                "--keys",
                t.pose,
                "--out",
                str(out),
            ],
            cwd=REPO_ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            wait_for_subscriber(bus, t.pose, proc)
            for seq in range(1, 21):
                bus.publish(t.pose, PoseStamped(Header(0.1 * seq, seq), Pose2D(seq, 0, 0)))
                bus.publish(t.cmd_vel, Twist(Header(0.1 * seq, seq), 0.1, 0.0))  # not --keys
            deadline = time.monotonic() + TIMEOUT
            while on_disk(out) < 20:  # all 20 received and flushed (every second)
                assert time.monotonic() < deadline
                time.sleep(0.1)
            proc.send_signal(signal.SIGINT)
            stdout, stderr = proc.communicate(timeout=TIMEOUT)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 0, stderr
    assert stdout.strip() == str(out)
    assert f"recording {t.pose} to {out}" in stderr
    with out.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None  # finished
        got = [(ch.topic, m.sequence) for _, ch, m in reader.iter_messages()]
    assert [s for topic, s in got if topic == "pose"] == list(range(1, 21))
    assert {topic for topic, _ in got} == {"pose", "view/pose", "view/tf", "view/robot"}


def on_disk(path: Path) -> int:
    """Pose messages already in ``path`` while it is written (flushed every second): the
    complete chunks, read as a stream up to the unfinished end."""
    n = 0
    if not path.is_file():
        return 0
    topics: dict[int, str] = {}
    with path.open("rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, McapMessage):
                    n += topics.get(record.channel_id) == "pose"
        except Exception:  # the unfinished tail
            pass
    return n


def test_record_refuses_bad_arguments(tmp_path: Path) -> None:
    for args, words in (
        (["--duration", "0"], "--duration must be finite and > 0 s"),
        (["--out", str(tmp_path / "x.bag"), "--connect", "tcp/127.0.0.1:1"], "out must name"),
        (["--robot", "a/b"], "robot name must match"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "zennav", "record", *args],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
            check=False,
        )
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1, lines
        assert words in lines[0], lines[0]


def test_the_recorders_node_gets_the_robot_of_the_stack_in_use(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "run"))
    cfg = tmp_path / "wide.yaml"
    cfg.write_text("services: [recorder]\ntime_base: wall\nrobot: {radius: 0.45}\nrecorder: {}\n")
    assert stack_robot("rec-robot", None) == RobotParams()  # no stack running: the defaults
    assert stack_robot("rec-robot", cfg).radius == 0.45  # --config
    runtime = write_runtime("rec-robot", ["tcp/127.0.0.1:9"], cfg)  # a running zennav up's
    assert runtime is not None
    assert stack_robot("rec-robot", None).radius == 0.45
