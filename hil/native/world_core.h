/// clusterspace HIL native core: the simulated world's physics sub-steps and contact checks, the two numeric inner
/// loops of hil/model/world.py (which keeps the model's documentation, the validation and every object).
///
/// Arrays are C-contiguous doubles, row-major, supplied by the caller. Robot rows: duty, wheel_radps and
/// wheel_angle_rad (n, 2) as (left, right), pose (n, 3) as (x_m, y_m, theta_rad). Body b after sub-step k is at
/// x_m[k * n_bodies + b], y_m[k * n_bodies + b]; the robots are bodies 0..n-1. The arithmetic is the Python model's,
/// operation for operation, with libm's sin and cos and the distances as numpy's complex absolute on a CPU with FMA,
/// so the results are the same bits.
#ifndef HIL_WORLD_CORE_H
#define HIL_WORLD_CORE_H

#include "hil_native.h"

/* The bounds of one call: protocol/constants.toml [hil_native], which hil/model/world.py checks first. */
#define HIL_WORLD_MAX_ROBOTS CS_HIL_WORLD_MAX_ROBOTS
#define HIL_WORLD_MAX_SUBSTEPS CS_HIL_WORLD_MAX_SUBSTEPS  ///< 100 s of 1 kHz physics in one World.step
#define HIL_WORLD_MAX_BODIES CS_HIL_WORLD_MAX_BODIES      ///< robots, the target and the obstacles
#define HIL_WORLD_MAX_PAIRS CS_HIL_WORLD_MAX_PAIRS
#define HIL_WORLD_CONTACT_FIELDS 3  ///< a contact onset: sub-step index, pair index, distance_m

/// Advances n robots by n_sub sub-steps of h_s seconds with duty held: a wheel at speed w relaxes toward
/// s = duty * max_wheel_speed_radps, its mean speed in sub-step k is s + (w - s) * weights[k] and its speed after
/// the last sub-step s + (w - s) * decay_n; the wheel angles advance by the mean speeds times h_s and the pose
/// along the exact arc of each sub-step's mean speeds.
/// Reads wheel_radps, wheel_angle_rad and pose, writes the state after the step to the *_out arrays (which may be
/// the same arrays) with the heading wrapped to (-pi, pi], and each sub-step's robot positions to x_m and y_m.
/// Returns CS_OK or CS_ERR_ARGUMENT (NULL, n, n_sub or n_bodies out of range, n_bodies < n, h_s or a length not
/// > 0; nothing is written).
HIL_API int hil_world_substeps(int n, int n_sub, int n_bodies, double h_s, const double *weights, double decay_n,
                               double max_wheel_speed_radps, double wheel_radius_m, double track_width_m,
                               const double *duty, const double *wheel_radps, const double *wheel_angle_rad,
                               const double *pose, double *wheel_radps_out, double *wheel_angle_rad_out,
                               double *pose_out, double *x_m, double *y_m);

/// Checks n_pairs body pairs over n_sub sub-steps of body positions (x_m, y_m): pair p is bodies pair_a[p] and
/// pair_b[p] (whole numbers stored as doubles) and touches while their centre distance, larger * sqrt(fma(ratio,
/// ratio, 1)) of the coordinate differences, is below limit_m[p].
/// Writes each pair's smallest distance over the sub-steps to min_dist_m[p] and, in sub-step then pair order, one
/// record of HIL_WORLD_CONTACT_FIELDS doubles to onsets for every sub-step in which a pair touches and did not in
/// the sub-step before; touching[p] (1.0 or 0.0) holds each pair's state before the first sub-step and is left
/// with its state after the last. max_onsets must be at least n_pairs * ((n_sub + 1) / 2), the most there can be.
/// Returns the number of onsets, CS_ERR_ARGUMENT (NULL, a size or pair index out of range; nothing is written) or
/// CS_ERR_CAPACITY (max_onsets too small; nothing is written).
HIL_API int hil_world_contacts(int n_sub, int n_bodies, const double *x_m, const double *y_m, int n_pairs,
                               const double *pair_a, const double *pair_b, const double *limit_m,
                               double *min_dist_m, double *touching, double *onsets, int max_onsets);

#endif
