"""Shared fixtures."""

from __future__ import annotations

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
