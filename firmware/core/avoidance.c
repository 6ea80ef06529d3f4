#include "avoidance.h"

#include <math.h>

int cs_avoidance_config_check(const cs_avoidance_config_t *cfg) {
    if (cfg == NULL || !cs_is_finite_f(cfg->gain_m2ps) || cfg->gain_m2ps < 0.0f ||
        !cs_is_finite_f(cfg->gradient_limit_per_m) || cfg->gradient_limit_per_m <= 0.0f ||
        !cs_is_finite_f(cfg->default_avoid_radius_m) || cfg->default_avoid_radius_m <= 0.0f ||
        !cs_is_finite_f(cfg->default_detect_radius_m) ||
        cfg->default_detect_radius_m <= cfg->default_avoid_radius_m) {
        return CS_ERR_ARGUMENT;
    }
    return CS_OK;
}

static float effective(float given, float fallback) {
    return given == 0.0f ? fallback : given;
}

int cs_obstacle_check(const cs_avoidance_config_t *cfg, const cs_obstacle_t *obstacle) {
    if (cfg == NULL || obstacle == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const cs_obstacle_t *o = obstacle;
    /* Written so that NaN fails every range test. */
    const bool in_range = o->x_m >= -CS_AVOIDANCE_MAX_COORD_M && o->x_m <= CS_AVOIDANCE_MAX_COORD_M &&
                          o->y_m >= -CS_AVOIDANCE_MAX_COORD_M && o->y_m <= CS_AVOIDANCE_MAX_COORD_M &&
                          o->nu >= CS_AVOIDANCE_MIN_STRETCH && o->nu <= CS_AVOIDANCE_MAX_STRETCH &&
                          o->xi >= CS_AVOIDANCE_MIN_STRETCH && o->xi <= CS_AVOIDANCE_MAX_STRETCH &&
                          o->detect_radius_m >= 0.0f && o->detect_radius_m <= CS_AVOIDANCE_MAX_RADIUS_M &&
                          o->avoid_radius_m >= 0.0f && o->avoid_radius_m <= CS_AVOIDANCE_MAX_RADIUS_M;
    if (!in_range) {
        return CS_ERR_ARGUMENT;
    }
    float big_r = effective(o->detect_radius_m, cfg->default_detect_radius_m);
    float small_r = effective(o->avoid_radius_m, cfg->default_avoid_radius_m);
    return (small_r > 0.0f && big_r > small_r) ? CS_OK : CS_ERR_ARGUMENT;
}

/* Scales (gx, gy) down so its length is at most limit. */
static void saturate(float *gx, float *gy, float limit) {
    float norm = sqrtf(*gx * *gx + *gy * *gy);
    if (norm > limit) {
        float s = limit / norm;
        *gx *= s;
        *gy *= s;
    }
}

int cs_avoidance_compute(const cs_avoidance_config_t *cfg, float x_m, float y_m, const cs_obstacle_t *obstacles,
                         size_t count, cs_avoidance_out_t *out) {
    if (out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    cs_avoidance_out_t r = {0};
    *out = r;
    if (cs_avoidance_config_check(cfg) != CS_OK || !cs_is_finite_f(x_m) || !cs_is_finite_f(y_m) ||
        count > CS_AVOIDANCE_MAX_OBSTACLES || (count > 0 && obstacles == NULL)) {
        return CS_ERR_ARGUMENT;
    }
    for (size_t i = 0; i < count; i++) {
        if (cs_obstacle_check(cfg, &obstacles[i]) != CS_OK) {
            return CS_ERR_ARGUMENT;
        }
    }
    const float limit = cfg->gradient_limit_per_m;
    for (size_t i = 0; i < count; i++) {
        const cs_obstacle_t *o = &obstacles[i];
        float big_r2 = effective(o->detect_radius_m, cfg->default_detect_radius_m);
        float small_r2 = effective(o->avoid_radius_m, cfg->default_avoid_radius_m);
        big_r2 *= big_r2;
        small_r2 *= small_r2;
        float dx = x_m - o->x_m;
        float dy = y_m - o->y_m;
        float nu2 = o->nu * o->nu;
        float xi2 = o->xi * o->xi;
        float d2 = dx * dx / nu2 + dy * dy / xi2;
        if (d2 >= big_r2) {
            continue;
        }
        r.active_count++;
        /* Outward normal of the ellipse through the robot (the direction of grad d^2). */
        float nx = dx / nu2;
        float ny = dy / xi2;
        float norm = sqrtf(nx * nx + ny * ny);
        if (norm > 0.0f) {
            nx /= norm;
            ny /= norm;
        } else {
            nx = 1.0f; /* At the exact centre the normal is undefined: repel along +x. */
            ny = 0.0f;
        }
        float gx = -limit * nx;
        float gy = -limit * ny;
        if (d2 <= small_r2) {
            /* Emergency: the formula gives 0 here; use the full magnitude, pointing inward, so -k grad V pushes out. */
            r.inside_r = true;
        } else {
            float den = d2 - small_r2;
            float common = 4.0f * (big_r2 - small_r2) * (d2 - big_r2) / (den * den * den);
            float fx = common * dx / nu2;
            float fy = common * dy / xi2;
            if (cs_is_finite_f(fx) && cs_is_finite_f(fy)) {
                gx = fx;
                gy = fy;
                saturate(&gx, &gy, limit);
            }
        }
        r.grad_x_per_m += gx;
        r.grad_y_per_m += gy;
    }
    saturate(&r.grad_x_per_m, &r.grad_y_per_m, limit);
    r.active = r.active_count > 0;
    r.vx_mps = -cfg->gain_m2ps * r.grad_x_per_m;
    r.vy_mps = -cfg->gain_m2ps * r.grad_y_per_m;
    *out = r;
    return (int)r.active_count;
}
