"""One station control cycle as a pure computation: ClusterStation.step(t_s, robot_poses, target_fix).

tracker (target fix) -> mission profile (reference) -> trajectory generator (desired C, Cdot) -> cluster PID and
J^-1 (robot velocity commands), with the station's robot-robot avoidance. No I/O, no clocks: the runtime loop
supplies the time and the measurements. Sized by the mission's robot count N (3 for the paper's cluster).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from station.avoidance import RobotAvoidance
from station.cluster import SingularConfigurationError, check_shape, finite_vector, forward_scalar
from station.cluster_n import check_formation, forward_values, regulated_indices, split
from station.control import ClusterController, create_cluster_controller
from station.missions import Mission, MissionProfile, load_mission
from station.tracker import TargetEstimate, TargetTracker
from station.trajectory import TrajectoryGenerator

__all__ = ["PHASES", "ClusterStation", "ReferenceSource", "StepResult"]

# waiting_for_target: no target fix yet, robots stopped. forming: the desired cluster is still approaching the
# mission's reference. tracking: the desired cluster is on the reference. singular: the measured formation is at a
# singularity, robots stopped, `fault` says which.
PHASES = ("waiting_for_target", "forming", "tracking", "singular")


class ReferenceSource(Protocol):
    """Where the trajectory generator's reference comes from: the mission's profile, or an operator piloting."""

    def reference(self, t_s: float, target: TargetEstimate, formed: bool) -> tuple[list[float], list[float]]:
        """The reference and its rate at t_s: (xc, yc, thc, p, q, beta) for 3 robots, the 2N regulated variables
        (xc, yc, thc, p2..pN, beta3..betaN) for N."""
        ...


@dataclass(frozen=True)
class StepResult:
    """One cycle's output. 6-vectors are ordered (xc, yc, thc, p, q, beta); for N robots they are 2N-vectors
    (xc, yc, thc, p2..pN, beta3..betaN), 9 becomes 3N and 3x2 Nx2.

    robot_velocities: 3x2 (xdot_i, ydot_i) commands in m/s (zeros unless phase is forming or tracking).
    desired_c: the desired C (9; phi_i copied from the measurement, they are not regulated); desired_rate: 6.
    measured_c: C of the robot poses (9; NaN when the poses are singular). errors: desired - measured (6).
    scale: the speed-limit factor in (0, 1]. target: the tracker's estimate. fault: why robots are stopped, or None.
    avoiding_pairs: pairs of robots the robot-robot avoidance pushed apart this cycle.
    """

    t_s: float
    phase: str
    robot_velocities: np.ndarray
    desired_c: np.ndarray
    desired_rate: np.ndarray
    measured_c: np.ndarray
    errors: np.ndarray
    scale: float
    target: TargetEstimate
    fault: str | None = None
    avoiding_pairs: int = 0


class ClusterStation:
    """Mission, tracker, trajectory and controller for one run; call step() once per control cycle (e.g. 20 Hz)."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.robot_count = n = mission.robot_count
        self._regulated = regulated_indices(n)
        self.tracker = TargetTracker(mission.tracker)
        self.profile: ReferenceSource = MissionProfile(mission)
        self._mission_profile = self.profile
        self.generator = TrajectoryGenerator(mission.trajectory, n)
        avoidance = None if mission.robot_avoidance is None else RobotAvoidance(mission.robot_avoidance)
        self.controller: ClusterController = create_cluster_controller(
            mission.gains, mission.robot_speed_mps, signed_beta=mission.signed_beta, robot_count=n,
            avoidance=avoidance,
        )
        self._t: float | None = None
        self._formed = False
        self._fresh = True  # the next step integrates over no elapsed time (first step, or after restart())

    def restart(self) -> None:
        """Start over from the next step's measured formation, as at the first step: a new trajectory generator,
        the controller's integrators cleared, and no time integrated into that step (after a pause the robots
        stood still: the pause must not enter the trajectory or the controller as one long step). The target
        tracker keeps running."""
        self.generator = TrajectoryGenerator(self.mission.trajectory, self.robot_count)
        self.controller.reset()
        self._formed = False
        self._fresh = True

    def set_reference(self, source: ReferenceSource | None) -> None:
        """Take the reference from ``source`` instead of the mission's profile (None: the mission's again, where it
        left off). The trajectory generator carries on from its desired state, so a switch is as smooth as the
        mission's rate and acceleration limits; the controller, J^-1 and the robots' avoidance are unchanged."""
        self.profile = self._mission_profile if source is None else source

    @classmethod
    def from_file(cls, path: str | Path) -> ClusterStation:
        """Load a mission file (MissionError on a bad file) and build the station for it."""
        return cls(load_mission(path))

    def step(self, t_s: float, robot_poses: object, target_fix: object | None = None) -> StepResult:
        """Run one cycle at time t_s (seconds, strictly increasing).

        robot_poses: 3x3 (Nx3) array, row i = (x_i, y_i, th_i) of robot i+1 in m and rad.
        target_fix: the target's UWB fix (x, y) in m taken at t_s, or None when no new fix arrived.
        Raises ValueError for bad input (time not increasing, malformed poses or fix); nothing changes then.
        A singular measured formation does not raise: the result has phase "singular", zero commands and fault.
        """
        if not (isinstance(t_s, int | float) and math.isfinite(t_s)):
            raise ValueError(f"t_s: must be a finite number, got {t_s!r}")
        if self._t is not None and t_s <= self._t:
            raise ValueError(f"t_s: must increase, got {t_s} after {self._t}")
        n = self.robot_count
        r = finite_vector(robot_poses, 3 * n, "robot_poses")
        if target_fix is not None:
            finite_vector(target_fix, 2, "target_fix")
        dt = 0.0 if self._t is None or self._fresh else t_s - self._t
        self._t = t_s
        self._fresh = False
        target = self.tracker.update(t_s, target_fix)
        signed = self.mission.signed_beta
        limits = self.controller.config.limits
        try:
            if n == 3:
                c: tuple[float, ...] | list[float] = forward_scalar(*r, signed_beta=signed)
                check_shape(c[6], c[7], c[8], signed_beta=signed, limits=limits)
            else:
                c = forward_values(r, n)
                check_formation(*split(c, n), limits)
        except SingularConfigurationError as exc:
            return self._stopped(t_s, "singular", np.full(3 * n, math.nan), target, f"singular formation: {exc}")
        measured = np.array(c)
        if not self.generator.started:
            self.generator.reset([c[k] for k in self._regulated])
        if not target.valid:
            return self._stopped(t_s, "waiting_for_target", measured, target, None)
        if dt == 0.0:
            # First cycle with a target: no interval to integrate over yet.
            dt = 1e-3
        ref, ref_rate = self.profile.reference(t_s, target, self._formed)
        # Everything below works on values checked above or computed from them: the unchecked paths.
        desired, desired_rate, formed = self.generator._step(dt, ref, ref_rate)
        self._formed = self._formed or formed
        out = self.controller._update(dt, r, desired, desired_rate)
        desired_c = np.array([*desired[:3], *c[3:3 + n], *desired[3:]])
        return StepResult(
            t_s=t_s,
            phase="tracking" if formed else "forming",
            robot_velocities=out.robot_velocities,
            desired_c=desired_c,
            desired_rate=np.array(desired_rate),
            measured_c=out.measured_c,
            errors=out.errors,
            scale=out.scale,
            target=target,
            avoiding_pairs=out.avoiding_pairs,
        )

    def _stopped(
        self, t_s: float, phase: str, measured: np.ndarray, target: TargetEstimate, fault: str | None
    ) -> StepResult:
        self.controller.reset()
        n = self.robot_count
        return StepResult(
            t_s=t_s, phase=phase, robot_velocities=np.zeros((n, 2)), desired_c=measured.copy(),
            desired_rate=np.zeros(2 * n), measured_c=measured, errors=np.zeros(2 * n), scale=1.0, target=target,
            fault=fault,
        )
