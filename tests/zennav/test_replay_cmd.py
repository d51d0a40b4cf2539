"""`zennav replay FILE`: a recording republished with its timing and its payloads.

A recording is replayed and recorded again: the payloads are the very bytes the publishers
sent (the codec's), in order, and each message comes at its recorded time since the first
(scaled by --rate) within 5 ms. Timing on a loaded 2-core machine: a replay runs --loop, and
the test passes on the first whole loop within 5 ms (at most eight loops); every wait is a
predicate with a deadline.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from common import messages as m
from common.bus import MemoryBus, ZenohBus
from common.codec import decode, encode
from common.stack import endpoint, free_port_base
from common.topics import Topics
from services.recorder.mcap_file import RecordingWriter
from zennav.recording import read_recording
from zennav.replay_cmd import key_filter, play, rekey, schedule

T = Topics("robot0")
REPO_ROOT = Path(__file__).resolve().parents[2]
TOLERANCE = 0.005  # [s] the bound on a replayed message's time
N_POSES = 30


def drive(path: Path, split: bool = False) -> list[tuple[str, m.Message, float]]:
    """Poses at an irregular ~20 Hz, commands after each, a scan every third, a path: 1.5 s.
    ``split``: two files, split in the middle."""
    rng = np.random.default_rng(3)
    sent: list[tuple[str, m.Message, float]] = []
    t = 10.0
    kp = np.array([[0.0, 0.0], [5.0, 1.0]])
    sent.append((T.path, m.PathMsg(m.Header(t, 1), kp, kp, 2, 9), t))
    for i in range(N_POSES):
        t += 0.03 + 0.04 * float(rng.random())
        sent.append((T.pose, m.PoseStamped(m.Header(t, i + 1), m.Pose2D(0.1 * i, 0.5, 0.2)), t))
        cmd = m.Twist(m.Header(t, i + 1), 0.5, -0.1 * i)
        sent.append((T.cmd_vel, cmd, t + 0.002))
        if i % 3 == 0:
            ranges = rng.uniform(0.5, 5.0, 90).astype(np.float32)
            sent.append(
                (T.scan, m.Scan(m.Header(t, i // 3 + 1), -1.5, 1 / 30, 5.0, ranges), t + 0.004)
            )
    files = [path.with_name(f"{path.stem}_{k:04d}.mcap") for k in (0, 1)]
    half = len(sent) // 2
    parts = [sent[:half], sent[half:]] if split else [sent]
    for f, part in zip(files if split else [path], parts, strict=True):
        with RecordingWriter(f) as w:
            for key, msg, at in part:
                spec = T.spec_of(key)
                assert spec is not None
                w.write(spec.name, key, msg, at)
    return sent


def within(times: list[float], want: list[float], rate: float) -> float:
    """The largest error [s] of the arrival times against ``want`` (recorded times scaled by
    ``rate``), up to one constant offset (the median's: when the replay began is no error)."""
    d = np.array(times) - np.array(want) / rate
    return float(np.abs(d - np.median(d)).max())


def test_schedule_rekey_and_key_filters() -> None:
    assert rekey("zennav/robot0/pose", "rover7") == "zennav/rover7/pose"
    assert rekey("zennav/robot0/status/x", None) == "zennav/robot0/status/x"
    ke = key_filter("zennav/robot0/*")  # one chunk: not status/<name>
    assert ke is not None
    assert ke("pose", T.pose)
    assert ke("scan", T.scan)
    assert ke("sim_outcome", T.sim_outcome)  # its key is its name: one chunk
    assert not ke("status/x", T.status("x"))
    names = key_filter("pose, cmd_vel")
    assert names is not None
    assert names("pose", T.pose)
    assert not names("scan", T.scan)
    assert key_filter(None) is None


def test_a_replay_in_process_has_the_payloads_and_the_timing(tmp_path: Path) -> None:
    sent = drive(tmp_path / "run.mcap", split=True)
    records = list(read_recording(tmp_path / "run_0000.mcap"))
    assert [(r.key, r.msg) for r in records] == [(k, msg) for k, msg, _ in sent]
    assert next(d for d, _ in schedule(records, 2.0)) == 0.0
    bus = MemoryBus()
    got: list[tuple[str, bytes, float]] = []
    bus.transport.declare_subscriber(
        "zennav/robot0/**", lambda key, payload: got.append((key, bytes(payload), time.monotonic()))
    )
    best = float("inf")
    for rate in (1.0, 4.0):
        for _attempt in range(8):  # a loaded machine may preempt a run: the first good one
            got.clear()
            stats = play(records, bus.publish_raw, rate, threading.Event())
            assert stats.sent == len(sent)
            assert [(k, p) for k, p, _ in got] == [(k, encode(msg)) for k, msg, _ in sent]
            best = within([t for *_, t in got], [at for *_, at in sent], rate)
            if best <= TOLERANCE:
                break
        assert best <= TOLERANCE, f"rate {rate}: {best * 1e3:.1f} ms off in every attempt"
        # the replay recorded again as the recorder writes it: the same file contents
        again = tmp_path / f"again-{rate:g}.mcap"
        with RecordingWriter(again) as w:
            for key, payload, at in got:
                spec = T.spec_of(key)
                assert spec is not None
                w.write(spec.name, key, decode(spec.type, payload), at)
        back = list(read_recording(again))
        assert [(r.key, r.data, r.sequence) for r in back] == [
            (r.key, r.data, r.sequence) for r in records
        ]
        error = within([b.log_time / 1e9 for b in back], [r.log_time / 1e9 for r in records], rate)
        assert error <= TOLERANCE


def test_zennav_replay_over_zenoh_republishes_the_original_bytes_in_time(tmp_path: Path) -> None:
    sent = drive(tmp_path / "run.mcap")
    n = len(sent)
    base = free_port_base(1)
    ep = endpoint(base)
    cond = threading.Condition()
    got: list[tuple[str, bytes, float]] = []

    def on_payload(key: str, payload: bytes) -> None:
        with cond:
            got.append((key, bytes(payload), time.monotonic()))
            cond.notify_all()

    rate = 2.0
    with ZenohBus.open([ep], []) as bus:
        bus.transport.declare_subscriber("zennav/robot0/**", on_payload)
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "zennav",
                "replay",
                str(tmp_path / "run.mcap"),
                "--connect",
                ep,
                "--rate",
                str(rate),
                "--loop",
                "--wait",
                "30",
            ],
            cwd=REPO_ROOT,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        errors: list[float] = []

        def loops_done() -> bool:
            return len(got) >= n * (len(errors) + 1)

        try:
            deadline = time.monotonic() + 90.0
            while len(errors) < 8 and (not errors or min(errors) > TOLERANCE):
                with cond:
                    while not loops_done():
                        assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
                        left = deadline - time.monotonic()
                        assert left > 0, f"{len(got)} of {n} messages heard"
                        cond.wait(min(left, 0.2))
                    k = len(errors)
                    loop = got[k * n : (k + 1) * n]
                assert [(key, p) for key, p, _ in loop] == [(key, encode(m)) for key, m, _ in sent]
                errors.append(within([t for *_, t in loop], [at for *_, at in sent], rate))
        finally:
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=30)
        assert min(errors) <= TOLERANCE, f"{[round(e * 1e3, 1) for e in errors]} ms"
        assert "messages replayed" in err.decode()


def test_replay_without_a_stack_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from zennav.cli import main

    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "runtime"))
    drive(tmp_path / "run.mcap")
    assert main(["replay", str(tmp_path / "run.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "zennav: error: no stack to replay into: start one (zennav up) or pass --connect/--listen"
    ]
    assert main(["replay", str(tmp_path / "missing.mcap"), "--connect", "tcp/127.0.0.1:1"]) == 2
    assert "no such file" in capsys.readouterr().err
