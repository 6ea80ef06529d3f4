/// clusterspace HIL native core: the evasive target of hil/model/targets.py (EvasiveTarget, the reference model and
/// its documentation) in C, for the world steps of a lockstep run without Python. The scripted targets stay in
/// Python: their motion is a pure function of time, so the run computes it ahead in blocks.
///
/// The target's state is 4 doubles, x_m, y_m, heading_rad, speed_mps (the speed is 0 before start_s, speed_mps
/// after); its parameters are 4 doubles, speed_mps, turn_rate_radps, sense_radius_m, start_s. The arithmetic is the
/// reference's, operation for operation, with libm's atan2, cos, sin, remainder and hypot (Python's math.hypot may
/// round its last bit otherwise; that decides only a robot exactly at the sensing radius).
#ifndef HIL_TARGET_CORE_H
#define HIL_TARGET_CORE_H

#include "hil_native.h"

#define HIL_EVASIVE_STATE_FIELDS 4
#define HIL_EVASIVE_PARAM_FIELDS 4
#define HIL_EVASIVE_MAX_ROBOTS 1024

/// EvasiveTarget.advance_substeps: advances state from t_start_s through the sub-step end times times_s[0..k), the
/// robots at the start of sub-step j at robots_before[(j * n + i) * 2 + (0: x, 1: y)], and writes the target's
/// position after each into out_xy[j * 2 ...]. Returns CS_OK or CS_ERR_ARGUMENT (NULL, n outside
/// 0..HIL_EVASIVE_MAX_ROBOTS, k < 1).
HIL_API int hil_evasive_advance_substeps(double *state, const double *params, double t_start_s, const double *times_s,
                                         int k, const double *robots_before, int n, double *out_xy);

#endif
