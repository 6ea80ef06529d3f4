"""Measure the spread of the figures the HIL tests bound, over several seeds, to set each bound from data
(at most about 1.5 times the worst value measured; the tests write the seeds and the spread beside each bound).

    python -m tests.hil.spread --seeds 1-5 [--missions] [--faults] [--json FILE]

Prints, per scenario and figure, the minimum and maximum over the seeds. Runs the real firmware (make firmware).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from tests.hil import runs

FAULTS = ("nominal", "radio_loss_10", "radio_loss_30", "radio_outage", "station_kill", "firmware_restart",
          "uwb_outage", "target_lost")


def mission_figures(report: dict[str, Any]) -> dict[str, float]:
    tr, sh = report["tracking"], report["shape"]
    out = {f"tracking.{k}": tr[k] for k in ("rms_x_m", "rms_y_m", "max_error_m", "measured_rms_x_m",
                                              "measured_rms_y_m")}
    out.update({f"shape.{k}": sh[k] for k in ("rms_p_m", "rms_q_m", "rms_beta_rad", "max_p_m", "max_q_m",
                                               "max_beta_rad")})
    out.update({f"shape.last_10s.{k}": sh["last_10s"][k] for k in ("rms_p_m", "rms_q_m", "rms_beta_rad", "max_p_m",
                                                                     "max_q_m")})
    for k in ("min_target_distance_m", "min_robot_distance_m", "min_obstacle_distance_m"):
        if report.get(k) is not None:
            out[k] = report[k]
    if report.get("entrapment"):
        out["entrapment.outside_samples"] = report["entrapment"].get("outside_samples", 0)
    return out


def fault_figures(report: dict[str, Any]) -> dict[str, float]:
    out = mission_figures(report)
    for i, m in enumerate(report.get("faults", {}).get("measurements", [])):
        for k, v in m.items():
            if isinstance(v, int | float) and not isinstance(v, bool):
                out[f"m{i}.{k}"] = v
            elif isinstance(v, dict):
                out.update({f"m{i}.{k}.{kk}": vv for kk, vv in v.items() if isinstance(vv, int | float)})
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                for rk in v[0]:
                    vals = [r[rk] for r in v if isinstance(r.get(rk), int | float)]
                    if vals:
                        out[f"m{i}.robots.{rk}.max"] = max(vals)
                        out[f"m{i}.robots.{rk}.min"] = min(vals)
    return out


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-5", type=_seeds)
    p.add_argument("--missions", action="store_true")
    p.add_argument("--faults", action="store_true")
    p.add_argument("--only", nargs="*", default=None, help="scenario names")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    table: dict[str, dict[str, list[float]]] = {}
    jobs = ([("mission", n) for n in runs.MISSIONS] if args.missions else []) + (
        [("fault", n) for n in FAULTS] if args.faults else [])
    if args.only:
        jobs = [j for j in jobs if j[1] in args.only]
    with tempfile.TemporaryDirectory(prefix="spread-") as tmp:
        for kind, name in jobs:
            for seed in args.seeds:
                out = Path(tmp) / f"{name}-{seed}"
                if kind == "mission":
                    report, _ = runs.mission(name, out, seed=seed)
                    figures = mission_figures(report)
                else:
                    report, _ = runs.fault(name, out, seed=seed)
                    figures = fault_figures(report)
                for k, v in figures.items():
                    if v is not None:
                        table.setdefault(name, {}).setdefault(k, []).append(float(v))
                print(f"{name} seed {seed} done", file=sys.stderr, flush=True)
    for name, figs in table.items():
        print(name)
        for k, vals in figs.items():
            print(f"  {k:45s} {min(vals):10.4f} .. {max(vals):10.4f}")
    if args.json:
        Path(args.json).write_text(json.dumps(table, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
