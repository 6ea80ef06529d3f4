"""Signing key files: created 0600, never silently overwritten, refused when unsafe or of the wrong size."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

from station.link.keys import KEY_LENGTH_BYTES, KeyFileError, check_key, create_key_file, load_key_file


def test_created_key_has_mode_0600_and_loads_back(tmp_path):
    path = tmp_path / "station.key"
    key = create_key_file(path)
    assert len(key) == KEY_LENGTH_BYTES
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert load_key_file(path) == key


def test_two_installations_get_different_keys(tmp_path):
    assert create_key_file(tmp_path / "a.key") != create_key_file(tmp_path / "b.key")


def test_existing_key_is_not_overwritten_without_force(tmp_path):
    path = tmp_path / "k.key"
    key = create_key_file(path)
    with pytest.raises(KeyFileError, match="refusing to overwrite"):
        create_key_file(path)
    assert load_key_file(path) == key
    new = create_key_file(path, overwrite=True)
    assert load_key_file(path) == new != key
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_group_readable_key_is_refused_with_chmod_hint(tmp_path):
    path = tmp_path / "k.key"
    create_key_file(path)
    os.chmod(path, 0o640)
    with pytest.raises(KeyFileError, match="chmod 600"):
        load_key_file(path)


def test_wrong_size_and_missing_key_files_are_refused(tmp_path):
    short = tmp_path / "short.key"
    short.write_bytes(b"\x01" * 31)
    os.chmod(short, 0o600)
    with pytest.raises(KeyFileError, match="31 bytes"):
        load_key_file(short)
    with pytest.raises(KeyFileError, match="no such key file"):
        load_key_file(tmp_path / "absent.key")
    with pytest.raises(ValueError, match="32 bytes"):
        check_key(b"\x00" * 5)


def test_keygen_cli_writes_key_and_never_prints_it(tmp_path):
    path = tmp_path / "cli.key"
    run = subprocess.run([sys.executable, "-m", "station.link.keygen", str(path)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    key = load_key_file(path)
    assert key.hex() not in run.stdout + run.stderr
    again = subprocess.run([sys.executable, "-m", "station.link.keygen", str(path)], capture_output=True, text=True)
    assert again.returncode == 1 and "already exists" in again.stderr and "Traceback" not in again.stderr
    assert load_key_file(path) == key
