"""The MAVLink 2 signing key file, read the same way by the bridge and the emulator."""

from __future__ import annotations

import hashlib
from pathlib import Path

KEY_BYTES = 32  # a MAVLink 2 secret key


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
