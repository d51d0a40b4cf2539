"""docker-compose.secure.yml and configs/compose-secure.yaml: the compose stack under the
secure profile. `make compose-test` runs it in containers (its secure+kill run); these checks
need no docker (the last one runs the override's commands and the compose test's supervisor as
plain processes, with keys made in tmp_path)."""

from __future__ import annotations

import dataclasses
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml

from common.security import SecurityConfig
from common.stack import endpoint, free_port_base, load_stack
from zennav.security import make_keys

REPO_ROOT = Path(__file__).resolve().parents[2]
BASE = REPO_ROOT / "docker-compose.yml"
SECURE = REPO_ROOT / "docker-compose.secure.yml"
CONFIG = REPO_ROOT / "configs" / "compose.yaml"
SECURE_CONFIG = REPO_ROOT / "configs" / "compose-secure.yaml"
SECURE_IN_IMAGE = "/opt/zennav/configs/compose-secure.yaml"
SCRIPT = REPO_ROOT / "scripts" / "compose_test.sh"


def services(path: Path) -> dict[str, Any]:
    doc = yaml.safe_load(path.read_text())
    assert isinstance(doc, dict)
    return dict(doc["services"])


def shell(name: str) -> str:
    return (
        f"zennav security --config={SECURE_IN_IMAGE} {name} >/dev/null && "
        f"exec python -m services.{name} --config={SECURE_IN_IMAGE}"
    )


def test_the_override_runs_every_service_of_the_base_with_its_keys() -> None:
    base, secure = services(BASE), services(SECURE)
    assert tuple(secure) == tuple(base)
    for name, svc in secure.items():
        assert set(svc) == {"volumes", "command"}, name
        assert svc["volumes"] == ["./build/keys:/keys"], name
        assert svc["command"] == ["sh", "-c", shell(name)], name


def test_the_secure_compose_config_is_the_compose_config_over_tls() -> None:
    plain, secure = load_stack(CONFIG), load_stack(SECURE_CONFIG)
    assert secure.config.security == SecurityConfig(enabled=True, dir="/keys")
    tls = {n: e.replace("tcp/", "tls/") for n, e in plain.config.endpoints.items()}
    assert secure.config.endpoints == tls
    assert dataclasses.replace(
        secure.config, security=SecurityConfig(), endpoints={}
    ) == dataclasses.replace(plain.config, endpoints={})
    assert {n: dict(s) for n, s in secure.sections.items()} == {
        n: dict(s) for n, s in plain.sections.items()
    }
    text = SCRIPT.read_text()
    assert "CONFIG_IN_IMAGE=/opt/zennav/configs/compose-secure.yaml" in text
    assert '-f "$ROOT/docker-compose.secure.yml"' in text


def test_the_override_commands_drive_the_secure_stack_to_a_goal(tmp_path: Path) -> None:
    """The override's commands as plain processes, on a copy of the secure compose config
    with free ports, keys in tmp_path, a 3x sim and a goal near the start; the compose
    test's supervisor writes its own Zenoh config and joins as `up`."""
    body = SCRIPT.read_text().split("<<'PY'\n", 1)[1].split("\nPY\n", 1)[0]
    doc = yaml.safe_load(SECURE_CONFIG.read_text())
    names = list(doc["endpoints"])
    base = free_port_base(len(names))
    doc["namespace"] = "compose-secure-itest"
    doc["endpoints"] = {n: endpoint(base + i, scheme="tls") for i, n in enumerate(names)}
    doc["security"] = {"enabled": True, "dir": str(tmp_path / "keys")}
    doc["map_server"] = {"map": str((SECURE_CONFIG.parent / doc["map_server"]["map"]).resolve())}
    scenario = str((SECURE_CONFIG.parent / doc["world_sim"]["scenario"]).resolve())
    doc["world_sim"] = {"scenario": scenario, "speedup": 3.0}
    doc["rerun_sink"] = {"rrd": str(tmp_path / "rerun_sink.rrd")}
    doc["recorder"] = {"out": str(tmp_path / "recording.mcap")}
    doc["goal"] = [4.5, 1.5]  # 3 m east of the start, in the open
    cfg = tmp_path / "compose-secure.yaml"
    cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
    make_keys(tmp_path / "keys", names)
    zennav = f"{shlex.quote(sys.executable)} -m zennav"
    python = shlex.quote(sys.executable)
    procs: list[subprocess.Popen[bytes]] = []
    logs = []
    try:
        for name, svc in services(SECURE).items():
            command = svc["command"][2].replace(SECURE_IN_IMAGE, str(cfg))
            command = command.replace("zennav security", f"{zennav} security")
            command = command.replace("exec python", f"exec {python}")
            log = (tmp_path / f"{name}.log").open("wb")
            logs.append(log)
            procs.append(
                subprocess.Popen(
                    ["sh", "-c", command],
                    cwd=REPO_ROOT,
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=log,
                )
            )
        r = subprocess.run(
            [sys.executable, "-", str(cfg), "60", "60"],
            input=body,
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=150.0,
            check=False,
        )
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(10.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for log in logs:
            log.close()
    assert r.returncode == 0, r.stderr[-3000:]
    assert "the robot reached the goal" in r.stderr
    for name in names:
        assert (tmp_path / "keys" / "zenoh" / f"{name}.json5").is_file(), name
    log = (tmp_path / "world_sim.log").read_text()
    assert "up: listen tls/127.0.0.1:" in log
