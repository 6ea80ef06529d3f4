"""fig6_escort with the firmware library against Robotarium's simulator on the same job, alternated in one run.

``python -m hil.compare.bench --python PATH [--rounds N]``: PATH is the Python of a venv with
requirements-compare.txt (``make bench-compare`` makes build/compare-venv). Each round runs, in turn, Robotarium
with its barrier certificates, Robotarium without them (hil/compare/robotarium_escort.py) and ``python -m hil run
fig6_escort`` with and without run.mcap; it prints every round's real-time factor (simulated seconds per wall second
of the loop, start-up left out on both sides) and the medians with their ratios. What each side simulates differs
and is printed with it: timings here, never in tests.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROBOTARIUM_SCRIPT = Path(__file__).with_name("robotarium_escort.py")
RUN_TIMEOUT_S = 600.0
KINDS = ("robotarium, barrier certificates", "robotarium, no certificates", "clusterspace lib, --no-mcap",
         "clusterspace lib, run.mcap")
WHAT = {
    KINDS[0]: "3 kinematic unicycles at 30 Hz, a position controller, Robotarium's barrier certificates (QP)",
    KINDS[1]: "3 kinematic unicycles at 30 Hz, a position controller",
    KINDS[2]: "3 firmware cores at 100 Hz (estimator, avoidance, wheel PI), signed MAVLink radio model, sensors, "
              "the Python station at 20 Hz, physics sub-steps",
    KINDS[3]: "the same, writing run.mcap (both views)",
}


def _robotarium(python: str, mode: str) -> float:
    out = subprocess.run([python, str(ROBOTARIUM_SCRIPT), mode], capture_output=True, text=True, check=True,
                         timeout=RUN_TIMEOUT_S).stdout
    result = json.loads(out.strip().splitlines()[-1])
    return float(result["sim_s"]) / float(result["loop_wall_s"])


def _clusterspace(mcap: bool, out_dir: Path) -> float:
    cmd = [sys.executable, "-m", "hil", "run", "fig6_escort", "--out", str(out_dir), "--quiet"]
    subprocess.run(cmd + ([] if mcap else ["--no-mcap"]), check=True, timeout=RUN_TIMEOUT_S,
                   stdout=subprocess.DEVNULL)
    return float(json.loads((out_dir / "report.json").read_text())["real_time_factor"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil.compare.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--python", required=True, help="the Python of a venv with requirements-compare.txt")
    parser.add_argument("--rounds", type=int, default=3, help="alternated rounds (default 3)")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error("--rounds: must be at least 1")
    results: dict[str, list[float]] = {k: [] for k in KINDS}
    with tempfile.TemporaryDirectory(prefix="bench-compare-") as tmp:
        for k in range(args.rounds):
            results[KINDS[0]].append(_robotarium(args.python, "certs"))
            results[KINDS[1]].append(_robotarium(args.python, "none"))
            results[KINDS[2]].append(_clusterspace(False, Path(tmp) / f"plain{k}"))
            results[KINDS[3]].append(_clusterspace(True, Path(tmp) / f"mcap{k}"))
            print(f"round {k + 1}: " + ", ".join(f"{name} {results[name][-1]:.1f}x" for name in KINDS), flush=True)
    medians = {name: statistics.median(values) for name, values in results.items()}
    print("\n| what (300 s of a three-robot escort) | simulates | x real time (median, min-max) |")
    print("|---|---|---|")
    for name in KINDS:
        print(f"| {name} | {WHAT[name]} | {medians[name]:.1f}x ({min(results[name]):.1f}-{max(results[name]):.1f}) |")
    lib = medians[KINDS[2]]
    print(f"\nclusterspace lib (--no-mcap) / robotarium with certificates: {lib / medians[KINDS[0]]:.2f}; "
          f"/ robotarium without: {lib / medians[KINDS[1]]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
