"""Stopping a benchmark's child process."""

from __future__ import annotations

import contextlib
import signal
import subprocess


def stop(proc: subprocess.Popen[bytes], grace: float = 5.0) -> None:
    """SIGTERM ``proc`` if it still runs, wait ``grace`` [s] for it, then SIGKILL it."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(grace)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
