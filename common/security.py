"""The secure profile's settings and files: what the ``security:`` section of a stack config
says, where its keys, certificates and generated Zenoh configs live, and the checks that turn
a bad key or certificate file into one line.

```yaml
security:
  enabled: true     # one key: TLS with mutual authentication, user/password, access control
  dir: keys         # what `zennav keys --out keys` made, relative to the config file
  clients: [alice]  # named clients, besides `up`, that may send goals
```

The folder holds, per identity NAME (every service of the stack, ``up`` and each client):
``NAME.crt`` (its certificate, common name NAME, signed by ``ca.crt``) and ``NAME.key`` (its
private key, mode 0600); ``ca.crt``; ``passwords`` (``user:password`` lines, 0600: the
dictionary every listener checks a connecting session against). `zennav security` (and
`zennav up`) write ``zenoh/NAME.json5`` there, each process's Zenoh config (its own
certificate, user and password, and the stack's access-control list); a service started by
hand reads its own. Those files hold a password, so they are 0600 too.

The checks of the certificates and keys are in common/identity.py (they need the
cryptography package, which a stack config without security does not).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

from common.config import ConfigError
from common.topics import TopicError, check_name

CA_CERT = "ca.crt"
CA_KEY = "ca.key"
PASSWORDS = "passwords"
GENERATED = "zenoh"  # the folder of the generated Zenoh configs, inside the keys folder
PRIVATE_MODE = 0o600
CERT_DAYS = 365  # [d] how long `zennav keys` certificates are valid (its --days)


class SecurityError(ConfigError):
    """A key, certificate or password file of the secure profile is missing or bad."""


@dataclass(frozen=True)
class SecurityConfig:
    """The secure profile; off by default (loopback, no authentication)."""

    enabled: bool = False  # [-] TLS with mutual auth, user/password and access control
    dir: str = "keys"  # [-] the folder of `zennav keys --out`, relative to the config file
    clients: tuple[str, ...] = ()  # [-] named clients besides `up` that may send goals

    def __post_init__(self) -> None:
        try:
            for c in self.clients:
                check_name("client", c)
        except TopicError as exc:
            raise ValueError(str(exc)) from None
        if len(set(self.clients)) != len(self.clients):
            raise ValueError(f"clients must be distinct, got {list(self.clients)}")


@dataclass(frozen=True)
class KeyFolder:
    """The files of the secure profile in one folder."""

    root: Path

    @property
    def ca(self) -> Path:
        return self.root / CA_CERT

    @property
    def ca_key(self) -> Path:
        return self.root / CA_KEY

    @property
    def passwords(self) -> Path:
        return self.root / PASSWORDS

    def cert(self, name: str) -> Path:
        return self.root / f"{check_name('identity', name)}.crt"

    def key(self, name: str) -> Path:
        return self.root / f"{check_name('identity', name)}.key"

    def zenoh_config(self, name: str) -> Path:
        """The generated Zenoh config of ``name`` (a service, ``up`` or a client)."""
        return self.root / GENERATED / f"{check_name('identity', name)}.json5"


def write_private(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` readable by its owner only (0600 from the start)."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, PRIVATE_MODE)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, PRIVATE_MODE)  # an existing file keeps its mode through O_CREAT


def read_file(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise SecurityError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None


def load_passwords(path: Path) -> dict[str, str]:
    """The ``user:password`` lines of ``path`` (Zenoh's usrpwd dictionary format)."""
    text = read_file(path, "passwords").decode("utf-8", errors="replace")
    mode = stat.S_IMODE(path.stat().st_mode)
    if mode & 0o077:
        raise SecurityError(f"{path}: passwords readable by others (mode {mode:04o}); chmod 600")
    users: dict[str, str] = {}
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        user, sep, password = line.partition(":")
        if not sep or not user.strip() or not password.strip():
            raise SecurityError(f"{path}:{i}: expected user:password")
        users[user.strip()] = password.strip()
    return users
