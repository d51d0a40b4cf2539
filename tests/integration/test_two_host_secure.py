"""The stack split over two hosts (network namespaces, conftest.py) under the secure profile:
TLS with mutual authentication between the hosts, passwords and the access-control list.

As in test_two_host_stack.py, each host has only its own config file and files: here also
the CA's certificate, the passwords and the keys of the identities it runs (never the CA's
key). Each host writes its own Zenoh configs (`zennav security`) and starts its services by
hand; the robot reaches a goal near the start.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml

import common
from common.maps.rosmap import save_ros_map
from common.security import KeyFolder
from sim.scenario import load_scenario

CODE_ROOT = Path(common.__file__).resolve().parents[1]
SCENARIO = CODE_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
ROBOT_SERVICES = ["world_sim", "local_planner"]
COMPUTE_SERVICES = ["map_server", "global_planner", "keypoint_manager"]
PORTS = {"up": 7447, "map_server": 7448, "global_planner": 7449, "keypoint_manager": 7450}
PORTS |= {"local_planner": 7451, "world_sim": 7452}
GOAL = (4.5, 1.5)  # [m] 3 m east of the start, in the open


def child_env() -> dict[str, str]:
    paths = [str(CODE_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}


def write_config(
    folder: Path, services: list[str], sections: dict[str, Any], eps: dict[str, str]
) -> Path:
    doc = {
        "namespace": "robot0",
        "time_base": "sim",
        "services": services,
        "endpoints": eps,
        "robot": {},
        "security": {"enabled": True, "dir": "keys"},
        **sections,
    }
    folder.mkdir(parents=True)
    path = folder / "stack.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def zennav(args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "zennav", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env=child_env(),
    )


def hand_out(made: KeyFolder, to: Path, names: list[str]) -> None:
    """Copy a host its share of the keys: the CA's certificate, the passwords, and the
    certificate and key of each identity it runs, modes kept."""
    folder = KeyFolder(to / "keys")
    folder.root.mkdir(mode=0o700)
    for src, dst in [(made.ca, folder.ca), (made.passwords, folder.passwords)]:
        shutil.copy2(src, dst)
    for n in names:
        shutil.copy2(made.cert(n), folder.cert(n))
        shutil.copy2(made.key(n), folder.key(n))


def test_robot_and_compute_hosts_reach_the_goal_over_tls(two_hosts: Any, tmp_path: Path) -> None:
    robot, compute = two_hosts.a, two_hosts.b
    home = dict.fromkeys(ROBOT_SERVICES, robot) | dict.fromkeys(COMPUTE_SERVICES, compute)
    home["up"] = compute
    eps = {n: home[n].endpoint(p).replace("tcp/", "tls/") for n, p in PORTS.items()}

    robot_dir = tmp_path / "robot"
    robot_cfg = write_config(
        robot_dir,
        ROBOT_SERVICES,
        {"world_sim": {"scenario": "world/scenario.yaml", "speedup": 3.0}, "local_planner": {}},
        eps,
    )
    (robot_dir / "world").mkdir()
    shutil.copy(SCENARIO, robot_dir / "world" / "scenario.yaml")
    compute_dir = tmp_path / "compute"
    compute_cfg = write_config(
        compute_dir,
        COMPUTE_SERVICES,
        {"map_server": {"map": "maps/known.yaml"}, "global_planner": {}, "keypoint_manager": {}},
        eps,
    )
    (compute_dir / "maps").mkdir()
    save_ros_map(load_scenario(SCENARIO).grid, compute_dir / "maps" / "known.yaml")

    # made once, away from both hosts; the certificates name both hosts' addresses
    made = zennav(["keys", "--out", str(tmp_path / "made"), "--config", str(robot_cfg)])
    assert made.returncode == 0, made.stderr
    hand_out(KeyFolder(tmp_path / "made"), robot_dir, ROBOT_SERVICES)
    hand_out(KeyFolder(tmp_path / "made"), compute_dir, [*COMPUTE_SERVICES, "up"])
    for cfg in (robot_cfg, compute_cfg):
        r = zennav(["security", "--config", str(cfg)])
        assert r.returncode == 0, r.stderr
    assert not (robot_dir / "keys" / "zenoh" / "map_server.json5").exists()

    procs = []
    logs = {}
    for name, host in home.items():
        if name == "up":
            continue
        cfg = robot_cfg if host is robot else compute_cfg
        log = (tmp_path / f"{name}.log").open("wb")
        logs[name] = log
        procs.append(
            host.popen(
                [sys.executable, "-m", f"services.{name}", "--config", str(cfg)],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=child_env(),
                cwd=str(tmp_path),
            )
        )
    sender = compute.run(
        [
            sys.executable,
            str(Path(__file__).with_name("stack_goal.py")),
            str(compute_cfg),
            *map(str, GOAL),
        ],
        timeout=300,
        env=child_env(),
    )
    for log in logs.values():
        log.close()
    out = sender.stdout.strip().splitlines()
    result = json.loads(out[-1]) if out else {}
    texts = "\n".join(f"--- {n}\n{(tmp_path / f'{n}.log').read_text()[-1500:]}" for n in logs)
    assert result.get("state") == "reached", f"{sender.stdout}\n{sender.stderr}\n{texts}"
    for p in procs:
        assert p.poll() is None, f"a service died\n{texts}"
    assert f"listen {eps['world_sim']}," in (tmp_path / "world_sim.log").read_text()
