"""The secure profile on real Zenoh sessions over TLS on loopback: keys from `zennav keys`
(made in tmp_path), Zenoh configs from `zennav security`'s generator.

Every refusal is checked against a control on the same listener that gets through, so a
test cannot pass because nothing works. An attacker's session carries no access-control list
of its own (a stranger does not restrict himself): only the receivers' lists protect.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from common.bus import RELIABLE, ZenohBus
from common.messages import Goal, GoalStatus, Header, Pose2D, PoseStamped, Twist
from common.security import KeyFolder, write_private
from common.stack import UP, LoadedStack, endpoint, free_port_base, load_stack
from common.topics import Topics
from zennav.security import identities, make_keys, write_configs, zenoh_document

SERVICES = ["map_server", "global_planner", "keypoint_manager", "local_planner", "world_sim"]
TIMEOUT = 20.0  # [s] for a link or a message on a loaded machine; only reached on failure
REFUSED_FOR = 2.0  # [s] a refused session stays unconnected this long (after the control)
INTRUDER = "intruder"  # signed by the stack's CA, but no identity of the stack


def wait_for(predicate: Callable[[], bool], what: str, timeout: float = TIMEOUT) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


@dataclass
class Secure:
    loaded: LoadedStack
    topics: Topics
    tmp: Path
    endpoints: dict[str, str]  # the stack's, and the tests' own for a client and a stranger

    def endpoint(self, name: str) -> str:
        return self.endpoints[name]

    def document(self, name: str, folder: KeyFolder | None = None) -> dict[str, Any]:
        return zenoh_document(self.loaded.config, folder or self.loaded.keys, name)

    def open(
        self,
        name: str,
        *,
        listen: bool = False,
        connect: tuple[str, ...] = (),
        doc: dict[str, Any] | None = None,
        acl: bool = True,
    ) -> ZenohBus:
        """A session as ``name`` (its generated config, or ``doc``); ``acl=False``: without
        the access-control list, as an attacker would run."""
        if doc is None and acl:
            path = self.loaded.keys.zenoh_config(name)
        else:
            doc = dict(doc if doc is not None else self.document(name))
            if not acl:
                doc.pop("access_control", None)
            path = self.tmp / f"{name}-{time.monotonic_ns()}.json5"
            write_private(path, json.dumps(doc).encode())
        listen_on = [self.endpoint(name)] if listen else []
        return ZenohBus.open(
            listen_on,
            [self.endpoint(c) for c in connect],
            config_file=path,
            qos=lambda _key: RELIABLE,
        )


@pytest.fixture
def secure(tmp_path: Path) -> Secure:
    names = [*SERVICES, UP, "alice"]
    base = free_port_base(len(names) + 1)
    endpoints = {n: endpoint(base + i, scheme="tls") for i, n in enumerate(names)}
    endpoints[INTRUDER] = endpoint(base + len(names), scheme="tls")
    doc = {
        "namespace": "sectest",
        "time_base": "sim",
        "services": SERVICES,
        "robot": {},
        "endpoints": {n: e for n, e in endpoints.items() if n in (*SERVICES, UP)},
        "security": {"enabled": True, "dir": "keys", "clients": ["alice"]},
        **{s: {} for s in SERVICES},
    }
    cfg = tmp_path / "stack.yaml"
    cfg.write_text(yaml.safe_dump(doc))
    loaded = load_stack(cfg)
    make_keys(tmp_path / "keys", [*identities(loaded.config), INTRUDER])
    write_configs(loaded, identities(loaded.config))
    return Secure(loaded, Topics("sectest"), tmp_path, endpoints)


@pytest.fixture
def buses() -> Iterator[list[ZenohBus]]:
    opened: list[ZenohBus] = []
    yield opened
    for b in opened:
        b.close()


def linked(bus: ZenohBus) -> bool:
    return bool(list(bus.session.info.peers_zid()))


class Heard:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.items: list[Any] = []

    def add(self, item: Any) -> None:
        with self.lock:
            self.items.append(item)

    def snapshot(self) -> list[Any]:
        with self.lock:
            return list(self.items)


def stays_unlinked(bus: ZenohBus, listener: ZenohBus, linked_before: int) -> bool:
    """``bus`` never links, and ``listener`` gains no peer, for REFUSED_FOR."""
    end = time.monotonic() + REFUSED_FOR
    while time.monotonic() < end:
        if linked(bus) or len(list(listener.session.info.peers_zid())) > linked_before:
            return False
        time.sleep(0.05)
    return True


def test_an_unauthenticated_session_is_refused(secure: Secure, buses: list[ZenohBus]) -> None:
    """world_sim listens; `up` with its certificate and password gets a goal through, while
    a session without a client certificate, without a password, with a wrong password, or
    over plain TCP, never links and sends nothing."""
    t = secure.topics
    goals = Heard()
    world = secure.open("world_sim", listen=True)
    buses.append(world)
    world.subscribe(t.goal, Goal, goals.add)
    up = secure.open(UP, connect=("world_sim",))
    buses.append(up)
    wait_for(lambda: linked(up), "up to link to world_sim")
    wait_for(lambda: up.has_subscribers(t.goal), "world_sim's goal subscriber at up")
    up.publish(t.goal, Goal(Header(0.0, 1), 1.0, 2.0, None, 1))
    wait_for(lambda: [g.id for g in goals.snapshot()] == [1], "up's goal at world_sim")

    good = secure.document(UP)
    tls = good["transport"]["link"]["tls"]
    usrpwd = good["transport"]["auth"]["usrpwd"]
    no_cert = json.loads(json.dumps(good))
    for k in ("listen_certificate", "listen_private_key", "connect_certificate"):
        del no_cert["transport"]["link"]["tls"][k]
    del no_cert["transport"]["link"]["tls"]["connect_private_key"]
    no_password = json.loads(json.dumps(good))
    no_password["transport"]["auth"]["usrpwd"] = {"dictionary_file": usrpwd["dictionary_file"]}
    wrong_password = json.loads(json.dumps(good))
    wrong_password["transport"]["auth"]["usrpwd"]["password"] = "not-" + usrpwd["password"]
    plain = {"transport": {"auth": {"usrpwd": {"user": UP, "password": usrpwd["password"]}}}}
    assert tls["enable_mtls"] is True
    tcp = secure.endpoint("world_sim").replace("tls/", "tcp/")
    before = len(list(world.session.info.peers_zid()))
    for what, doc, target in [
        ("no client certificate", no_cert, secure.endpoint("world_sim")),
        ("no password", no_password, secure.endpoint("world_sim")),
        ("a wrong password", wrong_password, secure.endpoint("world_sim")),
        ("plain TCP", plain, tcp),
    ]:
        path = secure.tmp / f"attacker-{len(buses)}.json5"
        write_private(path, json.dumps(doc).encode())
        attacker = ZenohBus.open([], [target], config_file=path)
        buses.append(attacker)
        assert stays_unlinked(attacker, world, before), what
        attacker.publish(t.goal, Goal(Header(0.0, 1), 3.0, 3.0, None, 66))
    up.publish(t.goal, Goal(Header(0.0, 2), 1.0, 2.0, None, 2))  # the link still works
    wait_for(lambda: 2 in [g.id for g in goals.snapshot()], "up's second goal")
    assert [g.id for g in goals.snapshot()] == [1, 2]


def test_an_authenticated_but_unauthorised_publisher_is_not_delivered(
    secure: Secure, buses: list[ZenohBus]
) -> None:
    """Only local_planner's cmd_vel reaches world_sim, only `up`'s and the named client's
    goals do, and only world_sim's pose reaches keypoint_manager: the same messages from a
    client, another service or a CA-signed stranger are dropped by the receivers."""
    t = secure.topics
    cmds, goals, poses = Heard(), Heard(), Heard()
    world = secure.open("world_sim", listen=True)
    keypoints = secure.open("keypoint_manager", listen=True)
    buses += [world, keypoints]
    world.subscribe(t.cmd_vel, Twist, lambda m: cmds.add(m.v))
    world.subscribe(t.goal, Goal, lambda m: goals.add(m.id))
    keypoints.subscribe(t.pose, PoseStamped, lambda m: poses.add(m.pose.x))
    senders = {
        "local_planner": 1.0,  # may send cmd_vel
        "alice": 2.0,  # a named client: goals only
        "global_planner": 3.0,  # a service, but not the one that commands
        INTRUDER: 4.0,  # signed by the CA, unknown to the stack
        UP: 5.0,  # goals only
    }
    opened = {}
    for name in senders:
        opened[name] = secure.open(name, connect=("world_sim", "keypoint_manager"), acl=False)
        buses.append(opened[name])
    pose_senders = {"world_sim": 10.0, "global_planner": 3.0, "alice": 2.0, INTRUDER: 4.0}

    def send_round(seq: int) -> None:
        h = Header(float(seq), seq)
        for name, tag in senders.items():
            bus = opened[name]
            bus.publish(t.cmd_vel, Twist(h, tag, 0.0))
            bus.publish(t.goal, Goal(h, 1.0, 1.0, None, int(tag)))
        for name, tag in pose_senders.items():
            bus = world if name == "world_sim" else opened[name]
            bus.publish(t.pose, PoseStamped(h, Pose2D(tag, 0.0, 0.0)))

    seq = 0

    def allowed_arrived() -> bool:
        nonlocal seq
        seq += 1
        send_round(seq)
        time.sleep(0.05)
        return (
            1.0 in cmds.snapshot() and {2, 5} <= set(goals.snapshot()) and 10.0 in poses.snapshot()
        )

    wait_for(allowed_arrived, "the allowed cmd_vel, goals and pose")
    for _ in range(10):  # more rounds after the allowed ones got through
        seq += 1
        send_round(seq)
        time.sleep(0.02)
    wait_for(lambda: cmds.snapshot().count(1.0) >= 5, "more of local_planner's commands")
    assert set(cmds.snapshot()) == {1.0}
    assert set(goals.snapshot()) == {2, 5}
    assert set(poses.snapshot()) == {10.0}


def test_a_service_with_another_cas_certificate_cannot_join(
    secure: Secure, buses: list[ZenohBus]
) -> None:
    """A local_planner whose certificate (right name, right password) another CA signed
    never links to world_sim; the genuine one does."""
    t = secure.topics
    cmds = Heard()
    world = secure.open("world_sim", listen=True)
    buses.append(world)
    world.subscribe(t.cmd_vel, Twist, lambda m: cmds.add(m.v))
    other = KeyFolder(secure.tmp / "other-ca")
    make_keys(other.root, ["local_planner"])
    forged_doc = secure.document("local_planner", folder=other)
    forged_doc["transport"]["auth"] = secure.document("local_planner")["transport"]["auth"]
    genuine = secure.open("local_planner", connect=("world_sim",))
    buses.append(genuine)
    wait_for(lambda: linked(genuine), "the genuine local_planner to link")
    wait_for(lambda: genuine.has_subscribers(t.cmd_vel), "world_sim's cmd_vel subscriber")
    genuine.publish(t.cmd_vel, Twist(Header(0.0, 1), 1.0, 0.0))
    wait_for(lambda: cmds.snapshot() == [1.0], "the genuine command")
    before = len(list(world.session.info.peers_zid()))
    forged = secure.open("local_planner", connect=("world_sim",), doc=forged_doc, acl=False)
    buses.append(forged)
    assert stays_unlinked(forged, world, before)
    forged.publish(t.cmd_vel, Twist(Header(0.0, 2), 9.0, 0.0))
    genuine.publish(t.cmd_vel, Twist(Header(0.0, 2), 1.0, 0.0))
    wait_for(lambda: len(cmds.snapshot()) >= 2, "the genuine second command")
    assert set(cmds.snapshot()) == {1.0}


def test_deny_stops_liveliness_tokens_and_queries_not_only_puts(
    secure: Secure, buses: list[ZenohBus]
) -> None:
    """A CA-signed stranger that declared a fake world_sim token and a goal_status queryable
    before it linked: `up` sees neither (while keypoint_manager's token and answer reach
    it), and the stranger sees none of `up`'s tokens, and its queries never reach `up`."""
    t = secure.topics
    up = secure.open(UP, listen=True)
    buses.append(up)
    asked = Heard()

    def up_answer() -> bytes | None:
        asked.add(1)
        return None

    up.transport.declare_queryable(str(t.goal_status), up_answer)
    up.announce(t.alive(UP))
    intruder = secure.open(INTRUDER, connect=(UP,), acl=False)
    buses.append(intruder)
    intruder.announce(t.alive("world_sim"))
    intruder.serve(t.goal_status, lambda: GoalStatus(Header(0.0, 1), 66, 0, 0, None, "active", ""))
    keypoints = secure.open("keypoint_manager", connect=(UP,))
    buses.append(keypoints)
    keypoints.announce(t.alive("keypoint_manager"))
    keypoints.serve(t.goal_status, lambda: GoalStatus(Header(0.0, 1), 7, 0, 0, None, "active", ""))
    wait_for(lambda: len(list(up.session.info.peers_zid())) == 2, "both sessions to link to up")
    seen = Heard()
    up.watch_alive(t.alive_prefix, lambda key, alive: seen.add(key))
    wait_for(lambda: t.alive("keypoint_manager") in up.alive(t.alive_prefix), "a real token")
    ids: list[int] = []

    def answered() -> bool:
        got = up.get(t.goal_status, GoalStatus, timeout=1.0)
        if got is not None:
            ids.append(got.id)
        return got is not None

    wait_for(answered, "keypoint_manager's goal status")
    for _ in range(3):
        answered()
    asked_by_up = len(asked.snapshot())
    assert set(ids) == {7}
    assert up.alive(t.alive_prefix) == [t.alive("keypoint_manager"), t.alive(UP)]
    assert t.alive("world_sim") not in seen.snapshot()
    # the other way: the stranger sees only its own token and answer, and never asks up
    assert intruder.alive(t.alive_prefix) == [t.alive("world_sim")]
    got = intruder.get(t.goal_status, GoalStatus, timeout=1.0)
    assert got is not None
    assert got.id == 66
    assert len(asked.snapshot()) == asked_by_up  # up's queryable heard only up's own queries


def test_a_deny_all_list_silences_its_own_session(secure: Secure, buses: list[ZenohBus]) -> None:
    """A session whose own list denies everything (no rules at all) sends no put, token,
    queryable or answer to a peer without a list; the same session without it does."""
    t = secure.topics
    watcher = secure.open(UP, listen=True, acl=False)
    buses.append(watcher)
    heard, tokens = Heard(), Heard()
    watcher.subscribe(t.goal, Goal, lambda m: heard.add(m.id))
    watcher.watch_alive(t.alive_prefix, lambda key, _alive: tokens.add(key))

    def speaker(name: str, acl: dict[str, Any] | None, goal_id: int) -> ZenohBus:
        doc = secure.document(name)
        doc.pop("access_control")
        if acl is not None:
            doc["access_control"] = acl
        bus = secure.open(name, connect=(UP,), doc=doc, acl=acl is not None)
        buses.append(bus)
        bus.announce(t.alive(name))
        bus.serve(
            t.goal_status, lambda: GoalStatus(Header(0.0, 1), goal_id, 0, 0, None, "active", "")
        )
        return bus

    deny_all = {
        "enabled": True,
        "default_permission": "deny",
        "rules": [],
        "subjects": [],
        "policies": [],
    }
    silent = speaker("keypoint_manager", deny_all, 66)
    loud = speaker("alice", None, 7)
    wait_for(lambda: len(list(watcher.session.info.peers_zid())) == 2, "both to link")
    ids: list[int] = []

    def round_() -> bool:
        silent.publish(t.goal, Goal(Header(0.0, 1), 0.0, 0.0, None, 66))
        loud.publish(t.goal, Goal(Header(0.0, 1), 0.0, 0.0, None, 7))
        got = watcher.get(t.goal_status, GoalStatus, timeout=0.5)
        if got is not None:
            ids.append(got.id)
        return 7 in heard.snapshot() and 7 in ids and t.alive("alice") in tokens.snapshot()

    wait_for(round_, "the session without a list to be heard")
    for _ in range(3):
        round_()
    assert set(heard.snapshot()) == {7}
    assert set(ids) == {7}
    assert t.alive("keypoint_manager") not in tokens.snapshot()
    assert watcher.alive(t.alive_prefix) == [t.alive("alice")]
