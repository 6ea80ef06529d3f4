"""Create a MAVLink 2 signing key file: python -m station.link.keygen PATH [--force].

Writes 32 random bytes with mode 0600 and prints the path and the key's fingerprint (never the key).
"""

from __future__ import annotations

import argparse
import sys

from station.link.keys import KeyFileError, create_key_file, fingerprint


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m station.link.keygen", description=__doc__.splitlines()[0])
    parser.add_argument("path", help="key file to create (must not exist unless --force)")
    parser.add_argument("--force", action="store_true", help="replace an existing key file")
    args = parser.parse_args(argv)
    try:
        key = create_key_file(args.path, overwrite=args.force)
    except KeyFileError as exc:
        print(f"keygen: {exc}", file=sys.stderr)
        return 1
    print(f"keygen: wrote {args.path} (mode 0600, fingerprint {fingerprint(key)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
