"""report.json of a finished Simulation, its one-screen summary, and the trajectory picture."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hil.report import metrics as rep
from hil.report.plot import plot_trajectory

if TYPE_CHECKING:
    from hil.run.sim import Simulation

REPORT_VERSION = 1


def _link_block(sim: Simulation) -> dict[str, Any]:
    status = sim.final_status
    rejected_station = status.link_rejected if status is not None else 0
    rejected_robots = 0
    if status is not None:
        for robot in status.robots:
            rejected_robots += sum(robot.rx_rejected.values())
    block: dict[str, Any] = {"kind": sim.options.link, "rejected": rejected_station + rejected_robots,
                             "rejected_by_station": rejected_station, "rejected_by_robots": rejected_robots}
    if sim.radio is not None:
        c = sim.radio.counters
        block.update(utilization=sim.radio.utilization(), packets_sent=c.packets_sent, packets_lost=c.packets_lost,
                     bytes_sent=c.bytes_sent, bytes_overflow=c.bytes_overflow, bytes_corrupted=c.bytes_corrupted,
                     baud=sim.radio.config.baud)
    elif sim.canbus is not None:
        c = sim.canbus.counters
        block.update(utilization=sim.canbus.utilization(), packets_sent=c.frames_sent, packets_lost=0,
                     malformed=c.malformed, bitrate=sim.canbus.bitrate, data_bitrate=sim.canbus.data_bitrate)
    if status is not None:
        block["station_sent"] = status.sent
        block["station_received"] = status.received
    return block


def build_report(sim: Simulation) -> dict[str, Any]:
    """The report of a finished run (see issue 5 for the fields); NaN and infinities become null."""
    sc = sim.scenario
    rec = sim.recording
    t = np.array(rec.t_s)
    robots = np.array(rec.robots)[:, :, :2] if rec.robots else np.zeros((0, len(sc.robots), 2))
    target = np.array(rec.target).reshape(-1, 2)
    truth = rep.tracking_errors(t, robots, target, sc.from_s)
    measured = rep.measured_tracking_errors(rec.uwb, len(sc.robots), sc.from_s)
    shape = sc.mission.shape
    mon = sim.monitor
    wall = sim.wall_time_s
    report: dict[str, Any] = {
        "version": REPORT_VERSION,
        "scenario": sc.name,
        "mission": sc.mission.name,
        "mission_kind": sc.mission.kind,
        "seed": sim.options.seed,
        "firmware": sim.options.firmware,
        "sim_time_s": sim.sim_time_s,
        "wall_time_s": wall,
        "real_time_factor": sim.sim_time_s / wall if wall > 0 else math.nan,
        "wall_breakdown_s": {k: round(v, 3) for k, v in sim.wall_breakdown_s.items()},
        "tracking": {
            "from_s": sc.from_s,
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
        "shape": {"target": {"p_m": shape.p_m, "q_m": shape.q_m, "beta_rad": shape.beta_rad},
                  **rep.shape_errors(t, robots, (shape.p_m, shape.q_m, shape.beta_rad), sc.from_s),
                  "last_10s": rep.shape_errors(t, robots, (shape.p_m, shape.q_m, shape.beta_rad),
                                               max(sc.from_s, sim.sim_time_s - 10.0))},
        "min_target_distance_m": mon.min_target_distance_m,
        "min_robot_distance_m": mon.min_robot_distance_m,
        "min_obstacle_distance_m": mon.min_obstacle_distance_m if sc.obstacles else None,
        "robot_travel_m": [float(v) for v in np.sum(np.hypot(*np.diff(robots, axis=0).transpose(2, 0, 1)), axis=0)]
        if len(robots) > 1 else [0.0] * len(sc.robots),
        "collisions": len(sim.world.contacts),
        "collision_list": [{"t_s": c.t_s, "kind": c.kind, "a": c.a, "b": c.b, "distance_m": c.distance_m}
                           for c in sim.world.contacts[:20]],
        "avoidance_violations": len(mon.violations),
        "avoidance_violation_list": [{"t_s": v.t_s, "robot": v.robot + 1, "what": v.what,
                                      "distance_m": v.distance_m, "avoid_radius_m": v.avoid_radius_m}
                                     for v in mon.violations[:20]],
        "failsafe_events": sum(r.failsafe_events for r in sim._robots),
        "station_pauses": sum(1 for _, text in rec.events if "mission paused" in text),
        "entrapment": rep.entrapment_summary(t, robots, target, sc.from_s),
        "link": _link_block(sim),
        "sensors": {"uwb_fixes": sim.sensors.counters.uwb_fixes, "uwb_dropouts": sim.sensors.counters.uwb_dropouts,
                    "uwb_outliers": sim.sensors.counters.uwb_outliers},
        "station_final_phase": sim.final_status.phase if sim.final_status is not None else None,
        "events": [{"t_s": te, "text": text} for te, text in rec.events[:50]],
        "paper": rep.paper_comparison(sc.mission.kind, measured, truth),
    }
    if sim.faults is not None:
        report["faults"] = sim.faults.summary()
    return rep.json_safe(report)


def write_outputs(sim: Simulation, report: dict[str, Any]) -> Path:
    """Write report.json and trajectory.png into the run's output directory; return the picture's path."""
    out = sim.options.out_dir
    (out / "report.json").write_text(json.dumps(report, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    rec = sim.recording
    t = np.array(rec.t_s)
    step = max(1, len(t) // 3000)
    robots = np.array(rec.robots)[::step, :, :2]
    target = np.array(rec.target)[::step]
    sc = sim.scenario
    return plot_trajectory(out / "trajectory.png", t[::step], robots, target, obstacles=sc.obstacles,
                           target_radii_m=(sc.target.avoid_radius_m, sc.target.detect_radius_m),
                           title=f"{sc.name} ({sim.options.link}, {sim.options.firmware} firmware, seed "
                                 f"{sim.options.seed})")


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
        f"  shape RMS: p {f(sh['rms_p_m'])} m, q {f(sh['rms_q_m'])} m, beta {f(sh['rms_beta_rad'])} rad",
        f"  min distances: robot-target {f(report['min_target_distance_m'])} m, robot-robot "
        f"{f(report['min_robot_distance_m'])} m; collisions {report['collisions']}, inside an avoidance radius "
        f"{report['avoidance_violations']}, failsafe events {report['failsafe_events']}",
        f"  link: utilization {f(link.get('utilization'), '.1%')}, packets {link.get('packets_sent')}, "
        f"lost {link.get('packets_lost')}, rejected {link['rejected']}",
    ]
    paper = report["paper"]
    if paper.get("reported"):
        lines.append(f"  paper ({paper['mission_kind']}): x {paper['reported']['x_m']} / y {paper['reported']['y_m']}"
                     f" (read as RMS m) vs measured here x {f(paper['measured_rms_x_m'])} / y "
                     f"{f(paper['measured_rms_y_m'])}")
    lines.append(f"  report: {out_dir / 'report.json'}  picture: {out_dir / 'trajectory.png'}")
    return lines
