"""`zennav keys` and `zennav security`: the secure profile's test keys, and each process's
Zenoh config from them (zennav/security.py).

``zennav keys --out DIR`` makes a test CA and, for every identity, a certificate (common
name = the identity), its private key (0600) and a password (DIR/passwords, 0600). The
identities are those of ``--config`` (its services, ``up`` and its clients), or every
service zennav knows and ``up``; ``--client NAME`` adds more. The certificates name
127.0.0.1, localhost, the hosts of the config's endpoints and each ``--host``.

``zennav security --config FILE [NAME ...]`` writes ``<security.dir>/zenoh/NAME.json5`` for
the named identities (default: every identity whose key is in the folder), which a service
started by hand reads. `zennav up` writes those of the processes it starts itself.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from common.security import CERT_DAYS
from common.stack import load_stack
from common.topics import TopicError, check_name
from zennav.errors import CliError


def add_parser(sub: Any) -> None:
    k = sub.add_parser(
        "keys",
        help="make a test CA, certificates, keys and passwords for the secure profile",
        description="A test CA and one certificate, key and password per identity.",
    )
    k.add_argument("--out", type=Path, required=True, help="the folder (security.dir)")
    k.add_argument("--config", type=Path, default=None, help="stack YAML: its identities")
    k.add_argument("--client", action="append", default=[], metavar="NAME", help="one more")
    k.add_argument("--host", action="append", default=[], help="a name the certificates carry")
    k.add_argument("--days", type=int, default=CERT_DAYS, help=f"[d] (default {CERT_DAYS})")
    k.set_defaults(func=keys_cmd)
    s = sub.add_parser(
        "security",
        help="write each process's Zenoh config of a secure stack",
        description="TLS, user/password and the access-control list, per identity.",
    )
    s.add_argument("--config", type=Path, required=True, help="stack YAML with security:")
    s.add_argument("names", nargs="*", metavar="NAME", help="identities (default: all here)")
    s.set_defaults(func=security_cmd)


def keys_cmd(args: argparse.Namespace) -> int:
    # here, not at the top: the cryptography package only for the commands that need it
    from zennav.security import DEFAULT_HOSTS, default_names, endpoint_hosts, identities, make_keys

    hosts = list(DEFAULT_HOSTS) + list(args.host)
    if args.config is not None:
        cfg = load_stack(args.config).config
        names = list(identities(cfg))
        hosts += endpoint_hosts(cfg)
    else:
        names = list(default_names())
    try:
        for n in args.client:
            check_name("client", n)
    except TopicError as exc:
        raise CliError(f"--client: {exc}") from None
    names += [n for n in args.client if n not in names]
    if not 0 < args.days <= 3650:
        raise CliError(f"--days must be 1..3650, got {args.days}")
    make_keys(args.out, names, hosts, days=args.days)
    print(f"{args.out}: a CA and {len(names)} identities ({', '.join(names)})")
    print(f"keep {args.out / 'ca.key'} apart: it signs new identities")
    return 0


def security_cmd(args: argparse.Namespace) -> int:
    from zennav.security import identities, write_configs

    loaded = load_stack(args.config)
    if not loaded.config.security.enabled:
        raise CliError(f"{loaded.path}: security.enabled is false")
    folder = loaded.keys
    names = list(args.names) or [n for n in identities(loaded.config) if folder.key(n).exists()]
    if not names:
        raise CliError(f"{folder.root}: no identity's key (make them with `zennav keys`)")
    for p in write_configs(loaded, names):
        sys.stdout.write(f"{p}\n")
    return 0
