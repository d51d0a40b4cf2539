"""common.stack: the launch-level stack config, one-line errors naming the file and the key,
the stack's services and the full mesh of endpoints."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
import yaml

from common.config import ConfigError
from common.kinematics import RobotParams
from common.stack import (
    UP,
    StackConfig,
    endpoint,
    free_port_base,
    links,
    load_stack,
    local_endpoints,
    mesh,
)

REPO_ROOT = Path(__file__).resolve().parents[2]

GOOD = """\
namespace: rover-1
time_base: wall
services: [map_server, local_planner]
endpoints:
  up: tcp/127.0.0.1:7447
  map_server: tcp/127.0.0.1:7448
  local_planner: tcp/10.0.0.2:7449
  global_planner: tcp/10.0.0.3:7450
zenoh_config: zenoh/tls.json5
goal: [3.5, 4.5]
timeout: 60.0
ready_timeout: 20.0
robot: {radius: 0.3, max_speed: 0.8}
map_server: {map: maps/office.yaml}
local_planner:
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "stack.yaml"
    p.write_text(text)
    return p


def error(tmp_path: Path, text: str) -> str:
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_stack(p)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(p)), msg
    return msg[len(str(p)) :]  # ": why" or ".key: why"


def test_a_good_config(tmp_path: Path) -> None:
    p = write(tmp_path, GOOD)
    loaded = load_stack(p)
    cfg = loaded.config
    assert cfg.namespace == "rover-1"
    assert cfg.time_base == "wall"
    assert cfg.services == ("map_server", "local_planner")
    assert cfg.endpoints["map_server"] == "tcp/127.0.0.1:7448"
    assert cfg.goal == (3.5, 4.5)
    assert (cfg.timeout, cfg.ready_timeout) == (60.0, 20.0)
    assert cfg.robot == RobotParams(radius=0.3, max_speed=0.8)
    # each service's section stays raw (its own business); an empty one is {}
    assert loaded.sections == {"map_server": {"map": "maps/office.yaml"}, "local_planner": {}}
    assert loaded.path == p.resolve()
    assert loaded.resolve("maps/office.yaml") == p.resolve().parent / "maps" / "office.yaml"
    assert loaded.resolve("/abs/map.yaml") == Path("/abs/map.yaml")
    assert loaded.zenoh_config_path == p.resolve().parent / "zenoh" / "tls.json5"
    assert loaded.where("map_server") == f"{p.resolve()}: map_server"


def test_the_defaults_of_the_optional_launch_keys(tmp_path: Path) -> None:
    loaded = load_stack(
        write(
            tmp_path,
            "time_base: sim\nservices: [world_sim]\nrobot: {}\nworld_sim: {scenario: s.yaml}\n",
        )
    )
    cfg = loaded.config
    assert cfg == StackConfig(services=("world_sim",), time_base="sim", robot=RobotParams())
    assert (cfg.namespace, cfg.endpoints, cfg.zenoh_config, cfg.goal) == ("robot0", {}, None, None)
    assert (cfg.timeout, cfg.ready_timeout) == (300.0, 60.0)
    assert loaded.zenoh_config_path is None


BASE = (
    "time_base: sim\nrobot: {}\nservices: [map_server, world_sim]\nmap_server: {}\nworld_sim: {}\n"
)


def test_a_minimal_config_loads(tmp_path: Path) -> None:
    assert load_stack(write(tmp_path, BASE)).config.services == ("map_server", "world_sim")


@pytest.mark.parametrize("key", ["time_base", "robot", "services"])
def test_a_missing_required_key(tmp_path: Path, key: str) -> None:
    text = "".join(line + "\n" for line in BASE.splitlines() if not line.startswith(key))
    if key == "services":  # without services the sections are unknown keys: drop them too
        text = "time_base: sim\nrobot: {}\n"
    assert error(tmp_path, text) == f": missing key {key!r}"


def test_an_unknown_launch_key(tmp_path: Path) -> None:
    msg = error(tmp_path, BASE + "speedup: 2.0\n")
    assert msg.startswith(": unknown key 'speedup' (known: ")
    assert "time_base" in msg
    assert msg.endswith("; a service's section needs the service in `services`")


def test_a_listed_service_without_its_section(tmp_path: Path) -> None:
    text = "time_base: sim\nrobot: {}\nservices: [map_server, world_sim]\nmap_server: {}\n"
    assert error(tmp_path, text) == (
        ": services lists 'world_sim' but the file has no world_sim: section"
    )


def test_a_section_for_a_service_not_listed(tmp_path: Path) -> None:
    msg = error(tmp_path, BASE + "local_planner: {}\n")
    assert msg.startswith(": unknown key 'local_planner' (known: ")
    assert msg.endswith("; a service's section needs the service in `services`")


def test_a_section_that_is_not_a_mapping(tmp_path: Path) -> None:
    text = BASE.replace("map_server: {}", "map_server: [1, 2]")
    assert error(tmp_path, text) == ": map_server: expected a mapping, got list"


@pytest.mark.parametrize(
    "bad", ["localhost:7448", "tcp/127.0.0.1", "tcp/127.0.0.1:port", "http/1.2.3.4:80", "tcp/:1"]
)
def test_a_bad_endpoint_string(tmp_path: Path, bad: str) -> None:
    text = BASE + f"endpoints: {{map_server: '{bad}', world_sim: tcp/127.0.0.1:7449}}\n"
    assert error(tmp_path, text) == (
        f": endpoints.map_server: {bad!r} is not a Zenoh endpoint like tcp/HOST:PORT"
    )


def test_endpoints_missing_a_listed_service(tmp_path: Path) -> None:
    text = BASE + "endpoints: {up: tcp/127.0.0.1:7447, map_server: tcp/127.0.0.1:7448}\n"
    assert error(tmp_path, text) == ": endpoints: no endpoint for 'world_sim'"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("services: []\n", ": services must list at least one service"),
        (
            "services: [map_server, map_server]\nmap_server: {}\n",
            ": services must be distinct, got ['map_server', 'map_server']",
        ),
        (
            "services: [map_server]\nmap_server: {}\ntime_base: simulated\n",
            ".time_base: expected one of ['sim', 'wall'], got 'simulated'",
        ),
        (
            "services: [map_server]\nmap_server: {}\nnamespace: a/b\n",
            ": namespace name must match [A-Za-z0-9_-]+, got 'a/b'",
        ),
        (
            "services: [map_server]\nmap_server: {}\ntimeout: 0\n",
            ": timeout and ready_timeout must be finite and > 0 s, got 0.0 and 60.0",
        ),
        (
            "services: [map_server]\nmap_server: {}\nrobot: {radius: -1}\n",
            ".robot: robot.radius must be a positive number, got -1.0",
        ),
    ],
)
def test_bad_launch_values(tmp_path: Path, text: str, message: str) -> None:
    keys = {line.split(":")[0] for line in text.splitlines()}
    head = "".join(
        f"{k}: {v}\n" for k, v in (("time_base", "sim"), ("robot", "{}")) if k not in keys
    )
    assert error(tmp_path, head + text) == message


def test_up_is_not_a_service() -> None:
    with pytest.raises(ValueError, match="supervisor"):
        StackConfig(services=(UP,), time_base="sim", robot=RobotParams())


def test_stack_services_are_the_local_ones_then_the_remote_ones() -> None:
    cfg = StackConfig(
        services=("local_planner", "map_server"),
        time_base="wall",
        robot=RobotParams(),
        endpoints={
            UP: "tcp/127.0.0.1:7447",
            "world_sim": "tcp/10.0.0.9:7000",
            "map_server": "tcp/127.0.0.1:7448",
            "local_planner": "tcp/127.0.0.1:7449",
            "global_planner": "tcp/10.0.0.8:7000",
        },
    )
    assert cfg.stack_services == ("local_planner", "map_server", "world_sim", "global_planner")
    alone = StackConfig(services=("world_sim",), time_base="sim", robot=RobotParams())
    assert alone.stack_services == ("world_sim",)


def test_mesh_listens_on_its_own_endpoint_and_connects_to_all_others() -> None:
    eps = {UP: "tcp/127.0.0.1:1", "a": "tcp/127.0.0.1:2", "b": "tcp/10.0.0.2:3"}
    assert mesh(eps, "a") == (["tcp/127.0.0.1:2"], ["tcp/127.0.0.1:1", "tcp/10.0.0.2:3"])
    assert mesh(eps, UP) == (["tcp/127.0.0.1:1"], ["tcp/127.0.0.1:2", "tcp/10.0.0.2:3"])
    assert mesh(eps, "c") == ([], list(eps.values()))
    assert mesh({}, "a") == ([], [])


def test_free_ports_and_local_endpoints() -> None:
    base = free_port_base(4)
    assert base > 0
    assert base + 3 <= 65535
    for port in range(base, base + 4):  # free now
        with socket.socket() as s:
            s.bind(("127.0.0.1", port))
    assert endpoint(base) == f"tcp/127.0.0.1:{base}"
    eps = local_endpoints(("map_server", "world_sim"))
    assert list(eps) == [UP, "map_server", "world_sim"]
    ports = [int(e.rsplit(":", 1)[1]) for e in eps.values()]
    assert ports == [ports[0], ports[0] + 1, ports[0] + 2]
    StackConfig(
        services=("map_server", "world_sim"), time_base="sim", robot=RobotParams(), endpoints=eps
    )  # a valid stack config


def test_the_shipped_stack_config_loads_and_every_section_builds() -> None:
    from common.node import service_config
    from services.global_planner.config import GlobalPlannerConfig
    from services.keypoint_manager.config import KeypointManagerConfig
    from services.local_planner.config import LocalPlannerConfig
    from services.map_server.config import MapServerConfig
    from services.recorder.config import RecorderConfig
    from services.rerun_sink.config import RerunSinkConfig
    from services.world_sim.config import WorldSimConfig

    path = REPO_ROOT / "configs" / "stack.yaml"
    loaded = load_stack(path)
    classes = {
        "map_server": MapServerConfig,
        "global_planner": GlobalPlannerConfig,
        "keypoint_manager": KeypointManagerConfig,
        "local_planner": LocalPlannerConfig,
        "world_sim": WorldSimConfig,
        "recorder": RecorderConfig,
        "rerun_sink": RerunSinkConfig,
    }
    assert set(loaded.config.services) == set(classes)
    assert loaded.config.time_base == "sim"
    for name, cls in classes.items():
        assert isinstance(service_config(loaded, name, cls), cls)
    scenario = yaml.safe_load(path.read_text())["world_sim"]["scenario"]
    assert loaded.resolve(scenario).is_file()


ROUTED = """\
namespace: robot3
time_base: sim
services: [map_server]
router: tcp/10.0.0.1:7447
robot: {}
map_server: {map: maps/office.yaml}
"""


def test_with_a_router_every_process_is_its_client(tmp_path: Path) -> None:
    cfg = load_stack(write(tmp_path, ROUTED)).config
    assert cfg.router == "tcp/10.0.0.1:7447"
    assert cfg.endpoints == {}
    for name in ("map_server", UP):
        how = links(cfg.endpoints, cfg.router, name)
        assert (how.mode, how.listen, how.connect) == ("client", [], ["tcp/10.0.0.1:7447"])
    eps = {UP: "tcp/127.0.0.1:7447", "map_server": "tcp/127.0.0.1:7448"}
    how = links(eps, None, "map_server")  # no router: the mesh
    assert (how.mode, how.listen, how.connect) == ("peer", [eps["map_server"]], [eps[UP]])


@pytest.mark.parametrize(
    ("extra", "why"),
    [
        ("router: 10.0.0.1\n", "router: '10.0.0.1' is not a Zenoh endpoint"),
        (
            "endpoints: {map_server: tcp/127.0.0.1:7448}\n",
            "router and endpoints are two ways to connect: give one",
        ),
    ],
)
def test_a_bad_router(tmp_path: Path, extra: str, why: str) -> None:
    text = ROUTED.replace("router: tcp/10.0.0.1:7447\n", "") + extra
    if "endpoints" in extra:
        text += "router: tcp/10.0.0.1:7447\n"
    assert why in error(tmp_path, text)
