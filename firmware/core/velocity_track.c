#include "velocity_track.h"

#include <math.h>

int cs_velocity_track_config_check(const cs_velocity_track_config_t *cfg) {
    if (cfg == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const float positive[] = {cfg->wheel_radius_m, cfg->track_width_m, cfg->max_wheel_speed_radps,
                              cfg->v_max_mps, cfg->omega_max_radps, cfg->heading_gain_per_s};
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++) {
        if (!cs_is_finite_f(positive[i]) || positive[i] <= 0.0f) {
            return CS_ERR_ARGUMENT;
        }
    }
    if (!cs_is_finite_f(cfg->hold_speed_mps) || cfg->hold_speed_mps < 0.0f) {
        return CS_ERR_ARGUMENT;
    }
    return CS_OK;
}

void cs_diff_drive_wheels(float wheel_radius_m, float track_width_m, float v_mps, float omega_radps,
                          float *left_radps, float *right_radps) {
    float half_turn_mps = 0.5f * omega_radps * track_width_m;
    *left_radps = (v_mps - half_turn_mps) / wheel_radius_m;
    *right_radps = (v_mps + half_turn_mps) / wheel_radius_m;
}

void cs_diff_drive_body(float wheel_radius_m, float track_width_m, float left_radps, float right_radps,
                        float *v_mps, float *omega_radps) {
    *v_mps = 0.5f * wheel_radius_m * (left_radps + right_radps);
    *omega_radps = wheel_radius_m * (right_radps - left_radps) / track_width_m;
}

int cs_velocity_track(const cs_velocity_track_config_t *cfg, float heading_rad, float xdot_mps, float ydot_mps,
                      cs_velocity_track_out_t *out) {
    if (out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    cs_velocity_track_out_t r = {0};
    *out = r;
    if (cs_velocity_track_config_check(cfg) != CS_OK || !cs_is_finite_f(heading_rad) || !cs_is_finite_f(xdot_mps) ||
        !cs_is_finite_f(ydot_mps)) {
        return CS_ERR_ARGUMENT;
    }
    float speed_mps = sqrtf(xdot_mps * xdot_mps + ydot_mps * ydot_mps);
    float heading = cs_wrap_pi_rad(heading_rad);
    /* Projection of the command on the present heading. */
    float v = xdot_mps * cosf(heading) + ydot_mps * sinf(heading);
    float omega = 0.0f;
    if (speed_mps < cfg->hold_speed_mps || speed_mps <= 0.0f) {
        r.holding = true;
    } else {
        r.heading_error_rad = cs_wrap_pi_rad(atan2f(ydot_mps, xdot_mps) - heading);
        omega = cfg->heading_gain_per_s * r.heading_error_rad;
    }
    float v_lim = cs_clamp_f(v, -cfg->v_max_mps, cfg->v_max_mps);
    float omega_lim = cs_clamp_f(omega, -cfg->omega_max_radps, cfg->omega_max_radps);
    r.limited = (v_lim != v) || (omega_lim != omega);

    float left = 0.0f;
    float right = 0.0f;
    cs_diff_drive_wheels(cfg->wheel_radius_m, cfg->track_width_m, v_lim, omega_lim, &left, &right);
    float biggest = fabsf(left) > fabsf(right) ? fabsf(left) : fabsf(right);
    if (biggest > cfg->max_wheel_speed_radps) {
        /* One factor for both wheels keeps the curvature omega / v. */
        float scale = cfg->max_wheel_speed_radps / biggest;
        left *= scale;
        right *= scale;
        v_lim *= scale;
        omega_lim *= scale;
        r.limited = true;
    }
    r.v_mps = v_lim;
    r.omega_radps = omega_lim;
    r.left_radps = left;
    r.right_radps = right;
    *out = r;
    return CS_OK;
}
