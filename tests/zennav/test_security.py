"""The secure profile's pieces: the access-control list from the specs, the generated Zenoh
configs (read back by zenoh itself), `zennav keys`, the identity checks and their one-line
errors, and the stack config's rules for it."""

from __future__ import annotations

import datetime
import json
import os
import stat
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
import zenoh

from common.config import ConfigError
from common.identity import check_identity
from common.kinematics import RobotParams
from common.security import KeyFolder, SecurityConfig, SecurityError
from common.stack import UP, StackConfig, load_stack
from zennav.cli import main
from zennav.security import access_control, grants, identities, make_keys, zenoh_document

REPO_ROOT = Path(__file__).resolve().parents[2]
ALL = ("map_server", "global_planner", "keypoint_manager", "local_planner", "world_sim")


def stack(**security: Any) -> StackConfig:
    return StackConfig(
        services=(*ALL, "mavlink_bridge", "recorder"),
        time_base="sim",
        robot=RobotParams(),
        namespace="r1",
        security=SecurityConfig(**security),
    )


def who_may(cfg: StackConfig, message: str, key: str) -> set[str]:
    return {g.name for g in grants(cfg) if key in g.keys.get(message, ())}


def test_the_list_grants_commands_poses_and_goals_to_their_senders_only() -> None:
    cfg = stack(enabled=True, clients=("alice",))
    assert who_may(cfg, "put", "zennav/r1/cmd_vel") == {"local_planner"}
    assert who_may(cfg, "put", "zennav/r1/pose") == {"world_sim", "mavlink_bridge"}
    assert who_may(cfg, "put", "zennav/r1/goal") == {UP, "alice"}
    assert who_may(cfg, "put", "zennav/r1/status/map_server") == {"map_server"}
    assert who_may(cfg, "liveliness_token", "zennav/r1/alive/world_sim") == {"world_sim"}
    assert who_may(cfg, "declare_queryable", "zennav/r1/map") == {"map_server"}
    assert who_may(cfg, "reply", "zennav/r1/goal_status") == {"keypoint_manager"}
    # nobody deletes; `up` and clients declare no token and serve nothing
    assert all("delete" not in g.keys for g in grants(cfg))
    assert {g.name for g in grants(cfg) if "liveliness_token" in g.keys} == set(cfg.stack_services)
    # what a service may read: its inputs (and the clock); an observer: everything
    reads = {g.name: g.keys["declare_subscriber"] for g in grants(cfg)}
    assert "zennav/r1/cmd_vel" in reads["world_sim"]
    assert "zennav/r1/cmd_vel" not in reads["map_server"]
    assert reads["recorder"] == ("zennav/r1/**",)
    assert reads[UP] == ("zennav/r1/**",)


def test_the_access_control_section_denies_by_default_and_names_subjects_by_certificate() -> None:
    cfg = stack(enabled=True, clients=("alice",))
    acl = access_control(cfg)
    assert acl["enabled"] is True
    assert acl["default_permission"] == "deny"
    ids = [r["id"] for r in acl["rules"]]
    assert len(ids) == len(set(ids))
    assert {s["id"]: s for s in acl["subjects"]} == {
        n: {"id": n, "cert_common_names": [n]} for n in identities(cfg)
    }
    egress = [r for r in acl["rules"] if "egress" in r["flows"]]
    assert [r["id"] for r in egress] == ["egress_to_the_stack"]
    assert all(r["flows"] == ["ingress"] for r in acl["rules"] if r not in egress)
    assert all(p["rules"][0] == "egress_to_the_stack" for p in acl["policies"])


def endpoints(scheme: str) -> dict[str, str]:
    return {n: f"{scheme}/127.0.0.1:{7448 + i}" for i, n in enumerate(ALL)}


def write_secure_stack(tmp_path: Path, **extra: Any) -> Path:
    doc = {
        "namespace": "r1",
        "time_base": "sim",
        "services": list(ALL),
        "robot": {},
        "security": {"enabled": True, "dir": "keys", "clients": ["alice"]},
        **{s: {} for s in ALL},
        "map_server": {"map": str(REPO_ROOT / "maps" / "paper_fusion.yaml")},
        "world_sim": {"scenario": str(REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml")},
        **extra,
    }
    path = tmp_path / "stack.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.fixture
def keyed(tmp_path: Path) -> Path:
    path = write_secure_stack(tmp_path)
    assert main(["keys", "--out", str(tmp_path / "keys"), "--config", str(path)]) == 0
    return path


def test_keys_makes_a_ca_and_one_private_identity_per_name(keyed: Path) -> None:
    folder = load_stack(keyed).keys
    names = [*ALL, UP, "alice"]
    for name in names:
        check_identity(folder, name)
        assert stat.S_IMODE(folder.key(name).stat().st_mode) == 0o600
    assert stat.S_IMODE(folder.ca_key.stat().st_mode) == 0o600
    assert stat.S_IMODE(folder.passwords.stat().st_mode) == 0o600
    users = [line.split(":")[0] for line in folder.passwords.read_text().splitlines()]
    assert users == names


def test_keys_refuses_a_folder_that_holds_a_ca(
    keyed: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main(["keys", "--out", str(keyed.parent / "keys")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "already holds a CA" in err


def test_the_generated_config_is_one_zenoh_reads_back(keyed: Path) -> None:
    """zenoh rejects an unknown key (checked first), so every key it reads back is one of
    its own; and the values are the identity's."""
    with pytest.raises(zenoh.ZError, match="unknown key"):
        zenoh.Config().insert_json5("transport/link/tls/enable_mutual_tls", "true")
    assert main(["security", "--config", str(keyed)]) == 0
    loaded = load_stack(keyed)
    path = loaded.keys.zenoh_config("local_planner")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600  # it holds a password
    config = zenoh.Config.from_file(str(path))
    tls = json.loads(config.get_json("transport/link/tls"))
    assert tls["enable_mtls"] is True
    assert tls["verify_name_on_connect"] is True
    assert tls["listen_certificate"] == tls["connect_certificate"]
    assert Path(tls["listen_certificate"]) == loaded.keys.cert("local_planner").resolve()
    assert json.loads(config.get_json("transport/link/protocols")) == ["tls"]
    usrpwd = json.loads(config.get_json("transport/auth/usrpwd"))
    assert usrpwd["user"] == "local_planner"
    acl = json.loads(config.get_json("access_control"))
    assert acl["enabled"] is True
    assert acl["default_permission"] == "deny"


def one_line(err: str, *words: str) -> None:
    assert err.count("\n") == 1, err
    for w in words:
        assert w in err, err


def corrupt(folder: KeyFolder, how: str, tmp_path: Path) -> Path:
    """Spoil one file of local_planner's identity; the file the error must name."""
    cert, key = folder.cert("local_planner"), folder.key("local_planner")
    if how == "not a certificate":
        cert.write_text("hello\n")
        return cert
    if how == "another's certificate":
        cert.write_bytes(folder.cert("world_sim").read_bytes())
        return cert
    if how == "another's key":
        key.write_bytes(folder.key("world_sim").read_bytes())
        return key
    if how == "a key others can read":
        os.chmod(key, 0o644)
        return key
    if how == "another CA's certificate":
        other = tmp_path / "other"
        make_keys(other, ["local_planner"])
        cert.write_bytes(KeyFolder(other).cert("local_planner").read_bytes())
        return cert
    if how == "no key":
        key.unlink()
        return key
    raise AssertionError(how)


CORRUPTIONS = [
    "not a certificate",
    "another's certificate",
    "another's key",
    "a key others can read",
    "another CA's certificate",
    "no key",
]


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_a_bad_key_or_certificate_is_one_line_and_exit_2(
    keyed: Path, tmp_path: Path, how: str, capsys: pytest.CaptureFixture[str]
) -> None:
    named = corrupt(load_stack(keyed).keys, how, tmp_path)
    capsys.readouterr()
    assert main(["security", "--config", str(keyed), "local_planner"]) == 2
    one_line(capsys.readouterr().err, str(named))
    assert main(["up", "--config", str(keyed), "--check"]) == 2  # nothing started
    one_line(capsys.readouterr().err, str(named))


def test_an_expired_certificate_is_refused(tmp_path: Path) -> None:
    folder = KeyFolder(tmp_path / "keys")
    past = datetime.datetime(2020, 1, 1, tzinfo=datetime.UTC)
    make_keys(folder.root, ["up"], days=30, now=past)
    with pytest.raises(SecurityError, match="valid 2019-12-31 to 2020-01-30 only"):
        check_identity(folder, "up")
    check_identity(folder, "up", now=past + datetime.timedelta(days=1))


def test_a_bad_password_file_is_one_line(keyed: Path) -> None:
    loaded = load_stack(keyed)
    loaded.keys.passwords.write_text("up:secret\nalice\n")
    with pytest.raises(SecurityError, match=r"passwords:2: expected user:password"):
        zenoh_document(loaded.config, loaded.keys, "up")


def test_a_service_without_its_generated_config_stops_with_one_line(
    tmp_path: Path,
) -> None:
    path = write_secure_stack(tmp_path, endpoints=endpoints("tls"))
    make_keys(tmp_path / "keys", ["map_server"])
    r = subprocess.run(
        [sys.executable, "-m", "services.map_server", "--config", str(path)],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if "bad config" in ln]
    assert len(lines) == 1
    assert "zennav security --config" in lines[0]


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (
            {"endpoints": endpoints("tls") | {"map_server": "tcp/127.0.0.1:7448"}},
            ["endpoints.map_server", "tls/"],
        ),
        ({"zenoh_config": "z.json5"}, ["drop zenoh_config"]),
        ({"security": {"enabled": True, "clients": ["world_sim"]}}, ["security.clients"]),
        ({"security": {"enabled": True, "clients": ["a b"]}}, ["client name"]),
        ({"security": {"enabled": True, "user": "x"}}, ["unknown key 'user'"]),
    ],
)
def test_the_stack_config_rules_of_the_secure_profile(
    tmp_path: Path, extra: dict[str, Any], words: list[str]
) -> None:
    path = write_secure_stack(tmp_path, **extra)
    with pytest.raises(ConfigError) as exc:
        load_stack(path)
    for w in words:
        assert w in str(exc.value)


def test_the_session_config_of_each_process(keyed: Path) -> None:
    loaded = load_stack(keyed)
    assert loaded.zenoh_config_for("world_sim") == loaded.keys.zenoh_config("world_sim")
    plain = StackConfig(services=("world_sim",), time_base="sim", robot=RobotParams())
    assert plain.security == SecurityConfig()
    assert plain.security.enabled is False


def test_security_names_an_unknown_service_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    eps = endpoints("tls") | {"planner_x": "tls/127.0.0.1:7460"}
    path = write_secure_stack(tmp_path, endpoints=eps)
    make_keys(tmp_path / "keys", ["up"])
    capsys.readouterr()
    assert main(["security", "--config", str(path), "up"]) == 2
    one_line(capsys.readouterr().err, str(path), "no service 'planner_x'")


def test_keys_refuses_a_bad_client_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main(["keys", "--out", str(tmp_path / "k"), "--client", "a/b"]) == 2
    one_line(capsys.readouterr().err, "--client")
    assert not (tmp_path / "k").exists()


BUS_CALLS = {  # a transport's method: the Zenoh ACL message kind it sends
    "put": "put",
    "declare_subscriber": "declare_subscriber",
    "declare_queryable": "declare_queryable",
    "get": "query",
    "declare_token": "liveliness_token",
    "liveliness_get": "liveliness_query",
    "watch_liveliness": "declare_liveliness_subscriber",
}


class Recording:
    """A transport that notes, per ACL message kind, the keys its node uses."""

    def __init__(self, inner: Any, used: set[tuple[str, str]]) -> None:
        self.inner, self.used = inner, used

    def __getattr__(self, attr: str) -> Any:
        fn = getattr(self.inner, attr)
        kind = BUS_CALLS.get(attr)
        if kind is None:
            return fn

        def noted(key: str, *args: Any, **kwargs: Any) -> Any:
            self.used.add((kind, key))
            return fn(key, *args, **kwargs)

        return noted


def test_the_list_covers_what_the_real_nodes_do_on_the_bus(monkeypatch: pytest.MonkeyPatch) -> None:
    """The five robot services, driving the paper's scenario in lockstep for 5 s of sim time:
    every key each one publishes, subscribes, serves, asks or watches is one its grant
    allows (the secure stack would silently miss the rest)."""
    import zennav.lab.lockstep as lockstep
    from common.node import NodeContext
    from sim.scenario import load_scenario

    used: dict[str, set[tuple[str, str]]] = {}

    def recording_context(name: str, bus: Any, *args: Any) -> NodeContext[Any]:
        bus._transport = Recording(bus._transport, used.setdefault(name, set()))
        return NodeContext(name, bus, *args)

    monkeypatch.setattr(lockstep, "NodeContext", recording_context)
    sc = load_scenario(REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml")
    lockstep.run(sc, lockstep.Arm.FUSION, max_time=5.0)
    assert set(used) == set(ALL)
    cfg = StackConfig(services=ALL, time_base="sim", robot=RobotParams(), namespace="lockstep")
    allowed = {g.name: g.keys for g in grants(cfg)}
    assert ("query", "zennav/lockstep/map") in used["global_planner"]
    assert ("declare_queryable", "zennav/lockstep/map") in used["map_server"]
    for name, uses in used.items():
        kinds = {kind for kind, _ in uses}  # the recording saw what the node does
        assert {"put", "declare_subscriber"} <= kinds, (name, kinds)
        for kind, key in uses:
            keys = allowed[name].get(kind, ())
            assert keys, (name, kind, key)
            assert any(zenoh.KeyExpr(k).includes(zenoh.KeyExpr(key)) for k in keys), (
                name,
                kind,
                key,
            )
