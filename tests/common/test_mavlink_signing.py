"""common.mavlink_signing: the key file's three forms."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import pytest

from common.mavlink_signing import MAVLINK_EPOCH, read_signing_key, signing_timestamp


def test_raw_hex_and_passphrase_keys(tmp_path: Path) -> None:
    raw = bytes(range(32))
    (tmp_path / "raw").write_bytes(raw)
    assert read_signing_key(tmp_path / "raw") == raw
    (tmp_path / "hex").write_text(raw.hex() + "\n")
    assert read_signing_key(tmp_path / "hex") == raw
    (tmp_path / "pass").write_text("correct horse battery staple\n")
    assert (
        read_signing_key(tmp_path / "pass")
        == hashlib.sha256(b"correct horse battery staple").digest()
    )


def test_an_empty_key_file_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "empty").write_text("\n")
    with pytest.raises(ValueError, match="empty signing key file"):
        read_signing_key(tmp_path / "empty")


def test_the_signing_clock_counts_10_us_from_2015() -> None:
    before = time.time()
    stamp = signing_timestamp()
    after = time.time()
    assert (before - MAVLINK_EPOCH) * 1e5 - 1 <= stamp <= (after - MAVLINK_EPOCH) * 1e5
    assert MAVLINK_EPOCH == 1420070400  # 2015-01-01 00:00:00 UTC
