"""`zennav up --check` on a copied config: the missing file named, with the rule for paths."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_a_copied_config_names_the_missing_file_and_the_rule(tmp_path: Path) -> None:
    copy = tmp_path / "stack.yaml"
    shutil.copy(ROOT / "configs" / "stack.yaml", copy)
    r = subprocess.run(
        [sys.executable, "-m", "zennav", "up", "--config", str(copy), "--check"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 2
    missing = tmp_path / ".." / "maps" / "paper_fusion.yaml"
    assert r.stderr == (
        f"zennav: error: {copy}: map_server.map: '../maps/paper_fusion.yaml' "
        f"is {missing}, which does not exist (paths in a config are relative to the config "
        f"file's folder, {tmp_path})\n"
    )
