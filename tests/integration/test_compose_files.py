"""docker-compose.yml, Dockerfile and configs/compose.yaml agree with `zennav up` (static).

`make compose-test` runs the stack in containers for real; these checks need no docker.
"""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
from pathlib import Path
from typing import Any

import yaml

from zennav.stack_config import DEFAULT_SERVICES, load_stack_config, mesh

REPO_ROOT = Path(__file__).resolve().parents[2]
COMPOSE_FILE = REPO_ROOT / "docker-compose.yml"
DOCKERFILE = REPO_ROOT / "Dockerfile"
SCRIPT = REPO_ROOT / "scripts" / "compose_test.sh"
CONFIG_IN_IMAGE = "/opt/zennav/configs/compose.yaml"


def compose() -> dict[str, Any]:
    doc = yaml.safe_load(COMPOSE_FILE.read_text())
    assert isinstance(doc, dict)
    return doc


def options(command: list[str], flag: str) -> list[str]:
    return [a.split("=", 1)[1] for a in command if a.startswith(f"{flag}=")]


def test_compose_keeps_to_what_docker_compose_1_29_and_v2_accept() -> None:
    doc = compose()
    assert "name" not in doc  # compose v2 only
    assert set(doc) <= {"services", "x-zennav"}
    keys = {"image", "build", "network_mode", "restart", "stop_grace_period", "command"}
    for svc in doc["services"].values():
        assert set(svc) <= keys


def test_one_compose_service_per_service_with_the_names_of_zennav_up() -> None:
    services = compose()["services"]
    assert tuple(services) == DEFAULT_SERVICES
    assert load_stack_config(REPO_ROOT / "configs" / "compose.yaml").config.services == tuple(
        services
    )
    images = {svc["image"] for svc in services.values()}
    assert images == {"${ZENNAV_IMAGE:-zennav:latest}"}  # one image
    for name, svc in services.items():
        assert svc["network_mode"] == "host"
        assert svc["build"]["args"]["BASE_IMAGE"] == "${ZENNAV_BASE_IMAGE:-python:3.11-slim}"
        assert svc["command"][:3] == ["python", "-m", f"services.{name}"], name
        assert options(svc["command"], "--config") == [CONFIG_IN_IMAGE]


def test_the_containers_are_wired_as_the_mesh_of_the_compose_config() -> None:
    cfg = load_stack_config(REPO_ROOT / "configs" / "compose.yaml").config
    assert cfg.ports_base != 0  # containers find each other by fixed ports
    wiring = mesh(cfg.ports_base, cfg.services)
    for name, svc in compose()["services"].items():
        listen, connect = wiring[name]
        assert options(svc["command"], "--listen") == listen, name
        assert sorted(options(svc["command"], "--connect")) == sorted(connect), name
        assert all(ep.startswith("tcp/127.0.0.1:") for ep in listen + connect)


def test_the_compose_config_is_the_stack_config_with_fixed_ports() -> None:
    stack = load_stack_config(REPO_ROOT / "configs" / "stack.yaml")
    boxed = load_stack_config(REPO_ROOT / "configs" / "compose.yaml")
    assert dataclasses.replace(boxed.config, ports_base=0) == stack.config
    assert boxed.scenario_path.resolve() == stack.scenario_path.resolve()
    assert boxed.scenario_path.is_file()


def test_the_dockerfile_takes_its_base_image_as_an_argument_and_installs_offline() -> None:
    text = DOCKERFILE.read_text()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    first_from = next(i for i, ln in enumerate(lines) if ln.startswith("FROM "))
    assert "ARG BASE_IMAGE=python:3.11-slim" in lines[:first_from]
    froms = [ln for ln in lines if ln.startswith("FROM ")]
    assert froms
    assert all(ln.split()[1] == "${BASE_IMAGE}" for ln in froms)
    joined = text.replace("\\\n", " ").splitlines()  # continuation lines as one
    installs = [ln for ln in joined if "pip install" in ln]
    assert installs
    assert all("--no-index" in ln for ln in installs)
    assert "COPY build/wheelhouse/" in text
    # the compose command's config and the scenario it names are in the image
    assert "COPY configs/ /opt/zennav/configs/" in text
    assert "COPY zennav/scenarios/ /opt/zennav/zennav/scenarios/" in text


def test_the_build_context_holds_only_what_the_dockerfile_copies() -> None:
    rules = (REPO_ROOT / ".dockerignore").read_text().split()
    assert rules[rules.index("*") :][:1] == ["*"]
    for kept in ("!build/wheelhouse/", "!configs/", "!zennav/scenarios/"):
        assert kept in rules


def test_make_compose_test_runs_the_script() -> None:
    makefile = (REPO_ROOT / "Makefile").read_text()
    assert re.search(r"^compose-test: \$\(STAMP\)\n\t.*scripts/compose_test\.sh$", makefile, re.M)
    assert os.access(SCRIPT, os.X_OK)
    r = subprocess.run(["bash", "-n", str(SCRIPT)], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr


def test_ci_runs_compose_test_after_make_test() -> None:
    text = (REPO_ROOT / ".ci" / "run").read_text()
    assert text.index("make test") < text.index("make compose-test")


def test_the_supervisor_script_imports_what_exists() -> None:
    """compose_test.sh runs an inline Python supervisor inside the image; the suite never
    executes it, so at least check that it compiles and that every name it imports exists."""
    import ast
    import importlib

    text = SCRIPT.read_text()
    body = text.split("<<'PY'\n", 1)[1].split("\nPY\n", 1)[0]
    tree = ast.parse(body)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            module = importlib.import_module(node.module)
            for alias in node.names:
                assert hasattr(module, alias.name), f"{node.module}.{alias.name}"
