"""Robotarium's simulator on the same job as fig6_escort: three robots escort a target on a line for 300 s.

Run by ``hil.compare.bench`` in its own venv (requirements-compare.txt): ``python robotarium_escort.py certs|none``
prints one line of JSON, {"barrier_certificates": bool, "sim_s": 300.0, "loop_wall_s": ...}. The robots are
Robotarium's kinematic unicycles at its 30 Hz step (no firmware, no link, no station); a single-integrator position
controller follows the target's noisy measurement plus each robot's offset, mapped to unicycle velocities, with or
without Robotarium's unicycle barrier certificates. No figure, not paced to the wall clock.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import rps.robotarium as robotarium
from rps.utilities.barrier_certificates import create_unicycle_barrier_certificate
from rps.utilities.controllers import create_si_position_controller
from rps.utilities.transformations import create_si_to_uni_dynamics_with_backwards_motion, create_si_to_uni_mapping

SIM_S = 300.0
TARGET_SPEED_MPS = 0.005  # along x, from (-1, 0): the arena is 3.2 m x 2 m
OFFSETS_M = np.array([[0.0, -0.35, 0.35], [0.4, -0.2, -0.2]])  # a triangle about the target
FIX_SIGMA_M = 0.01


def main(argv: list[str]) -> int:
    if len(argv) != 1 or argv[0] not in ("certs", "none"):
        print("usage: robotarium_escort.py certs|none", file=sys.stderr)
        return 2
    certs = argv[0] == "certs"
    start = np.array([[0.0, -0.4, 0.4], [0.4, -0.3, -0.3], [0.0, 0.0, 0.0]])
    r = robotarium.Robotarium(number_of_robots=3, show_figure=False, sim_in_real_time=False,
                              initial_conditions=start)
    controller = create_si_position_controller()
    si_to_uni = create_si_to_uni_dynamics_with_backwards_motion()
    _, uni_to_si_states = create_si_to_uni_mapping()
    barrier = create_unicycle_barrier_certificate()
    rng = np.random.default_rng(1)
    steps = int(round(SIM_S / r.time_step))
    t0 = time.perf_counter()
    for k in range(steps):
        target = np.array([[-1.0 + TARGET_SPEED_MPS * k * r.time_step], [0.0]])
        poses = r.get_poses()
        dxi = controller(uni_to_si_states(poses), target + rng.normal(0.0, FIX_SIGMA_M, (2, 1)) + OFFSETS_M)
        dxu = si_to_uni(dxi, poses)
        if certs:
            dxu = barrier(dxu, poses)
        r.set_velocities(np.arange(3), dxu)
        r.step()
    wall = time.perf_counter() - t0
    print(json.dumps({"barrier_certificates": certs, "sim_s": steps * r.time_step, "loop_wall_s": wall}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
