"""Shared fixtures."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

# The benchmark data lives in a ``shared`` folder beside the checkout, never inside it.
REPO_ROOT = Path(__file__).resolve().parents[1]
MOVINGAI_DIR = REPO_ROOT / ".." / "shared" / "benchmarks" / "movingai" / "maps"


@pytest.fixture(scope="session")
def movingai_dir() -> Path:
    """The Moving AI benchmark maps and scenarios; skips the test if they are absent."""
    path = MOVINGAI_DIR.resolve()
    if not path.is_dir():
        pytest.skip(f"Moving AI benchmarks not found at {path} (expected ../shared/benchmarks)")
    return path


class RrdReader:
    """An .rrd read back with the `rerun` command that comes with rerun-sdk."""

    def __init__(self, exe: str) -> None:
        self.exe = exe

    def verify(self, rrd: Path) -> None:
        """`rerun rrd verify` passes."""
        r = subprocess.run(
            [self.exe, "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120
        )
        assert r.returncode == 0, r.stdout + r.stderr

    def entities(self, rrd: Path) -> dict[str, int]:
        """Entity path -> rows logged, from `rerun rrd print` (the blueprint's left out)."""
        r = subprocess.run(
            [self.exe, "rrd", "print", str(rrd)], capture_output=True, text=True, timeout=120
        )
        assert r.returncode == 0, r.stderr
        rows: dict[str, int] = {}
        for line in r.stdout.splitlines():
            m = re.search(r"with (\d+) rows .* - (/\S+) - data columns", line)
            if m and m.group(2).startswith(("/world", "/plots")):
                rows[m.group(2)] = rows.get(m.group(2), 0) + int(m.group(1))
        return rows


@pytest.fixture(scope="session")
def rrd_reader() -> RrdReader:
    """Skips the test without rerun-sdk's `rerun` command."""
    exe = Path(sys.executable).parent / "rerun"
    found = str(exe) if exe.exists() else shutil.which("rerun")
    if found is None:
        pytest.skip("the rerun command (rerun-sdk) is not installed")
    return RrdReader(found)
