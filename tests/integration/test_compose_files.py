"""docker-compose.yml, Dockerfile and configs/compose.yaml agree with `zennav up`.

`make compose-test` runs the stack in containers for real; these checks need no docker (the
last one runs the compose commands and the inline supervisor as plain processes).
"""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml

from common.stack import UP, endpoint, free_port_base, load_stack, mesh
from zennav.registry import BY_NAME, EXTERNAL, SPECS

REPO_ROOT = Path(__file__).resolve().parents[2]
COMPOSE_FILE = REPO_ROOT / "docker-compose.yml"
DOCKERFILE = REPO_ROOT / "Dockerfile"
SCRIPT = REPO_ROOT / "scripts" / "compose_test.sh"
CONFIG_IN_IMAGE = "/opt/zennav/configs/compose.yaml"
COMPOSE_CONFIG = REPO_ROOT / "configs" / "compose.yaml"
# The compose stack is the simulated robot's; a vehicle's services (the MAVLink bridge)
# need a vehicle and run from a vehicle's config instead.
VEHICLE_ONLY = {"mavlink_bridge"}
SIM_SERVICES = tuple(s.name for s in SPECS if s.name not in VEHICLE_ONLY)
STACK_CONFIG = REPO_ROOT / "configs" / "stack.yaml"
FIRST_PORT = 7447  # the supervisor's ("up"); then each service's, in the registry's order
PORTS = {name: FIRST_PORT + i for i, name in enumerate((UP, *SIM_SERVICES))}
RECORDINGS_IN_IMAGE = "/recordings"  # the recorder's out, a volume on the host's build/recordings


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
    # the observers' files (the recordings, the .rrd) go to the host
    mounts = {s.name for s in SPECS if s.role == "observer"}
    assert mounts == {"recorder", "rerun_sink"}
    for name, svc in doc["services"].items():
        assert set(svc) <= keys | ({"volumes"} if name in mounts else set())


def test_one_compose_service_per_service_with_the_names_of_zennav_up() -> None:
    services = compose()["services"]
    assert tuple(services) == SIM_SERVICES
    assert load_stack(COMPOSE_CONFIG).config.services == tuple(services)
    images = {svc["image"] for svc in services.values()}
    assert images == {"${ZENNAV_IMAGE:-zennav:latest}"}  # one image
    for name, svc in services.items():
        assert svc["network_mode"] == "host"
        assert svc["build"]["args"]["BASE_IMAGE"] == "${ZENNAV_BASE_IMAGE:-python:3.11-slim}"
        # a container is the service and its config, nothing else: the endpoints are in it
        assert svc["command"] == [
            "python",
            "-m",
            f"services.{name}",
            f"--config={CONFIG_IN_IMAGE}",
        ], name


def test_the_compose_stack_is_every_service_of_the_registry_a_simulated_robot_runs() -> None:
    """Checked against the specs (zennav/registry.py): the robot's loop is closed within the
    compose stack, every topic a service there consumes is produced there (or sent by the
    operator), and only a vehicle's services are left out."""
    services = tuple(compose()["services"])
    assert all(name in BY_NAME for name in services)
    assert set(BY_NAME) - set(services) == VEHICLE_ONLY
    made = {t for name in services for t in BY_NAME[name].outputs}
    for name in services:
        # the vehicle's status comes from a bridge: keypoint_manager follows one if it runs
        missing = set(BY_NAME[name].inputs) - made - set(EXTERNAL) - {"vehicle", "status"}
        assert not missing, (name, missing)
    assert "vehicle" in BY_NAME["mavlink_bridge"].outputs


def test_the_compose_config_gives_every_service_its_fixed_loopback_endpoint() -> None:
    cfg = load_stack(COMPOSE_CONFIG).config
    assert cfg.endpoints == {name: f"tcp/127.0.0.1:{port}" for name, port in PORTS.items()}
    assert cfg.stack_services == cfg.services  # nothing remote: all containers on this host
    text = SCRIPT.read_text()
    ports = re.search(r"^PORTS=\(([\d ]+)\)$", text, re.M)
    assert ports is not None
    assert sorted(int(p) for p in ports.group(1).split()) == sorted(PORTS.values())
    for name in compose()["services"]:
        listen, connect = mesh(cfg.endpoints, name)  # what each container opens
        assert listen == [f"tcp/127.0.0.1:{PORTS[name]}"], name
        assert sorted(connect) == sorted(
            f"tcp/127.0.0.1:{p}" for n, p in PORTS.items() if n != name
        ), name
    # the supervisor (up) listens on its own endpoint: every service connects to it
    assert mesh(cfg.endpoints, UP)[0] == [f"tcp/127.0.0.1:{PORTS[UP]}"]


def test_the_compose_config_is_the_stack_config_with_explicit_endpoints() -> None:
    stack = load_stack(STACK_CONFIG)
    boxed = load_stack(COMPOSE_CONFIG)
    assert dataclasses.replace(boxed.config, endpoints={}) == stack.config
    # the same sections, but the recorder writes into its volume
    sections = {n: dict(s) for n, s in boxed.sections.items()}
    out = sections["recorder"].pop("out")
    assert out.startswith(f"{RECORDINGS_IN_IMAGE}/")
    # and the world keeps its checkpoint in the container's own files (`zennav up` gives it one)
    assert sections["world_sim"].pop("checkpoint") == "/tmp/world_sim.checkpoint.json"
    assert sections == {n: dict(s) for n, s in stack.sections.items()}
    assert compose()["services"]["recorder"]["volumes"] == [
        f"./build/recordings:{RECORDINGS_IN_IMAGE}"
    ]
    scenario = boxed.sections["world_sim"]["scenario"]
    assert boxed.resolve(scenario).is_file()
    # the scenario the config names is where the image puts it, relative to the config
    in_image = Path(CONFIG_IN_IMAGE).parent / scenario
    assert os.path.normpath(in_image).startswith("/opt/zennav/zennav/scenarios/")
    # and so is the map file map_server serves (the scenario's known map)
    served = boxed.sections["map_server"]["map"]
    assert boxed.resolve(served).is_file()
    assert os.path.normpath(Path(CONFIG_IN_IMAGE).parent / served).startswith("/opt/zennav/maps/")


def test_the_compose_config_validates_as_zennav_up_does() -> None:
    from zennav.up_cmd import validate

    plan = validate(load_stack(COMPOSE_CONFIG))
    assert set(plan.sections) == set(SIM_SERVICES)
    assert plan.goal is not None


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
    assert "COPY maps/ /opt/zennav/maps/" in text  # the map files the configs' map_server serves
    # the default stack config where the installed package looks for it (as in a checkout)
    assert re.search(r"RUN ln -s /opt/zennav/configs \\\n.*zennav\.__file__.*/configs\"", text)


def test_the_build_context_holds_only_what_the_dockerfile_copies() -> None:
    rules = (REPO_ROOT / ".dockerignore").read_text().split()
    assert rules[rules.index("*") :][:1] == ["*"]
    # every COPY from the build context (not from another stage) is let back in
    sources = [
        line.split()[1]
        for line in DOCKERFILE.read_text().splitlines()
        if line.startswith("COPY ") and not line.startswith("COPY --from")
    ]
    assert "maps/" in sources
    kept = {r[1:] for r in rules if r.startswith("!")}
    assert set(sources) == kept, f"the Dockerfile copies {sources}, .dockerignore keeps {kept}"


def test_make_compose_test_runs_the_script() -> None:
    makefile = (REPO_ROOT / "Makefile").read_text()
    rule = r"^compose-test: \$\(STAMP\)\n\t.*scripts/compose_test\.sh (.*)$"
    runs = re.search(rule, makefile, re.M)
    assert runs is not None
    # plain, then the restart policy under kills, then the secure profile (with the kills)
    assert runs.group(1).split() == ["plain", "plain+kill", "secure+kill"]
    assert os.access(SCRIPT, os.X_OK)
    r = subprocess.run(["bash", "-n", str(SCRIPT)], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    # a run it does not know: one line, exit 2, before any docker
    r = subprocess.run([str(SCRIPT), "plain", "kill"], capture_output=True, text=True, check=False)
    assert (r.returncode, r.stdout) == (2, "")
    assert r.stderr == (
        "compose-test: unknown run 'kill' (plain, secure, plain+kill or secure+kill)\n"
    )


def test_a_kill_run_crashes_the_service_so_that_compose_restarts_it() -> None:
    """`docker kill` counts as a manual stop, which no restart policy restarts: the script
    SIGKILLs the container's main process from the host, as a crash would (exit 137)."""
    assert all(svc["restart"] == "on-failure" for svc in compose()["services"].values())
    text = SCRIPT.read_text()
    assert "docker kill" not in text.replace("never `docker kill`", "")
    assert 'kill -KILL "$pid"' in text
    assert "docker inspect -f '{{.State.Pid}}'" in text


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


def test_the_supervisor_script_drives_the_compose_services_to_a_goal(tmp_path: Path) -> None:
    """The inline supervisor against the compose commands run as plain processes (no docker),
    on a copy of the compose config with free ports, a 3x sim and a goal near the start."""
    text = SCRIPT.read_text()
    body = text.split("<<'PY'\n", 1)[1].split("\nPY\n", 1)[0]
    doc = yaml.safe_load(COMPOSE_CONFIG.read_text())
    base = free_port_base(len(PORTS))
    doc["namespace"] = "compose-itest"
    doc["endpoints"] = {name: endpoint(base + i) for i, name in enumerate(PORTS)}
    scenario = str((COMPOSE_CONFIG.parent / doc["world_sim"]["scenario"]).resolve())
    doc["map_server"] = {"map": str((COMPOSE_CONFIG.parent / doc["map_server"]["map"]).resolve())}
    doc["world_sim"] = {"scenario": scenario, "speedup": 3.0}
    doc["rerun_sink"] = {"rrd": str(tmp_path / "rerun_sink.rrd")}  # not the checkout's out/
    doc["goal"] = [4.5, 1.5]  # 3 m east of the start, in the open
    doc["recorder"] = {"out": str(tmp_path / "recording.mcap")}  # not the container's volume
    cfg = tmp_path / "compose.yaml"
    cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
    procs: list[subprocess.Popen[bytes]] = []
    logs = []
    try:
        for name, svc in compose()["services"].items():
            argv = [a.replace(CONFIG_IN_IMAGE, str(cfg)) for a in svc["command"]]
            log = (tmp_path / f"{name}.log").open("wb")
            logs.append(log)
            procs.append(
                subprocess.Popen(
                    [sys.executable, *argv[1:]],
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
