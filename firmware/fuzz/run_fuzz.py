"""Run the libFuzzer harnesses of firmware/fuzz/: first their regression inputs, then each for a given time.

Usage: run_fuzz.py --seconds N --seeds DIR --corpus DIR --findings DIR [--regressions DIR] [--results DIR] BIN...

For each harness binary NAME (fuzz_NAME): every file of REGRESSIONS/NAME/ is run once (a crash there fails);
then libFuzzer runs for N seconds on CORPUS/NAME (kept between runs, grown by the fuzzer) seeded from SEEDS/NAME,
with SEEDS/mavlink.dict, writing crash inputs to FINDINGS/NAME/. Prints executions and findings per harness.
With --results, writes RESULTS/unity-fuzz.json ({"label", "passed", "failed"}: one count per harness) for
tests/summarize.py. Exit 1 when any harness crashed, broke an invariant or did not run.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

EXECS_RE = re.compile(r"^stat::number_of_executed_units:\s*(\d+)", re.MULTILINE)
FINDING_PREFIXES = ("crash-", "leak-", "timeout-", "oom-", "slow-unit-")


def harness_name(binary: Path) -> str:
    return binary.name.removeprefix("fuzz_")


def run_regressions(binary: Path, directory: Path) -> tuple[bool, int, str]:
    inputs = sorted(p for p in directory.glob("*") if p.is_file()) if directory.is_dir() else []
    if not inputs:
        return True, 0, ""
    proc = subprocess.run([str(binary), *map(str, inputs)], capture_output=True, text=True, timeout=120, check=False)
    return proc.returncode == 0, len(inputs), proc.stdout + proc.stderr


def run_fuzzer(binary: Path, seconds: int, corpus: Path, seeds: Path, findings: Path,
               dictionary: Path) -> tuple[int, int, list[str], str]:
    """Returns (exit status, executions, new finding files, output)."""
    corpus.mkdir(parents=True, exist_ok=True)
    findings.mkdir(parents=True, exist_ok=True)
    before = {p.name for p in findings.iterdir()}
    command = [str(binary), f"-max_total_time={seconds}", "-timeout=10", "-rss_limit_mb=1024",
               "-print_final_stats=1", f"-artifact_prefix={findings}/", str(corpus)]
    if dictionary.is_file():
        command.insert(1, f"-dict={dictionary}")
    if seeds.is_dir():
        command.append(str(seeds))
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=seconds + 120, check=False)
        status, output = proc.returncode, proc.stdout + proc.stderr
    except subprocess.TimeoutExpired as exc:
        status, output = -1, f"{exc}\n"
    match = EXECS_RE.search(output)
    executions = int(match.group(1)) if match else 0
    new = sorted(p.name for p in findings.iterdir() if p.name not in before and p.name.startswith(FINDING_PREFIXES))
    return status, executions, new, output


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=60)
    parser.add_argument("--seeds", type=Path, required=True)
    parser.add_argument("--corpus", type=Path, required=True)
    parser.add_argument("--findings", type=Path, required=True)
    parser.add_argument("--regressions", type=Path)
    parser.add_argument("--results", type=Path)
    parser.add_argument("binaries", nargs="+", type=Path)
    args = parser.parse_args()
    if args.seconds < 1:
        print("run_fuzz: --seconds must be at least 1", file=sys.stderr)
        return 2

    passed = failed = 0
    for binary in args.binaries:
        name = harness_name(binary)
        ok = True
        if args.regressions is not None:
            reg_ok, reg_count, reg_out = run_regressions(binary, args.regressions / name)
            if not reg_ok:
                print(reg_out.rstrip())
            print(f"fuzz {name}: {reg_count} regression inputs {'pass' if reg_ok else 'FAIL'}")
            ok = reg_ok
        status, executions, new, output = run_fuzzer(binary, args.seconds, args.corpus / name, args.seeds / name,
                                                     args.findings / name, args.seeds / "mavlink.dict")
        corpus_size = sum(1 for _ in (args.corpus / name).iterdir())
        if status != 0 or new or executions == 0:
            print(output.rstrip()[-6000:])
            ok = False
        print(f"fuzz {name}: {executions} executions in {args.seconds} s, corpus {corpus_size} inputs, "
              f"{len(new)} findings{': ' + ', '.join(str(args.findings / name / f) for f in new) if new else ''}"
              f"{'' if status == 0 else f' (exit status {status})'}")
        passed += ok
        failed += not ok
    print(f"fuzz: {passed} passed, {failed} failed")
    if args.results is not None:
        args.results.mkdir(parents=True, exist_ok=True)
        (args.results / "unity-fuzz.json").write_text(json.dumps({"label": "fuzz", "passed": passed,
                                                                   "failed": failed}))
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
