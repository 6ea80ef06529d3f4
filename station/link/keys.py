"""MAVLink 2 signing keys: one 32-byte secret per installation, kept in a file of mode 0600.

The key is never printed or logged; only its file path and a short fingerprint (first 4 bytes of its SHA-256)
appear in messages, so two installations can be compared without revealing the key.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import stat
from pathlib import Path

KEY_LENGTH_BYTES = 32
KEY_FILE_MODE = 0o600


class KeyFileError(ValueError):
    """A key file is missing, malformed or unsafely readable; the message names the file and the reason."""


def fingerprint(key: bytes) -> str:
    """Short, non-secret identifier of a key (hex of the first 4 bytes of its SHA-256)."""
    return hashlib.sha256(key).hexdigest()[:8]


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key MAVProxy's `signing setup PASSPHRASE` uses: SHA-256 of the passphrase's ASCII bytes (MAVProxy
    encodes it as ASCII, and its command line takes one word). Raises KeyFileError for a passphrase that is not
    ASCII or holds spaces."""
    if not passphrase.isascii() or any(c.isspace() for c in passphrase):
        raise KeyFileError("the passphrase must be one word of ASCII, no spaces (MAVProxy's `signing setup "
                           "PASSPHRASE` takes one ASCII word)")
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def create_key_file(path: str | os.PathLike[str], *, overwrite: bool = False, key: bytes | None = None) -> bytes:
    """Create a key file at path with mode 0600 holding key (default: 32 new random bytes) and return the key.

    An existing file is never replaced unless overwrite=True (then it is replaced atomically).
    Raises KeyFileError when the file exists (and overwrite is False) or the directory does not exist.
    """
    target = Path(path)
    if not target.parent.is_dir():
        raise KeyFileError(f"{target}: directory {target.parent} does not exist")
    key = secrets.token_bytes(KEY_LENGTH_BYTES) if key is None else check_key(key)
    if overwrite:
        tmp = target.with_name(target.name + f".tmp{os.getpid()}")
        _write_exclusive(tmp, key)
        os.replace(tmp, target)
        return key
    try:
        _write_exclusive(target, key)
    except FileExistsError:
        raise KeyFileError(f"{target}: already exists; refusing to overwrite a signing key (remove it first)") from None
    return key


def _write_exclusive(path: Path, key: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, KEY_FILE_MODE)
    try:
        os.fchmod(fd, KEY_FILE_MODE)  # the umask may have removed bits; 0600 exactly
        os.write(fd, key)
    finally:
        os.close(fd)


def load_key_file(path: str | os.PathLike[str]) -> bytes:
    """Read a 32-byte key from path.

    Raises KeyFileError when the file does not exist, is not a regular file, is readable or writable by group or
    others (mode must be 0600 or 0400), or does not hold exactly 32 bytes.
    """
    target = Path(path)
    try:
        info = target.stat()
    except FileNotFoundError:
        hint = "create one with: python -m station.link.keygen PATH"
        raise KeyFileError(f"{target}: no such key file ({hint})") from None
    if not stat.S_ISREG(info.st_mode):
        raise KeyFileError(f"{target}: not a regular file")
    if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        mode = stat.S_IMODE(info.st_mode)
        raise KeyFileError(f"{target}: mode {mode:04o} lets group or others access the key; run chmod 600 {target}")
    data = target.read_bytes()
    if len(data) != KEY_LENGTH_BYTES:
        raise KeyFileError(f"{target}: holds {len(data)} bytes, a signing key has exactly {KEY_LENGTH_BYTES}")
    return data


def check_key(key: bytes) -> bytes:
    """Return key if it is exactly 32 bytes, else raise ValueError (without showing the key)."""
    if not isinstance(key, bytes | bytearray) or len(key) != KEY_LENGTH_BYTES:
        size = len(key) if isinstance(key, bytes | bytearray) else type(key).__name__
        raise ValueError(f"signing key must be {KEY_LENGTH_BYTES} bytes, got {size}")
    return bytes(key)
