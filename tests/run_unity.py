"""Run Unity test binaries (on the host or through a runner such as QEMU) and record their counts.

Usage: run_unity.py --label NAME [--runner 'CMD {}'] [--timeout S] BINARY...

Each binary's output is shown as it is; its Unity summary line ("N Tests M Failures K Ignored") is parsed
and the totals are written to RESULTS/unity-NAME.json for tests/summarize.py. Exit 1 when any binary fails,
crashes, times out or prints no summary.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

SUMMARY_RE = re.compile(r"^(\d+) Tests (\d+) Failures (\d+) Ignored", re.MULTILINE)


def run_one(command: list[str], timeout_s: float) -> tuple[int, int, bool, str]:
    """Run one test binary; return (tests, failures, ok, output)."""
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired as exc:
        out = (exc.stdout or b"").decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        return 0, 1, False, out + f"\n[timed out after {timeout_s} s]\n"
    output = proc.stdout + proc.stderr
    match = SUMMARY_RE.search(output)
    if match is None:
        return 0, 1, False, output + f"\n[no Unity summary; exit status {proc.returncode}]\n"
    tests, failures = int(match.group(1)), int(match.group(2))
    ok = proc.returncode == 0 and failures == 0
    if proc.returncode != 0 and failures == 0:
        failures = 1
    return tests, failures, ok, output


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--label", required=True)
    parser.add_argument("--runner", default="{}", help="command template; {} is the binary")
    parser.add_argument("--timeout", type=float, default=120.0)
    parser.add_argument("--results", default="build/test-results")
    parser.add_argument("binaries", nargs="+")
    args = parser.parse_args()

    total_tests = total_failures = 0
    all_ok = True
    for binary in args.binaries:
        command = [part.replace("{}", binary) for part in shlex.split(args.runner)]
        tests, failures, ok, output = run_one(command, args.timeout)
        print(f"--- {args.label}: {Path(binary).name}")
        print(output.rstrip())
        total_tests += tests
        total_failures += failures
        all_ok = all_ok and ok
    passed = total_tests - total_failures if total_tests >= total_failures else 0
    print(f"unity ({args.label}): {passed} passed, {total_failures} failed")
    results = Path(args.results)
    results.mkdir(parents=True, exist_ok=True)
    (results / f"unity-{args.label}.json").write_text(
        json.dumps({"label": args.label, "passed": passed, "failed": total_failures})
    )
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
