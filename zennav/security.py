"""The secure profile's Zenoh configs, made from the stack config and the service specs.

Each process of a secure stack opens its session with ``<keys>/zenoh/<name>.json5``:
- TLS only (``transport/link/protocols: ["tls"]``), with mutual authentication: its own
  certificate and key on both sides of a link, the stack's CA as the only root, the server's
  name checked on connect;
- user/password (``transport/auth/usrpwd``): its own user and password, which a listener
  checks, and the dictionary it checks others with;
- an access-control list, the same in every process, which each one enforces on what it
  receives (ingress) and sends (egress). The subjects are the identities' certificate common
  names: a TLS link knows the other side's certificate in both directions, while a user name
  is only known to the side that accepted the link.

What each identity may send, checked by every receiver:
- a service: puts on its spec's outputs and its status, queryables and replies on its outputs,
  its own liveliness token; it may subscribe and query its inputs (an observer: everything),
  the clock, and watch liveliness;
- ``up`` and the named clients: goals, and reading everything;
- anyone else, an identity the CA signed but the stack does not name included: nothing, and
  nothing is sent to it.

This lives here, not in common/, because it needs every service's spec (zennav.registry).
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import secrets
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from common.identity import check_identity
from common.security import CERT_DAYS, KeyFolder, SecurityError, load_passwords, write_private
from common.stack import UP, LoadedStack, StackConfig
from common.topics import REGISTRY, Topics, topic
from zennav.registry import BY_NAME, SPECS

DEFAULT_HOSTS = ("127.0.0.1", "localhost")  # every certificate's names: loopback
SENDS = ("put", "declare_queryable", "reply", "liveliness_token")
READS = ("declare_subscriber", "query", "liveliness_query", "declare_liveliness_subscriber")
EVERY_MESSAGE = (*SENDS, "delete", *READS)


@dataclass(frozen=True)
class Grant:
    """What one identity may do: key expressions per Zenoh ACL message kind."""

    name: str
    keys: dict[str, tuple[str, ...]]  # ACL message kind: key expressions


def identities(cfg: StackConfig) -> tuple[str, ...]:
    """Every identity of the stack: its services, then ``up``, then the named clients."""
    return (*cfg.stack_services, UP, *cfg.security.clients)


def grants(cfg: StackConfig) -> list[Grant]:
    """What each identity of the stack may send (see the module's docstring)."""
    t = Topics(cfg.namespace)
    alive_all = f"{t.alive_prefix}/**"
    out: list[Grant] = []
    for name in cfg.stack_services:
        spec = BY_NAME.get(name)
        if spec is None:
            raise SecurityError(
                f"no service {name!r} to grant anything (known: {', '.join(BY_NAME)})"
            )
        outputs = tuple(t.key(o) for o in spec.outputs)
        served = tuple(t.key(o) for o in spec.outputs if topic(o).served)
        if spec.role == "observer" or set(spec.inputs) >= {x.name for x in REGISTRY}:
            reads: tuple[str, ...] = (t.everything,)
        else:
            reads = (*(t.key(i) for i in spec.inputs), t.clock)
        out.append(
            Grant(
                name,
                {
                    "put": (*outputs, t.status(name)),
                    "declare_queryable": served,
                    "reply": served,
                    "liveliness_token": (t.alive(name),),
                    "declare_subscriber": reads,
                    "query": reads,
                    "liveliness_query": (alive_all,),
                    "declare_liveliness_subscriber": (alive_all,),
                },
            )
        )
    for name in (UP, *cfg.security.clients):
        out.append(
            Grant(
                name,
                {
                    "put": (t.goal,),
                    "declare_subscriber": (t.everything,),
                    "query": (t.everything,),
                    "liveliness_query": (alive_all,),
                    "declare_liveliness_subscriber": (alive_all,),
                },
            )
        )
    return out


def access_control(cfg: StackConfig) -> dict[str, Any]:
    """Zenoh's ``access_control`` section for the stack: default deny, one subject per
    identity (its certificate's common name), ingress rules from its grant, and egress of
    everything to the stack's identities only."""
    rules: list[dict[str, Any]] = [
        {
            "id": "egress_to_the_stack",
            "messages": list(EVERY_MESSAGE),
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": ["**"],
        }
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for g in grants(cfg):
        ids = []
        for message, keys in g.keys.items():
            if keys:
                rule_id = f"{g.name}.{message}"
                rules.append(
                    {
                        "id": rule_id,
                        "messages": [message],
                        "flows": ["ingress"],
                        "permission": "allow",
                        "key_exprs": list(keys),
                    }
                )
                ids.append(rule_id)
        subjects.append({"id": g.name, "cert_common_names": [g.name]})
        policies.append(
            {"id": g.name, "rules": ["egress_to_the_stack", *ids], "subjects": [g.name]}
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def zenoh_document(cfg: StackConfig, folder: KeyFolder, name: str) -> dict[str, Any]:
    """The Zenoh config of identity ``name`` (paths absolute: Zenoh reads them from its
    working directory)."""
    passwords = load_passwords(folder.passwords)
    if name not in passwords:
        raise SecurityError(f"{folder.passwords}: no password for {name!r}")
    cert, key = str(folder.cert(name).resolve()), str(folder.key(name).resolve())
    return {
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": str(folder.ca.resolve()),
                    "listen_certificate": cert,
                    "listen_private_key": key,
                    "connect_certificate": cert,
                    "connect_private_key": key,
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                    "close_link_on_expiration": True,
                },
            },
            "auth": {
                "usrpwd": {
                    "user": name,
                    "password": passwords[name],
                    "dictionary_file": str(folder.passwords.resolve()),
                }
            },
        },
        "access_control": access_control(cfg),
    }


def write_configs(loaded: LoadedStack, names: Iterable[str]) -> list[Path]:
    """Check the identities ``names`` and write each one's Zenoh config (0600: it holds its
    password); SecurityError in one line for a missing or bad file."""
    cfg, folder = loaded.config, loaded.keys
    unknown = [n for n in cfg.stack_services if n not in BY_NAME]
    if unknown:
        raise SecurityError(
            f"{loaded.path}: no service {unknown[0]!r} (known: {', '.join(BY_NAME)})"
        )
    known = identities(cfg)
    written = []
    for name in names:
        if name not in known:
            raise SecurityError(f"{loaded.path}: {name!r} is no identity of the stack")
        check_identity(folder, name)
        doc = zenoh_document(cfg, folder, name)
        path = folder.zenoh_config(name)
        write_private(path, (json.dumps(doc, indent=2) + "\n").encode())
        written.append(path)
    return written


# --- zennav keys -----------------------------------------------------------------------------


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _general_name(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def _pem_cert(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def make_keys(
    out: Path,
    names: Sequence[str],
    hosts: Sequence[str] = DEFAULT_HOSTS,
    days: int = CERT_DAYS,
    now: datetime.datetime | None = None,
) -> None:
    """A test CA in ``out``, and for each of ``names`` a certificate (common name the name,
    valid for ``hosts``) and its key, and a random password in ``out/passwords``. Refuses a
    folder that already holds a CA: it never replaces keys in use."""
    folder = KeyFolder(out)
    if folder.ca.exists() or folder.ca_key.exists():
        raise SecurityError(f"{out}: already holds a CA ({folder.ca.name}); pick another --out")
    t0 = (now or datetime.datetime.now(datetime.UTC)) - datetime.timedelta(minutes=5)
    t1 = t0 + datetime.timedelta(days=days)
    out.mkdir(parents=True, exist_ok=True)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = _name(f"zennav test CA {secrets.token_hex(4)}")
    usage = dict.fromkeys(
        ("content_commitment", "key_encipherment", "data_encipherment", "key_agreement"), False
    )
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(t0)
        .not_valid_after(t1)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
                **usage,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), False)
        .sign(ca_key, hashes.SHA256())
    )
    write_private(folder.ca_key, _pem_key(ca_key))
    folder.ca.write_bytes(_pem_cert(ca))
    sans = x509.SubjectAlternativeName([_general_name(h) for h in dict.fromkeys(hosts)])
    lines = []
    for name in names:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(_name(name))
            .issuer_name(ca_name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(t0)
            .not_valid_after(t1)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(sans, critical=False)
            .add_extension(
                x509.ExtendedKeyUsage(
                    [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
                ),
                critical=False,
            )
            .add_extension(
                x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), False
            )
            .sign(ca_key, hashes.SHA256())
        )
        write_private(folder.key(name), _pem_key(key))
        folder.cert(name).write_bytes(_pem_cert(cert))
        lines.append(f"{name}:{secrets.token_urlsafe(24)}\n")
    write_private(folder.passwords, "".join(lines).encode())
    os.chmod(out, 0o700)


def default_names() -> tuple[str, ...]:
    """Every service zennav knows, and ``up``: what `zennav keys` makes without a config."""
    return (*(s.name for s in SPECS), UP)


def endpoint_hosts(cfg: StackConfig) -> tuple[str, ...]:
    """The hosts of the stack's endpoints (what the certificates must name)."""
    return tuple(ep.split("/", 1)[1].rsplit(":", 1)[0].strip("[]") for ep in cfg.endpoints.values())
