#include "estimator.h"

#include <math.h>

int cs_estimator_config_check(const cs_estimator_config_t *cfg) {
    if (cfg == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const float positive[] = {cfg->sigma_speed_mps,   cfg->sigma_turn_radps, cfg->sigma_uwb_m,
                              cfg->sigma_compass_rad, cfg->gate_uwb_chi2,    cfg->gate_compass_chi2,
                              cfg->fix_timeout_s,     cfg->initial_sigma_m,  cfg->initial_sigma_rad};
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++) {
        if (!cs_is_finite_f(positive[i]) || positive[i] <= 0.0f) {
            return CS_ERR_ARGUMENT;
        }
    }
    return CS_OK;
}

static void reset_covariance(cs_estimator_t *est) {
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            est->p[i][j] = 0.0f;
        }
    }
    float s = est->cfg.initial_sigma_m;
    est->p[0][0] = s * s;
    est->p[1][1] = s * s;
    est->p[2][2] = est->cfg.initial_sigma_rad * est->cfg.initial_sigma_rad;
}

/* Symmetrises P, and starts it over if it lost finiteness or positive diagonal. */
static void condition_covariance(cs_estimator_t *est) {
    bool ok = true;
    for (int i = 0; i < 3; i++) {
        for (int j = i + 1; j < 3; j++) {
            float m = 0.5f * (est->p[i][j] + est->p[j][i]);
            est->p[i][j] = m;
            est->p[j][i] = m;
        }
        for (int j = 0; j < 3; j++) {
            ok = ok && cs_is_finite_f(est->p[i][j]);
        }
        ok = ok && est->p[i][i] > 0.0f;
    }
    if (!ok) {
        reset_covariance(est);
    }
}

int cs_estimator_init(cs_estimator_t *est, const cs_estimator_config_t *cfg, float x_m, float y_m, float heading_rad) {
    if (est == NULL || cs_estimator_config_check(cfg) != CS_OK || !cs_is_finite_f(x_m) || !cs_is_finite_f(y_m) ||
        !cs_is_finite_f(heading_rad)) {
        return CS_ERR_ARGUMENT;
    }
    est->cfg = *cfg;
    est->x_m = x_m;
    est->y_m = y_m;
    est->heading_rad = cs_wrap_pi_rad(heading_rad);
    reset_covariance(est);
    est->since_fix_s = 0.0f;
    est->degraded = true;
    est->uwb_accepted = 0;
    est->uwb_rejected = 0;
    est->compass_accepted = 0;
    est->compass_rejected = 0;
    return CS_OK;
}

int cs_estimator_configure(cs_estimator_t *est, const cs_estimator_config_t *cfg) {
    if (est == NULL || cs_estimator_config_check(cfg) != CS_OK) {
        return CS_ERR_ARGUMENT;
    }
    est->cfg = *cfg;
    return CS_OK;
}

int cs_estimator_predict(cs_estimator_t *est, float v_mps, float omega_radps, float dt_s) {
    if (est == NULL || !cs_is_finite_f(v_mps) || !cs_is_finite_f(omega_radps) || !cs_is_finite_f(dt_s) ||
        dt_s <= 0.0f) {
        return CS_ERR_ARGUMENT;
    }
    float mid = est->heading_rad + 0.5f * omega_radps * dt_s;
    float c = cosf(mid);
    float s = sinf(mid);
    est->x_m += v_mps * c * dt_s;
    est->y_m += v_mps * s * dt_s;
    est->heading_rad = cs_wrap_pi_rad(est->heading_rad + omega_radps * dt_s);

    /* P = F P F^T + Q with F = [[1,0,a],[0,1,b],[0,0,1]], a = -v dt sin, b = v dt cos. */
    float a = -v_mps * dt_s * s;
    float b = v_mps * dt_s * c;
    float (*p)[3] = est->p;
    float p02 = p[0][2] + a * p[2][2];
    float p12 = p[1][2] + b * p[2][2];
    float p00 = p[0][0] + 2.0f * a * p[0][2] + a * a * p[2][2];
    float p11 = p[1][1] + 2.0f * b * p[1][2] + b * b * p[2][2];
    float p01 = p[0][1] + a * p[1][2] + b * p[0][2] + a * b * p[2][2];
    float q_pos = est->cfg.sigma_speed_mps * est->cfg.sigma_speed_mps * dt_s;
    float q_turn = est->cfg.sigma_turn_radps * est->cfg.sigma_turn_radps * dt_s;
    p[0][0] = p00 + q_pos;
    p[1][1] = p11 + q_pos;
    p[0][1] = p01;
    p[1][0] = p01;
    p[0][2] = p02;
    p[2][0] = p02;
    p[1][2] = p12;
    p[2][1] = p12;
    p[2][2] += q_turn;

    est->since_fix_s += dt_s;
    if (est->since_fix_s > est->cfg.fix_timeout_s) {
        if (!est->degraded) {
            /* Reopen the gate: the position is no better known than at start. */
            float s2 = est->cfg.initial_sigma_m * est->cfg.initial_sigma_m;
            p[0][0] = p[0][0] > s2 ? p[0][0] : s2;
            p[1][1] = p[1][1] > s2 ? p[1][1] : s2;
        }
        est->degraded = true;
        est->since_fix_s = est->cfg.fix_timeout_s + 1.0f; /* stays bounded */
    }
    condition_covariance(est);
    return CS_OK;
}

int cs_estimator_update_uwb(cs_estimator_t *est, float x_m, float y_m) {
    if (est == NULL || !cs_is_finite_f(x_m) || !cs_is_finite_f(y_m)) {
        return CS_ERR_ARGUMENT;
    }
    float (*p)[3] = est->p;
    float r = est->cfg.sigma_uwb_m * est->cfg.sigma_uwb_m;
    float s00 = p[0][0] + r;
    float s01 = p[0][1];
    float s11 = p[1][1] + r;
    float det = s00 * s11 - s01 * s01;
    if (!(det > 0.0f) || !cs_is_finite_f(det)) {
        est->uwb_rejected++;
        return 0;
    }
    float i00 = s11 / det;
    float i01 = -s01 / det;
    float i11 = s00 / det;
    float e0 = x_m - est->x_m;
    float e1 = y_m - est->y_m;
    float m2 = e0 * (i00 * e0 + i01 * e1) + e1 * (i01 * e0 + i11 * e1);
    if (!cs_is_finite_f(m2) || m2 > est->cfg.gate_uwb_chi2) {
        est->uwb_rejected++;
        return 0;
    }
    /* K = P H^T S^-1 (3x2); x += K e; P -= K H P. */
    float k[3][2];
    for (int i = 0; i < 3; i++) {
        k[i][0] = p[i][0] * i00 + p[i][1] * i01;
        k[i][1] = p[i][0] * i01 + p[i][1] * i11;
    }
    est->x_m += k[0][0] * e0 + k[0][1] * e1;
    est->y_m += k[1][0] * e0 + k[1][1] * e1;
    est->heading_rad = cs_wrap_pi_rad(est->heading_rad + k[2][0] * e0 + k[2][1] * e1);
    float hp[2][3];
    for (int j = 0; j < 3; j++) {
        hp[0][j] = p[0][j];
        hp[1][j] = p[1][j];
    }
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            p[i][j] -= k[i][0] * hp[0][j] + k[i][1] * hp[1][j];
        }
    }
    condition_covariance(est);
    est->since_fix_s = 0.0f;
    est->degraded = false;
    est->uwb_accepted++;
    return 1;
}

int cs_estimator_update_compass(cs_estimator_t *est, float heading_rad) {
    if (est == NULL || !cs_is_finite_f(heading_rad)) {
        return CS_ERR_ARGUMENT;
    }
    float (*p)[3] = est->p;
    float s = p[2][2] + est->cfg.sigma_compass_rad * est->cfg.sigma_compass_rad;
    float e = cs_wrap_pi_rad(cs_wrap_pi_rad(heading_rad) - est->heading_rad);
    if (!(s > 0.0f) || e * e / s > est->cfg.gate_compass_chi2) {
        est->compass_rejected++;
        return 0;
    }
    const float k[3] = {p[0][2] / s, p[1][2] / s, p[2][2] / s};
    est->x_m += k[0] * e;
    est->y_m += k[1] * e;
    est->heading_rad = cs_wrap_pi_rad(est->heading_rad + k[2] * e);
    const float hp[3] = {p[2][0], p[2][1], p[2][2]};
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            p[i][j] -= k[i] * hp[j];
        }
    }
    condition_covariance(est);
    est->compass_accepted++;
    return 1;
}
