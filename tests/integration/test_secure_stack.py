"""The whole sim stack under the secure profile: `zennav keys`, then `zennav up --until-goal`
over TLS with mutual authentication, passwords and the access-control list, on loopback."""

from __future__ import annotations

import json
import stat
import subprocess
import sys
from pathlib import Path

import yaml

REPO_ROOT = Path(__file__).resolve().parents[2]
SERVICES = ["map_server", "global_planner", "keypoint_manager", "local_planner", "world_sim"]


def zennav(args: list[str], timeout: float) -> subprocess.CompletedProcess[str]:
    # `zennav up` stops its own children in a finally; the timeout here kills only a hung up.
    return subprocess.run(
        [sys.executable, "-m", "zennav", *args],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_up_reaches_the_goal_under_the_secure_profile(tmp_path: Path) -> None:
    doc = {
        "namespace": "itest-secure",
        "time_base": "sim",
        "services": SERVICES,
        "robot": {},
        "goal": [4.5, 1.5],  # 3 m east of the start, in the open
        "timeout": 60.0,
        "security": {"enabled": True, "dir": "keys"},
        "map_server": {"map": str(REPO_ROOT / "maps" / "paper_fusion.yaml")},
        "global_planner": {},
        "keypoint_manager": {},
        "local_planner": {},
        "world_sim": {
            "scenario": str(REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"),
            "speedup": 3.0,
        },
    }
    cfg = tmp_path / "stack.yaml"
    cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
    keys = zennav(["keys", "--out", str(tmp_path / "keys"), "--config", str(cfg)], 60.0)
    assert keys.returncode == 0, keys.stderr
    out = tmp_path / "out"
    r = zennav(["up", "--config", str(cfg), "--until-goal", "--json", "--out", str(out)], 120.0)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["reached"] is True
    assert summary["collisions"] == 0
    for name in SERVICES:
        log = (out / "logs" / f"{name}.log").read_text()
        assert "up: listen tls/127.0.0.1:" in log, name
        generated = tmp_path / "keys" / "zenoh" / f"{name}.json5"
        assert stat.S_IMODE(generated.stat().st_mode) == 0o600
    assert (tmp_path / "keys" / "zenoh" / "up.json5").is_file()
