"""Create a MAVLink 2 signing key file: python -m station.link.keygen PATH [--force] [--passphrase].

Writes 32 random bytes with mode 0600 and prints the path and the key's fingerprint (never the key). With
--passphrase the key is derived from a passphrase instead, the way MAVProxy's `signing setup PASSPHRASE` derives its
key (SHA-256 of the passphrase, ASCII), so that MAVProxy and this installation share the key. The passphrase
is read from the terminal (asked twice) or, without one, from the first line of standard input; never from the
command line, where other users could see it.
"""

from __future__ import annotations

import argparse
import getpass
import sys

from station.link.keys import KeyFileError, create_key_file, fingerprint, key_from_passphrase

MIN_PASSPHRASE_CHARS = 8


def _read_passphrase() -> str:
    if sys.stdin.isatty():
        first = getpass.getpass("passphrase: ")
        if getpass.getpass("passphrase again: ") != first:
            raise KeyFileError("the two passphrases differ")
        return first
    return sys.stdin.readline().rstrip("\r\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m station.link.keygen", description=__doc__.splitlines()[0])
    parser.add_argument("path", help="key file to create (must not exist unless --force)")
    parser.add_argument("--force", action="store_true", help="replace an existing key file")
    parser.add_argument("--passphrase", action="store_true",
                        help="derive the key from a passphrase as MAVProxy's `signing setup` does (read from the "
                             "terminal or standard input)")
    args = parser.parse_args(argv)
    try:
        key = None
        if args.passphrase:
            phrase = _read_passphrase()
            if len(phrase) < MIN_PASSPHRASE_CHARS:
                raise KeyFileError(f"the passphrase must have at least {MIN_PASSPHRASE_CHARS} characters")
            key = key_from_passphrase(phrase)
        key = create_key_file(args.path, overwrite=args.force, key=key)
    except KeyFileError as exc:
        print(f"keygen: {exc}", file=sys.stderr)
        return 1
    how = "from the passphrase, as MAVProxy's signing setup" if args.passphrase else "random"
    print(f"keygen: wrote {args.path} (mode 0600, {how}, fingerprint {fingerprint(key)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
