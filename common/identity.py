"""The checks of an identity's certificate and key (the secure profile, common/security.py):
each failure is one line naming the file."""

from __future__ import annotations

import datetime
import stat
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec, ed25519, padding, rsa
from cryptography.hazmat.primitives.asymmetric.types import PrivateKeyTypes
from cryptography.x509.oid import NameOID

from common.security import KeyFolder, SecurityError, read_file


def load_cert(path: Path) -> x509.Certificate:
    """The PEM certificate in ``path``; SecurityError in one line."""
    try:
        return x509.load_pem_x509_certificate(read_file(path, "certificate"))
    except ValueError as exc:
        raise SecurityError(f"{path}: not a PEM certificate ({exc})") from None


def load_key(path: Path) -> PrivateKeyTypes:
    """The unencrypted PEM private key in ``path``, which must be private to its owner."""
    data = read_file(path, "private key")
    mode = stat.S_IMODE(path.stat().st_mode)
    if mode & 0o077:
        raise SecurityError(
            f"{path}: private key readable by others (mode {mode:04o}); chmod 600 it"
        )
    try:
        return serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise SecurityError(f"{path}: not an unencrypted PEM private key ({exc})") from None


def common_name(cert: x509.Certificate) -> str | None:
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    value = names[0].value if names else None
    return value if isinstance(value, str) else None


def _signed_by(cert: x509.Certificate, ca: x509.Certificate) -> bool:
    public = ca.public_key()
    sig, data, hash_alg = cert.signature, cert.tbs_certificate_bytes, cert.signature_hash_algorithm
    try:
        if isinstance(public, ec.EllipticCurvePublicKey) and hash_alg is not None:
            public.verify(sig, data, ec.ECDSA(hash_alg))
        elif isinstance(public, rsa.RSAPublicKey) and hash_alg is not None:
            public.verify(sig, data, padding.PKCS1v15(), hash_alg)
        elif isinstance(public, ed25519.Ed25519PublicKey):
            public.verify(sig, data)
        else:
            return False
    except InvalidSignature:
        return False
    return cert.issuer == ca.subject


def _public_bytes(key: object) -> bytes:
    public = key.public_key()  # type: ignore[attr-defined]
    data: bytes = public.public_bytes(
        serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo
    )
    return data


def check_identity(folder: KeyFolder, name: str, now: datetime.datetime | None = None) -> None:
    """SecurityError (one line naming the file) unless ``name``'s certificate and key are
    readable, match each other, carry the common name ``name``, are signed by the folder's
    CA and are valid now."""
    ca = load_cert(folder.ca)
    cert_path = folder.cert(name)
    cert = load_cert(cert_path)
    key = load_key(folder.key(name))
    cn = common_name(cert)
    if cn != name:
        raise SecurityError(f"{cert_path}: common name {cn!r}, expected {name!r}")
    if not _signed_by(cert, ca):
        raise SecurityError(f"{cert_path}: not signed by {folder.ca}")
    if _public_bytes(key) != _public_bytes(cert):
        raise SecurityError(f"{folder.key(name)}: does not match {cert_path}")
    t = now or datetime.datetime.now(datetime.UTC)
    if not (cert.not_valid_before_utc <= t <= cert.not_valid_after_utc):
        raise SecurityError(
            f"{cert_path}: valid {cert.not_valid_before_utc:%Y-%m-%d} to "
            f"{cert.not_valid_after_utc:%Y-%m-%d} only"
        )
