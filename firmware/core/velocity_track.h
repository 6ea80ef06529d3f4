/// clusterspace firmware: velocity tracking, from a commanded global velocity (xdot, ydot) in m/s and the
/// estimated heading to body speeds (v, omega) and wheel speed references.
///
/// Method: the paper's inner heading loop (Section II-C: each robot runs its own heading control, phi_i is not
/// regulated by the cluster controller). The desired heading is atan2(ydot, xdot); v is the projection of the
/// command on the present heading, |cmd| cos(e), and omega = heading_gain * e, where e is the heading error wrapped
/// to (-pi, pi]. When |cmd| is below hold_speed_mps the heading is held (omega = 0) instead of chasing the direction
/// of a vector that is mostly noise. v and omega are then limited, and the wheel speeds are scaled together when
/// one exceeds the wheel limit, so the curvature omega / v is kept.
///
/// Why not an off-axis point method: it controls a point a distance L ahead of the axle, so the robot's own
/// position (the UWB antenna over the axle, the point the station's cluster kinematics use) would carry an error of
/// up to L, and it needs L small for accuracy but then large gains near the singularity L -> 0. The heading loop
/// tracks the robot's own position, matches the paper, and its only cost, turning before moving when the command
/// direction jumps, is bounded by omega_max. The projection makes v negative when the command points behind the
/// robot: it then backs along the command while it turns, never away from it.
/// Stateless: nothing here blocks, allocates or keeps state.
#ifndef CS_VELOCITY_TRACK_H
#define CS_VELOCITY_TRACK_H

#include "cs_common.h"

typedef struct {
    float wheel_radius_m;         ///< > 0.
    float track_width_m;          ///< Distance between the wheel contact points, > 0.
    float max_wheel_speed_radps;  ///< Wheel speed limit, > 0.
    float v_max_mps;              ///< Limit on |v|, > 0.
    float omega_max_radps;        ///< Limit on |omega|, > 0.
    float heading_gain_per_s;     ///< omega per rad of heading error, > 0.
    float hold_speed_mps;         ///< Commands slower than this hold the heading, >= 0.
} cs_velocity_track_config_t;

typedef struct {
    float v_mps;             ///< Forward speed after all limits.
    float omega_radps;       ///< Turn rate after all limits (counter-clockwise positive).
    float left_radps;        ///< Left wheel speed reference.
    float right_radps;       ///< Right wheel speed reference.
    float heading_error_rad; ///< Desired minus present heading, wrapped; 0 while holding.
    bool holding;            ///< True when the command was below hold_speed_mps.
    bool limited;            ///< True when any limit (v, omega or wheel) changed the output.
} cs_velocity_track_out_t;

/// Checks cfg: every field finite and within the ranges documented on cs_velocity_track_config_t.
/// Returns CS_OK or CS_ERR_ARGUMENT (also for NULL).
int cs_velocity_track_config_check(const cs_velocity_track_config_t *cfg);

/// Computes out from the commanded global velocity (xdot_mps, ydot_mps) and the heading heading_rad (counter-clockwise
/// from +x). Returns CS_OK, or CS_ERR_ARGUMENT when a pointer is NULL, cfg fails its check or an input is not finite;
/// then out is set to all zeros (stop).
int cs_velocity_track(const cs_velocity_track_config_t *cfg, float heading_rad, float xdot_mps, float ydot_mps,
                      cs_velocity_track_out_t *out);

/// Converts body speeds to wheel speeds: left = (v - omega W/2) / r, right = (v + omega W/2) / r.
void cs_diff_drive_wheels(float wheel_radius_m, float track_width_m, float v_mps, float omega_radps,
                          float *left_radps, float *right_radps);

/// Converts wheel speeds to body speeds: v = r (left + right) / 2, omega = r (right - left) / W.
void cs_diff_drive_body(float wheel_radius_m, float track_width_m, float left_radps, float right_radps,
                        float *v_mps, float *omega_radps);

#endif
