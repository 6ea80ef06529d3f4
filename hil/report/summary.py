"""report.json of a finished run, its one-screen summary, and the trajectory picture, all from its RunRecord."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hil.report import metrics as rep
from hil.report.plot import plot_trajectory
from hil.report.record import EventKind, RunRecord

REPORT_VERSION = 1
MAX_LISTED = 20  # collisions and avoidance violations listed in full
MAX_EVENTS = 50


def _link_block(record: RunRecord) -> dict[str, Any]:
    status = record.final_status
    rejected_station = status.link_rejected if status is not None else 0
    rejected_robots = sum(sum(r.rx_rejected.values()) for r in status.robots) if status is not None else 0
    link = record.link
    block: dict[str, Any] = {"kind": link.kind, "rejected": rejected_station + rejected_robots,
                             "rejected_by_station": rejected_station, "rejected_by_robots": rejected_robots}
    if link.kind == "serial":
        block.update(utilization=link.utilization, packets_sent=link.packets_sent, packets_lost=link.packets_lost,
                     bytes_sent=link.bytes_sent, bytes_overflow=link.bytes_overflow,
                     bytes_corrupted=link.bytes_corrupted, baud=link.baud)
    else:
        block.update(utilization=link.utilization, packets_sent=link.packets_sent, packets_lost=0,
                     malformed=link.malformed, bitrate=link.bitrate, data_bitrate=link.data_bitrate)
    if status is not None:
        block["station_sent"] = status.sent
        block["station_received"] = status.received
        # Every drop by reason: the station's link, the target fixes, and each robot's last CS_LINK_STATUS.
        block["station_counters"] = status.link.as_dict()
        block["fixes_used"] = status.fixes_used
        block["fixes_rejected"] = status.fixes_rejected
        block["robot_link_status"] = {str(r.robot_id): r.link_status for r in status.robots}
    return block


def build_report(record: RunRecord) -> dict[str, Any]:
    """The report of a finished run (docs/report.md lists the fields); NaN and infinities become null."""
    tl = record.timeline
    t = np.array(tl.t_s)
    robots = np.array(tl.robots)[:, :, :2] if tl.robots else np.zeros((0, record.robot_count, 2))
    target = np.array(tl.target).reshape(-1, 2)
    truth = rep.tracking_errors(t, robots, target, record.from_s)
    measured = rep.measured_tracking_errors(tl.uwb, record.robot_count, record.from_s)
    names = rep.shape_names(record.robot_count)
    units = ["m" if k < record.robot_count - 1 else "rad" for k in range(len(names))]
    shape_target = {f"{name}_{unit}": v for name, unit, v in zip(names, units, record.shape, strict=True)}
    closest = rep.robot_distance_summary(robots)
    wall = record.wall_time_s
    report: dict[str, Any] = {
        "version": REPORT_VERSION,
        "scenario": record.scenario,
        "mission": record.mission,
        "mission_kind": record.mission_kind,
        "seed": record.seed,
        "firmware": record.firmware,
        "sim_time_s": record.sim_time_s,
        "wall_time_s": wall,
        "real_time_factor": record.sim_time_s / wall if wall > 0 else math.nan,
        "wall_breakdown_s": {k: round(v, 3) for k, v in record.wall_breakdown_s.items()},
        "tracking": {
            "from_s": record.from_s,
            "rms_x_m": truth["rms_x_m"], "rms_y_m": truth["rms_y_m"],
            "mse_x_m2": truth["mse_x_m2"], "mse_y_m2": truth["mse_y_m2"],
            "max_error_m": truth["max_error_m"],
            "measured_mse_x_m2": measured["mse_x_m2"], "measured_mse_y_m2": measured["mse_y_m2"],
            "measured_rms_x_m": measured["rms_x_m"], "measured_rms_y_m": measured["rms_y_m"],
            "measured_epochs": measured["epochs"],
            "measured_gate_m": rep.MEASURED_GATE_M,
            "measured_epochs_gated_out": measured["epochs_gated_out"],
            "measured_raw_mse_x_m2": measured["raw_mse_x_m2"], "measured_raw_mse_y_m2": measured["raw_mse_y_m2"],
        },
        "robot_count": record.robot_count,
        "shape": {"target": shape_target, "names": list(names),
                  **rep.shape_errors(t, robots, record.shape, record.from_s, record.signed_beta),
                  "last_10s": rep.shape_errors(t, robots, record.shape,
                                               max(record.from_s, record.sim_time_s - 10.0), record.signed_beta)},
        "min_target_distance_m": record.min_target_distance_m,
        "min_robot_distance_m": record.min_robot_distance_m,
        "min_robot_distance_pair": closest["robots"],
        "min_obstacle_distance_m": record.min_obstacle_distance_m if record.obstacles else None,
        "robot_travel_m": [float(v) for v in np.sum(np.hypot(*np.diff(robots, axis=0).transpose(2, 0, 1)), axis=0)]
        if len(robots) > 1 else [0.0] * record.robot_count,
        "collisions": len(record.contacts),
        "collision_list": [{"t_s": c.t_s, "kind": c.kind, "a": c.a, "b": c.b, "distance_m": c.distance_m}
                           for c in record.contacts[:MAX_LISTED]],
        "avoidance_violations": len(record.violations),
        "avoidance_violation_list": [{"t_s": v.t_s, "robot": v.robot + 1, "what": v.what,
                                      "distance_m": v.distance_m, "avoid_radius_m": v.avoid_radius_m}
                                     for v in record.violations[:MAX_LISTED]],
        "failsafe_events": tl.count(EventKind.ROBOT_FAILSAFE),
        "station_pauses": tl.count(EventKind.MISSION_PAUSED),
        "entrapment": rep.entrapment_summary(t, robots, target, record.from_s),
        "link": _link_block(record),
        "sensors": {"uwb_fixes": record.sensors.uwb_fixes, "uwb_dropouts": record.sensors.uwb_dropouts,
                    "uwb_outliers": record.sensors.uwb_outliers},
        "station_final_phase": record.final_status.phase if record.final_status is not None else None,
        "events": [e.as_dict() for e in tl.events[:MAX_EVENTS]],
        "paper": rep.paper_comparison(record.mission_kind, measured, truth),
    }
    if record.faults is not None:
        report["faults"] = record.faults
    return rep.json_safe(report)


def write_outputs(record: RunRecord, report: dict[str, Any]) -> Path:
    """Write report.json and trajectory.png into the run's output directory; return the picture's path."""
    out = record.out_dir
    (out / "report.json").write_text(json.dumps(report, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    tl = record.timeline
    t = np.array(tl.t_s)
    step = max(1, len(t) // 3000)
    robots = np.array(tl.robots)[::step, :, :2]
    target = np.array(tl.target)[::step]
    return plot_trajectory(out / "trajectory.png", t[::step], robots, target, obstacles=record.obstacles,
                           target_radii_m=record.target_radii_m,
                           title=f"{record.scenario} ({record.link_kind}, {record.firmware} firmware, seed "
                                 f"{record.seed})")


def _pair(report: dict[str, Any]) -> str:
    pair = report.get("min_robot_distance_pair")
    return f" (robots {pair[0]} and {pair[1]})" if pair else ""


def _shape_line(sh: dict[str, Any]) -> str:
    """The shape RMS of every variable (up to four robots), else the worst side and the worst skew angle."""
    def f(v: Any) -> str:
        return "n/a" if v is None else format(v, ".3f")

    names = sh["names"]
    parts = [f"{n} {f(sh.get(f'rms_{n}_m', sh.get(f'rms_{n}_rad')))} {'rad' if n.startswith('beta') else 'm'}"
             for n in names]
    if len(names) <= 5:
        return "  shape RMS: " + ", ".join(parts)
    sides = [n for n in names if not n.startswith("beta")]
    betas = [n for n in names if n.startswith("beta")]
    worst_side = max(sides, key=lambda n: sh.get(f"rms_{n}_m") or 0.0)
    worst_beta = max(betas, key=lambda n: sh.get(f"rms_{n}_rad") or 0.0)
    return (f"  shape RMS: sides {sides[0]}..{sides[-1]} at most {f(sh['rms_sides_worst_m'])} m ({worst_side}), "
            f"skew angles {betas[0]}..{betas[-1]} at most {f(sh['rms_betas_worst_rad'])} rad ({worst_beta})")


def summary_lines(report: dict[str, Any], out_dir: Path) -> list[str]:
    """A few lines for the terminal: tracking, shape, distances, collisions, real-time factor, where the files are."""
    tr, sh, link = report["tracking"], report["shape"], report["link"]

    def f(v: Any, fmt: str = ".3f") -> str:
        return "n/a" if v is None else format(v, fmt)

    lines = [
        f"{report['scenario']}: {f(report['sim_time_s'], '.0f')} s simulated in {f(report['wall_time_s'], '.1f')} s "
        f"wall ({f(report['real_time_factor'], '.1f')}x real time), seed {report['seed']}, "
        f"{report['link']['kind']} link, {report['firmware']} firmware",
        f"  tracking after {f(tr['from_s'], '.0f')} s: RMS x {f(tr['rms_x_m'])} m, y {f(tr['rms_y_m'])} m "
        f"(ground truth); from UWB fixes x {f(tr['measured_rms_x_m'])} m, y {f(tr['measured_rms_y_m'])} m",
        _shape_line(sh),
        f"  min distances: robot-target {f(report['min_target_distance_m'])} m, robot-robot "
        f"{f(report['min_robot_distance_m'])} m{_pair(report)}; collisions {report['collisions']}, inside an "
        f"avoidance radius {report['avoidance_violations']}, failsafe events {report['failsafe_events']}",
        f"  link: utilization {f(link.get('utilization'), '.1%')}, packets {link.get('packets_sent')}, "
        f"lost {link.get('packets_lost')}, rejected {link['rejected']}",
    ]
    if link.get("fixes_rejected"):
        lines.append(f"  target fixes: {link.get('fixes_used')} used, rejected {link['fixes_rejected']}")
    paper = report["paper"]
    if paper.get("reported"):
        lines.append(f"  paper ({paper['mission_kind']}): x {paper['reported']['x_m']} / y {paper['reported']['y_m']}"
                     f" (read as RMS m) vs measured here x {f(paper['measured_rms_x_m'])} / y "
                     f"{f(paper['measured_rms_y_m'])}")
    lines.append(f"  report: {out_dir / 'report.json'}  picture: {out_dir / 'trajectory.png'}")
    return lines
