"""rr_log.viewer_path: a spawned viewer is found next to this interpreter, venv activated or not."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

pytest.importorskip("rerun")

from services.rerun_sink.rr_log import viewer_path

SCRIPTS = str(Path(sys.executable).parent)
HAS_VIEWER = (Path(SCRIPTS) / "rerun").is_file()


@pytest.mark.skipif(not HAS_VIEWER, reason="rerun-sdk's viewer is not installed beside python")
def test_the_interpreters_scripts_come_first_when_the_viewer_is_there() -> None:
    assert viewer_path("/usr/bin:/bin") == os.pathsep.join([SCRIPTS, "/usr/bin:/bin"])
    assert viewer_path("") == SCRIPTS
    # already there: unchanged
    already = os.pathsep.join(["/usr/bin", SCRIPTS])
    assert viewer_path(already) == already
