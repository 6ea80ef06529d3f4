#include "wheel_pid.h"

static bool dt_ok(float dt_s) {
    return cs_is_finite_f(dt_s) && dt_s > 0.0f && dt_s <= CS_WHEEL_PID_MAX_DT_S;
}

int32_t cs_encoder_delta(int32_t now_counts, int32_t before_counts) {
    /* Unsigned subtraction wraps by definition; map the result back to a signed value without an
       implementation-defined conversion. */
    uint32_t diff = (uint32_t)now_counts - (uint32_t)before_counts;
    if (diff <= (uint32_t)INT32_MAX) {
        return (int32_t)diff;
    }
    return -(int32_t)(UINT32_MAX - diff) - 1;
}

int cs_wheel_pid_config_check(const cs_wheel_pid_config_t *cfg) {
    if (cfg == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const float nonneg[] = {cfg->kp, cfg->ki, cfg->kd, cfg->filter_tau_s, cfg->integrator_limit};
    for (size_t i = 0; i < sizeof nonneg / sizeof nonneg[0]; i++) {
        if (!cs_is_finite_f(nonneg[i]) || nonneg[i] < 0.0f) {
            return CS_ERR_ARGUMENT;
        }
    }
    if (!cs_is_finite_f(cfg->max_speed_radps) || cfg->max_speed_radps <= 0.0f ||
        !cs_is_finite_f(cfg->counts_per_rev) || cfg->counts_per_rev <= 0.0f || cfg->integrator_limit > 1.0f) {
        return CS_ERR_ARGUMENT;
    }
    return CS_OK;
}

int cs_wheel_pid_init(cs_wheel_pid_t *pid, const cs_wheel_pid_config_t *cfg) {
    if (pid == NULL || cs_wheel_pid_config_check(cfg) != CS_OK) {
        return CS_ERR_ARGUMENT;
    }
    pid->cfg = *cfg;
    pid->last_counts = 0;
    pid->have_counts = false;
    pid->speed_radps = 0.0f;
    cs_wheel_pid_reset(pid);
    return CS_OK;
}

int cs_wheel_pid_configure(cs_wheel_pid_t *pid, const cs_wheel_pid_config_t *cfg) {
    if (pid == NULL || cs_wheel_pid_config_check(cfg) != CS_OK) {
        return CS_ERR_ARGUMENT;
    }
    pid->cfg = *cfg;
    pid->integrator = cs_clamp_f(pid->integrator, -cfg->integrator_limit, cfg->integrator_limit);
    return CS_OK;
}

void cs_wheel_pid_reset(cs_wheel_pid_t *pid) {
    if (pid == NULL) {
        return;
    }
    pid->integrator = 0.0f;
    pid->duty = 0.0f;
    pid->saturated = false;
    pid->prev_speed_radps = pid->speed_radps;
    pid->have_prev_speed = false;
}

int cs_wheel_pid_measure(cs_wheel_pid_t *pid, int32_t counts, float dt_s, float *speed_radps) {
    if (pid == NULL) {
        return CS_ERR_ARGUMENT;
    }
    int rc = CS_OK;
    if (!pid->have_counts) {
        pid->have_counts = true;
    } else if (!dt_ok(dt_s)) {
        rc = CS_ERR_ARGUMENT;
    } else {
        float delta = (float)cs_encoder_delta(counts, pid->last_counts);
        float raw_radps = delta * CS_TWO_PI_F / (pid->cfg.counts_per_rev * dt_s);
        float alpha = dt_s / (pid->cfg.filter_tau_s + dt_s);
        float filtered = pid->speed_radps + alpha * (raw_radps - pid->speed_radps);
        if (cs_is_finite_f(filtered)) {
            pid->speed_radps = filtered;
        }
    }
    pid->last_counts = counts;
    if (speed_radps != NULL) {
        *speed_radps = pid->speed_radps;
    }
    return rc;
}

int cs_wheel_pid_update(cs_wheel_pid_t *pid, float ref_radps, float dt_s, float *duty) {
    if (pid == NULL) {
        return CS_ERR_ARGUMENT;
    }
    int rc = CS_OK;
    if (!dt_ok(dt_s) || !cs_is_finite_f(ref_radps)) {
        rc = CS_ERR_ARGUMENT;
    } else {
        const cs_wheel_pid_config_t *c = &pid->cfg;
        float ref = cs_clamp_f(ref_radps, -c->max_speed_radps, c->max_speed_radps);
        float error = ref - pid->speed_radps;

        /* Anti-windup: integrate only when the last output was not saturated in the error's direction. */
        bool pushing_high = pid->saturated && pid->duty > 0.0f && error > 0.0f;
        bool pushing_low = pid->saturated && pid->duty < 0.0f && error < 0.0f;
        if (!pushing_high && !pushing_low) {
            float next = pid->integrator + c->ki * error * dt_s;
            if (cs_is_finite_f(next)) {
                pid->integrator = cs_clamp_f(next, -c->integrator_limit, c->integrator_limit);
            }
        }

        float derivative = 0.0f;
        if (pid->have_prev_speed) {
            derivative = -c->kd * (pid->speed_radps - pid->prev_speed_radps) / dt_s;
        }
        pid->prev_speed_radps = pid->speed_radps;
        pid->have_prev_speed = true;

        float out = ref / c->max_speed_radps + c->kp * error + pid->integrator + derivative;
        if (!cs_is_finite_f(out)) {
            out = 0.0f;
        }
        pid->saturated = out > 1.0f || out < -1.0f;
        pid->duty = cs_clamp_f(out, -1.0f, 1.0f);
    }
    if (duty != NULL) {
        *duty = pid->duty;
    }
    return rc;
}
