"""The MAVLink 2 signing key file, read the same way by the bridge and the emulator, and the
signing clock."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

KEY_BYTES = 32  # a MAVLink 2 secret key
MAVLINK_EPOCH = 1420070400  # [s] 2015-01-01 UTC, where MAVLink signing timestamps start


def signing_timestamp() -> int:
    """[10 us] now on MAVLink's signing clock (a peer refuses timestamps that go back)."""
    return int((time.time() - MAVLINK_EPOCH) * 1e5)


def read_signing_key(path: Path) -> bytes:
    """The 32-byte key in ``path``: 32 raw bytes, 64 hex digits, or a passphrase (its
    SHA-256, as MAVProxy's ``signing setup PASSPHRASE`` makes the key). ValueError for an
    empty file; OSError when it cannot be read."""
    data = path.read_bytes()
    if len(data) == KEY_BYTES:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if not text:
        raise ValueError(f"{path}: empty signing key file")
    return hashlib.sha256(text).digest()
