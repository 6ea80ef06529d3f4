"""Draws docs/architecture.png, the picture of docs/architecture.md: the parts, the HIL's rooms and who imports whom.

    .venv/bin/python docs/architecture.py        # rewrites docs/architecture.png (commit it with the change)
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

OUT = Path(__file__).with_name("architecture.png")

# name: (x, y, width, height, colour, title, lines)
BOXES = {
    "protocol": (0.2, 8.3, 6.2, 1.5, "#f3e3c3", "protocol/  (the one source of shared facts)",
                 "clusterspace.xml: messages and CS_* enums (status bits, ids, CAN priorities)\n"
                 "constants.toml: control period, robot model, limits, message priorities\n"
                 "vectors/: the same bytes checked in C and Python"),
    "firmware": (0.2, 4.6, 3.0, 3.1, "#d9e8f5", "firmware/  (C99, per robot)",
                 "core/: robot (estimator, avoidance,\n  velocity tracking, wheel PI), link,\n"
                 "  session (boot nonces), mav_codec\n  (resynchronising), canfd_stream,\n  app\n"
                 "hal/: the only door to hardware\nports/host, ports/mps2 (Cortex-M4)\n"
                 "build/generated/c: mavgen headers,\n  cs_constants.h"),
    "station": (3.5, 4.6, 2.9, 3.1, "#dff0d8", "station/  (Python)",
                "cluster, cluster_n (N robots),\nformation, control, avoidance,\ntrajectory, tracker, missions,\n"
                "cycle, fleet (sessions), runtime, cli\n"
                "constants (reads protocol/)\nvalidation (settings, TOML, CLI)\nlink/: codec (resync), dialect,\n"
                "  url, serial/TCP and CAN FD links"),
    "run": (6.9, 7.3, 3.0, 2.5, "#ead1f0", "hil/run",
            "scenario (TOML), firmware\n(processes), sim (lockstep run,\nRunControl), serve (real time),\ncli, bench"),
    "faults": (10.3, 7.3, 2.6, 2.5, "#f5d5d5", "hil/faults",
               "schedule ([[faults]]),\ninjector (through\nRunControl only),\n"
               "rogue node, spoofer\n(fake fixes, headers)"),
    "report": (10.3, 4.2, 2.6, 2.6, "#fbe9c9", "hil/report",
               "record: Timeline,\nEventKind, RunRecord\nmetrics, summary\n(report.json), plot"),
    "links": (6.9, 4.2, 3.0, 2.6, "#d5ecec", "hil/links",
              "radio (modem channel,\npty/TCP endpoints), canbus\n(sim-time model, bus server,\n"
              "python-can interface),\n"
              "lockstep, station_link"),
    "sweep": (6.9, 10.0, 6.0, 1.45, "#e3e0f7", "hil/sweep  (Monte Carlo sweeps: python -m hil sweep)",
              "spec: sweep files, dotted paths, seeds, keys; trial: one run (local or Ray)\n"
              "local workers and ray_backend, chosen by name; results: resume, trials.csv\n"
              "summary, plots (statistics: hil/report/stats.py); cli, bench"),
    "model": (6.9, 1.6, 6.0, 1.75, "#e6e6e6", "hil/model  (pure simulation, integer microseconds)",
              "world: robots, obstacles, contacts, safety monitor; targets: scripted, evasive\n"
              "sensors: encoders, gyro, compass, UWB (schedules from counts)\n"
              "hil/native (C, ctypes): physics sub-steps, contact check, lockstep framing"),
}
# (from, to, label[, (start, end)]): "from" uses "to"; start and end points where the boxes' sides would cross others.
ARROWS = [
    ("run", "faults", ""), ("run", "links", ""), ("run", "report", ""), ("run", "model", ""),
    ("faults", "report", "record"), ("faults", "links", ""), ("links", "model", ""), ("report", "model", ""),
    ("firmware", "protocol", "generated at build"), ("station", "protocol", "read at import"),
    ("run", "station", "StationRuntime in the loop"),
    ("sweep", "run", "", ((8.4, 10.0), (8.4, 9.8))), ("sweep", "report", "", ((10.1, 10.0), (10.3, 6.8))),
]


def _anchor(name: str, towards: str) -> tuple[float, float]:
    x, y, w, h = BOXES[name][:4]
    tx, ty, tw, th = BOXES[towards][:4]
    cx, cy, ox, oy = x + w / 2, y + h / 2, tx + tw / 2, ty + th / 2
    if abs(ox - cx) * h > abs(oy - cy) * w:  # leave by the left or right side
        return (x + w if ox > cx else x, min(max(oy, y + 0.2), y + h - 0.2))
    return (min(max(ox, x + 0.2), x + w - 0.2), y + h if oy > cy else y)


def draw(out: Path = OUT) -> Path:
    fig, ax = plt.subplots(figsize=(13.5, 10.2), dpi=100)
    for x, y, w, h, colour, title, text in BOXES.values():
        ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.03,rounding_size=0.12", fc=colour,
                                    ec="0.3", lw=1.2))
        ax.text(x + 0.12, y + h - 0.12, title, ha="left", va="top", fontsize=10.5, weight="bold")
        ax.text(x + 0.12, y + h - 0.48, text, ha="left", va="top", fontsize=8.6, linespacing=1.35)
    for a, b, label, *through in ARROWS:
        start, end = through[0] if through else (_anchor(a, b), _anchor(b, a))
        ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=14, lw=1.1, color="0.25",
                                     connectionstyle="arc3,rad=0.0"))
        if label:
            ax.text((start[0] + end[0]) / 2, (start[1] + end[1]) / 2 + 0.08, label, fontsize=8, ha="center",
                    color="0.2", style="italic", bbox={"fc": "white", "ec": "none", "pad": 1.0})
    ax.text(6.9, 11.75, "hil/  (Python): rooms; an arrow means \"imports\"; no circles", fontsize=10.5,
            weight="bold")
    ax.text(0.2, 3.9, "The robots' firmware runs as real processes (or in QEMU) in lockstep with the HIL\n"
                      "(docs/lockstep.md); the station runs inside the HIL (hil run) or apart (hil serve).\n"
                      "Links: MAVLink 2, signed, over a radio-modem stream or CAN FD.", fontsize=9, va="top")
    ax.set_xlim(0, 13.1)
    ax.set_ylim(1.4, 12.1)
    ax.set_axis_off()
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(draw())
