"""Ed25519 key pairs of roadside units: written by ``letvic keys``, read by ``letvic roadside`` / ``vehicle``.

A pair is two PEM files: ``NAME.key`` (the private key, PKCS#8, unencrypted, mode 0600; only the
roadside unit holds it) and ``NAME.pub`` (the public key, SubjectPublicKeyInfo; every vehicle that should
trust that unit is given it). A key's id - the first 8 bytes of the SHA-256 of its raw 32-byte public key -
travels in every message header, so that the vehicle picks the key to verify with; the signature, not the
id, is what proves the sender.
"""

from __future__ import annotations

import hashlib
import os
import stat
from dataclasses import dataclass
from pathlib import Path

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from letvic.errors import ConfigError, DataFormatError
from letvic.outputs import output_dir

#: bytes of a key id in a message header
KEY_ID_BYTES = 8
#: bytes of an Ed25519 signature
SIGNATURE_BYTES = 64
PRIVATE_SUFFIX = ".key"
PUBLIC_SUFFIX = ".pub"


def key_id(public_key: Ed25519PublicKey) -> bytes:
    """The 8-byte id of a public key (SHA-256 of its raw bytes, truncated)."""
    raw = public_key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return hashlib.sha256(raw).digest()[:KEY_ID_BYTES]


@dataclass(frozen=True)
class SigningKey:
    """A roadside unit's private key and its id."""

    private_key: Ed25519PrivateKey
    key_id: bytes

    def sign(self, data: bytes) -> bytes:
        """The 64-byte Ed25519 signature of ``data``."""
        return self.private_key.sign(data)

    @classmethod
    def generate(cls) -> SigningKey:
        key = Ed25519PrivateKey.generate()
        return cls(key, key_id(key.public_key()))

    def trusted(self) -> TrustedKey:
        """The public half, as a vehicle holds it."""
        return TrustedKey(self.private_key.public_key(), self.key_id)


@dataclass(frozen=True)
class TrustedKey:
    """A roadside unit's public key, given to the vehicle, and its id."""

    public_key: Ed25519PublicKey
    key_id: bytes

    def verifies(self, signature: bytes, data: bytes) -> bool:
        """Whether ``signature`` is this key's signature of ``data``."""
        try:
            self.public_key.verify(signature, data)
        except InvalidSignature:
            return False
        return True


def write_key_pair(out: str | Path, name: str = "roadside", overwrite: bool = False) -> tuple[Path, Path]:
    """Generate a key pair and write ``out/NAME.key`` (mode 0600) and ``out/NAME.pub`` (``out`` created); returns the
    two paths.

    Raises:
        ConfigError: ``name`` is not a plain file name, or a file exists and ``overwrite`` is False.
    """
    if not name or name in (".", "..") or "/" in name or os.sep in name or "\0" in name:
        raise ConfigError(f"--name {name!r}: expected a plain file name (no folder)")
    out = output_dir(out, "--out")
    private, public = out / f"{name}{PRIVATE_SUFFIX}", out / f"{name}{PUBLIC_SUFFIX}"
    for path in (private, public):
        if (path.exists() or path.is_symlink()) and not overwrite:
            raise ConfigError(f"--out {out}: {path} exists; pass --force to replace the key pair")
    key = Ed25519PrivateKey.generate()
    private_pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                    serialization.NoEncryption())
    public_pem = key.public_key().public_bytes(serialization.Encoding.PEM,
                                               serialization.PublicFormat.SubjectPublicKeyInfo)
    for path in (private, public):
        if path.exists() or path.is_symlink():
            path.unlink()
    fd = os.open(private, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(private_pem)
    os.chmod(private, 0o600)
    public.write_bytes(public_pem)
    return private, public


def _read(path: str | Path, what: str) -> bytes:
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(path, f"{what} file does not exist")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise DataFormatError(path, f"cannot read the {what} ({exc.strerror or exc})") from None


def load_signing_key(path: str | Path) -> SigningKey:
    """A private key written by :func:`write_key_pair`.

    Raises:
        DataFormatError: missing or unreadable, not an Ed25519 private key in PEM.
        ConfigError: readable by group or others (POSIX; ``chmod 600`` it).
    """
    data = _read(path, "private key")
    if os.name == "posix" and os.stat(path).st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(f"--key {path}: the private key is readable by others (mode "
                          f"{stat.S_IMODE(os.stat(path).st_mode):o}); chmod 600 it")
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise DataFormatError(path, f"not an unencrypted PEM private key ({str(exc).splitlines()[0][:120]})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise DataFormatError(path, f"expected an Ed25519 private key, got {type(key).__name__}")
    return SigningKey(key, key_id(key.public_key()))


def load_trusted_key(path: str | Path) -> TrustedKey:
    """A public key written by :func:`write_key_pair`.

    Raises:
        DataFormatError: missing or unreadable, not an Ed25519 public key in PEM.
    """
    data = _read(path, "public key")
    try:
        key = serialization.load_pem_public_key(data)
    except (ValueError, TypeError) as exc:
        raise DataFormatError(path, f"not a PEM public key ({str(exc).splitlines()[0][:120]})") from None
    if not isinstance(key, Ed25519PublicKey):
        raise DataFormatError(path, f"expected an Ed25519 public key, got {type(key).__name__}")
    return TrustedKey(key, key_id(key))
