"""The stack split over two hosts (network namespaces joined by a veth pair, conftest.py).

The robot host runs world_sim and local_planner and has only the scenario; the compute host
runs map_server, global_planner and keypoint_manager and has only a ROS map_server map of the
known world. Each host's services start by hand from that host's own config file, as
`python -m services.<name> --config FILE`; nothing else is shared. The robot reaches the goal.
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
from sim.scenario import load_scenario

CODE_ROOT = Path(common.__file__).resolve().parents[1]
SCENARIO = CODE_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
ROBOT_SERVICES = ["world_sim", "local_planner"]
COMPUTE_SERVICES = ["map_server", "global_planner", "keypoint_manager"]
PORTS = {"up": 7447, "map_server": 7448, "global_planner": 7449, "keypoint_manager": 7450}
PORTS |= {"local_planner": 7451, "world_sim": 7452}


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
        **sections,
    }
    folder.mkdir(parents=True)
    path = folder / "stack.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_robot_and_compute_hosts_reach_the_goal(two_hosts: Any, tmp_path: Path) -> None:
    robot, compute = two_hosts.a, two_hosts.b
    home = dict.fromkeys(ROBOT_SERVICES, robot) | dict.fromkeys(COMPUTE_SERVICES, compute)
    home["up"] = compute
    eps = {name: home[name].endpoint(port) for name, port in PORTS.items()}

    robot_dir = tmp_path / "robot"
    scenario_copy = robot_dir / "world" / "scenario.yaml"
    robot_cfg = write_config(
        robot_dir,
        ROBOT_SERVICES,
        {"world_sim": {"scenario": "world/scenario.yaml", "speedup": 3.0}, "local_planner": {}},
        eps,
    )
    scenario_copy.parent.mkdir()
    shutil.copy(SCENARIO, scenario_copy)

    compute_dir = tmp_path / "compute"
    compute_cfg = write_config(
        compute_dir,
        COMPUTE_SERVICES,
        {"map_server": {"map": "maps/known.yaml"}, "global_planner": {}, "keypoint_manager": {}},
        eps,
    )
    sc = load_scenario(SCENARIO)
    (compute_dir / "maps").mkdir()
    save_ros_map(sc.grid, compute_dir / "maps" / "known.yaml")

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
                cwd=str(tmp_path),  # neither host's folder: each finds its files from its config
            )
        )
    sender = compute.run(
        [
            sys.executable,
            str(Path(__file__).with_name("stack_goal.py")),
            str(compute_cfg),
            *map(str, sc.goal),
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
