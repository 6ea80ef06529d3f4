#include "robot.h"

#include <math.h>

/* The estimator starts from cfg's pose guess with these standard deviations, so the first fixes are accepted
   wherever the robot really is (within about 18 m) and whatever its heading. */
#define CS_ROBOT_INITIAL_SIGMA_M 5.0f
#define CS_ROBOT_INITIAL_SIGMA_RAD CS_PI_F

void cs_robot_config_default(cs_robot_config_t *cfg) {
    if (cfg == NULL) {
        return;
    }
    cfg->wheel_radius_m = CS_WHEEL_RADIUS_M;
    cfg->track_width_m = CS_TRACK_WIDTH_M;
    cfg->counts_per_rev = CS_ENCODER_COUNTS_PER_WHEEL_REV;
    cfg->max_wheel_speed_radps = CS_MAX_WHEEL_SPEED_RADPS;
    cfg->control_rate_hz = CS_CONTROL_RATE_HZ;
    cfg->initial_x_m = 0.0f;
    cfg->initial_y_m = 0.0f;
    cfg->initial_heading_rad = 0.0f;
}

static bool config_ok(const cs_robot_config_t *cfg) {
    const float positive[] = {cfg->wheel_radius_m, cfg->track_width_m, cfg->counts_per_rev,
                              cfg->max_wheel_speed_radps};
    for (size_t i = 0; i < sizeof positive / sizeof positive[0]; i++) {
        if (!cs_is_finite_f(positive[i]) || positive[i] <= 0.0f) {
            return false;
        }
    }
    return cfg->control_rate_hz >= 1u && cfg->control_rate_hz <= 1000u && cs_is_finite_f(cfg->initial_x_m) &&
           cs_is_finite_f(cfg->initial_y_m) && cs_is_finite_f(cfg->initial_heading_rad);
}

/* Module configurations derived from the robot constants and a parameter table. */
typedef struct {
    cs_wheel_pid_config_t wheel;
    cs_velocity_track_config_t track;
    cs_avoidance_config_t avoid;
    cs_estimator_config_t est;
} derived_t;

static void derive(const cs_robot_config_t *cfg, const cs_params_t *p, derived_t *d) {
    d->wheel.kp = cs_param(p, CS_PARAM_WHL_KP);
    d->wheel.ki = cs_param(p, CS_PARAM_WHL_KI);
    d->wheel.kd = cs_param(p, CS_PARAM_WHL_KD);
    d->wheel.integrator_limit = cs_param(p, CS_PARAM_WHL_I_MAX);
    d->wheel.filter_tau_s = cs_param(p, CS_PARAM_WHL_FILT_S);
    d->wheel.max_speed_radps = cfg->max_wheel_speed_radps;
    d->wheel.counts_per_rev = cfg->counts_per_rev;

    d->track.wheel_radius_m = cfg->wheel_radius_m;
    d->track.track_width_m = cfg->track_width_m;
    d->track.max_wheel_speed_radps = cfg->max_wheel_speed_radps;
    d->track.v_max_mps = cs_param(p, CS_PARAM_VT_V_MAX);
    d->track.omega_max_radps = cs_param(p, CS_PARAM_VT_W_MAX);
    d->track.heading_gain_per_s = cs_param(p, CS_PARAM_VT_HEAD_KP);
    d->track.hold_speed_mps = cs_param(p, CS_PARAM_VT_HOLD_MPS);

    d->avoid.gain_m2ps = cs_param(p, CS_PARAM_AV_K);
    d->avoid.gradient_limit_per_m = cs_param(p, CS_PARAM_AV_GRAD_MAX);
    d->avoid.default_detect_radius_m = cs_param(p, CS_PARAM_AV_R_DETECT);
    d->avoid.default_avoid_radius_m = cs_param(p, CS_PARAM_AV_R_AVOID);

    d->est.sigma_speed_mps = cs_param(p, CS_PARAM_EST_SIG_V);
    d->est.sigma_turn_radps = cs_param(p, CS_PARAM_EST_SIG_W);
    d->est.sigma_uwb_m = cs_param(p, CS_PARAM_EST_SIG_UWB);
    d->est.sigma_compass_rad = cs_param(p, CS_PARAM_EST_SIG_CMP);
    d->est.gate_uwb_chi2 = cs_param(p, CS_PARAM_EST_GATE_UWB);
    d->est.gate_compass_chi2 = cs_param(p, CS_PARAM_EST_GATE_CMP);
    d->est.fix_timeout_s = cs_param(p, CS_PARAM_EST_FIX_TMO);
    d->est.initial_sigma_m = CS_ROBOT_INITIAL_SIGMA_M;
    d->est.initial_sigma_rad = CS_ROBOT_INITIAL_SIGMA_RAD;
}

/* Checks every derived configuration (and the stored obstacles against the avoidance one). */
static bool derived_ok(const derived_t *d, const cs_obstacle_t *obstacles, size_t count) {
    if (cs_wheel_pid_config_check(&d->wheel) != CS_OK || cs_velocity_track_config_check(&d->track) != CS_OK ||
        cs_avoidance_config_check(&d->avoid) != CS_OK || cs_estimator_config_check(&d->est) != CS_OK) {
        return false;
    }
    for (size_t i = 0; i < count && i < CS_AVOIDANCE_MAX_OBSTACLES; i++) {
        if (cs_obstacle_check(&d->avoid, &obstacles[i]) != CS_OK) {
            return false;
        }
    }
    return true;
}

static void zero_status(cs_robot_status_t *s) {
    cs_robot_status_t zero = {0};
    *s = zero;
}

int cs_robot_init(cs_robot_t *robot, const cs_robot_config_t *cfg) {
    if (robot == NULL || cfg == NULL || !config_ok(cfg)) {
        return CS_ERR_ARGUMENT;
    }
    cs_params_t params;
    cs_params_init(&params);
    derived_t d;
    derive(cfg, &params, &d);
    if (!derived_ok(&d, NULL, 0)) {
        return CS_ERR_ARGUMENT;
    }
    robot->cfg = *cfg;
    robot->dt_s = 1.0f / (float)cfg->control_rate_hz;
    robot->params = params;
    robot->track_cfg = d.track;
    robot->avoid_cfg = d.avoid;
    /* config_ok checked the pose, derived_ok these settings: none of the three can fail. */
    (void)cs_wheel_pid_init(&robot->wheel_left, &d.wheel);  /* checked above */
    (void)cs_wheel_pid_init(&robot->wheel_right, &d.wheel); /* checked above */
    (void)cs_estimator_init(&robot->est, &d.est, cfg->initial_x_m, cfg->initial_y_m, /* checked above */
                            cfg->initial_heading_rad);
    robot->obstacle_count = 0;
    robot->obstacles_us = 0;
    robot->cmd_xdot_mps = 0.0f;
    robot->cmd_ydot_mps = 0.0f;
    robot->cmd_us = 0;
    robot->have_cmd = false;
    zero_status(&robot->status);
    robot->status.x_m = robot->est.x_m;
    robot->status.y_m = robot->est.y_m;
    robot->status.heading_rad = robot->est.heading_rad;
    robot->status.flags = CS_ROBOT_FLAG_FAILSAFE | CS_ROBOT_FLAG_EST_DEGRADED;
    return CS_OK;
}

/* Scales (*x, *y) down to length limit when it is longer, keeping its direction. Scaled by the larger component
   first: x^2 + y^2 would overflow to inf for |x| above about 1.8e19 and turn a huge command into (0, 0). */
static void limit_speed(float *x_mps, float *y_mps, float limit_mps) {
    const float ax = fabsf(*x_mps);
    const float ay = fabsf(*y_mps);
    const float big = ax > ay ? ax : ay;
    if (big > 0.0f) {
        const float ux = *x_mps / big;
        const float uy = *y_mps / big;
        const float unit_norm = sqrtf(ux * ux + uy * uy); /* in [1, sqrt(2)] */
        if (big * unit_norm > limit_mps) {
            *x_mps = ux * (limit_mps / unit_norm);
            *y_mps = uy * (limit_mps / unit_norm);
        }
    }
}

int cs_robot_set_command(cs_robot_t *robot, float xdot_mps, float ydot_mps, uint64_t now_us) {
    if (robot == NULL || !cs_is_finite_f(xdot_mps) || !cs_is_finite_f(ydot_mps)) {
        return CS_ERR_ARGUMENT;
    }
    limit_speed(&xdot_mps, &ydot_mps, cs_param(&robot->params, CS_PARAM_CMD_MAX_MPS));
    robot->cmd_xdot_mps = xdot_mps;
    robot->cmd_ydot_mps = ydot_mps;
    robot->cmd_us = now_us;
    robot->have_cmd = true;
    return CS_OK;
}

void cs_robot_clear_command(cs_robot_t *robot) {
    if (robot != NULL) {
        robot->cmd_xdot_mps = 0.0f;
        robot->cmd_ydot_mps = 0.0f;
        robot->have_cmd = false;
    }
}

int cs_robot_set_obstacles(cs_robot_t *robot, const cs_obstacle_t *list, size_t count, uint64_t now_us) {
    if (robot == NULL || count > CS_AVOIDANCE_MAX_OBSTACLES || (count > 0 && list == NULL)) {
        return CS_ERR_ARGUMENT;
    }
    for (size_t i = 0; i < count; i++) {
        if (cs_obstacle_check(&robot->avoid_cfg, &list[i]) != CS_OK) {
            return CS_ERR_ARGUMENT;
        }
    }
    for (size_t i = 0; i < count; i++) {
        robot->obstacles[i] = list[i];
    }
    robot->obstacle_count = count;
    robot->obstacles_us = now_us;
    return CS_OK;
}

const cs_params_t *cs_robot_params(const cs_robot_t *robot) {
    return robot == NULL ? NULL : &robot->params;
}

int cs_robot_param_set(cs_robot_t *robot, size_t index, float value) {
    if (robot == NULL) {
        return CS_ERR_ARGUMENT;
    }
    cs_params_t next = robot->params;
    int rc = cs_params_set(&next, index, value);
    if (rc != CS_OK) {
        return rc;
    }
    derived_t d;
    derive(&robot->cfg, &next, &d);
    if (!derived_ok(&d, robot->obstacles, robot->obstacle_count)) {
        return CS_ERR_REJECTED;
    }
    robot->params = next;
    /* A lower CMD_MAX_MPS applies to the command in force too, not only to the next one. */
    limit_speed(&robot->cmd_xdot_mps, &robot->cmd_ydot_mps, cs_param(&next, CS_PARAM_CMD_MAX_MPS));
    robot->track_cfg = d.track;
    robot->avoid_cfg = d.avoid;
    (void)cs_wheel_pid_configure(&robot->wheel_left, &d.wheel);  /* derived_ok checked: cannot fail */
    (void)cs_wheel_pid_configure(&robot->wheel_right, &d.wheel); /* as above */
    (void)cs_estimator_configure(&robot->est, &d.est);           /* as above */
    return CS_OK;
}

static bool hal_ok(const cs_hal_t *hal) {
    return hal != NULL && hal->time_us != NULL && hal->motors_set != NULL && hal->encoders_read != NULL &&
           hal->gyro_read != NULL && hal->compass_read != NULL && hal->uwb_read != NULL;
}

static bool watchdog_expired(const cs_robot_t *robot, uint64_t now_us) {
    if (!robot->have_cmd) {
        return true;
    }
    if (now_us < robot->cmd_us) {
        return false; /* stamped after this tick's clock read: fresh */
    }
    uint64_t timeout_us = (uint64_t)(cs_param(&robot->params, CS_PARAM_WD_TIMEOUT) * 1.0e6f);
    return now_us - robot->cmd_us >= timeout_us;
}

/* Reads all sensors and runs the estimator. Returns the status flags it raises. */
static uint32_t sense(cs_robot_t *robot, const cs_hal_t *hal, bool *wheels_ok) {
    uint32_t flags = 0;
    cs_robot_status_t *st = &robot->status;
    const float dt = robot->dt_s;
    int32_t left_counts = 0;
    int32_t right_counts = 0;
    *wheels_ok = hal->encoders_read(hal->user, &left_counts, &right_counts) == CS_OK;
    if (*wheels_ok) {
        /* dt is the control period: > 0; a period above CS_WHEEL_PID_MAX_DT_S (below 2 Hz) only records counts. */
        (void)cs_wheel_pid_measure(&robot->wheel_left, left_counts, dt, &st->wheel_left_radps);    /* see above */
        (void)cs_wheel_pid_measure(&robot->wheel_right, right_counts, dt, &st->wheel_right_radps); /* see above */
    } else {
        flags |= CS_ROBOT_FLAG_SENSOR_FAULT;
    }
    float v = 0.0f;
    float omega = 0.0f;
    cs_diff_drive_body(robot->cfg.wheel_radius_m, robot->cfg.track_width_m, st->wheel_left_radps,
                       st->wheel_right_radps, &v, &omega);
    float gyro = 0.0f;
    if (hal->gyro_read(hal->user, &gyro) == CS_OK && cs_is_finite_f(gyro)) {
        omega = gyro;
    } else {
        flags |= CS_ROBOT_FLAG_SENSOR_FAULT;
    }
    st->v_mps = v;
    st->omega_radps = omega;
    (void)cs_estimator_predict(&robot->est, v, omega, dt); /* non-finite speeds are refused and change nothing */

    float heading = 0.0f;
    if (hal->compass_read(hal->user, &heading) == CS_OK) {
        (void)cs_estimator_update_compass(&robot->est, heading); /* 0: gated (counted); < 0: not finite, no change */
    } else {
        flags |= CS_ROBOT_FLAG_SENSOR_FAULT;
    }
    float fx = 0.0f;
    float fy = 0.0f;
    int got = hal->uwb_read(hal->user, &fx, &fy);
    if (got == 1) {
        (void)cs_estimator_update_uwb(&robot->est, fx, fy); /* 0: gated (counted); < 0: not finite, no change */
    } else if (got < 0) {
        flags |= CS_ROBOT_FLAG_SENSOR_FAULT;
    }
    if (robot->est.degraded) {
        flags |= CS_ROBOT_FLAG_EST_DEGRADED;
    }
    return flags;
}

int cs_robot_tick(cs_robot_t *robot, const cs_hal_t *hal) {
    if (robot == NULL || !hal_ok(hal)) {
        return CS_ERR_ARGUMENT;
    }
    cs_robot_status_t *st = &robot->status;
    const float dt = robot->dt_s;
    uint64_t now_us = hal->time_us(hal->user);
    bool wheels_ok = false;
    uint32_t flags = sense(robot, hal, &wheels_ok);

    cs_avoidance_out_t av;
    /* The count of active obstacles is in av; on an error av is all zeros: no avoidance, the command alone. */
    (void)cs_avoidance_compute(&robot->avoid_cfg, robot->est.x_m, robot->est.y_m, robot->obstacles,
                               robot->obstacle_count, &av);
    flags |= av.active ? CS_ROBOT_FLAG_AVOID_ACTIVE : 0u;
    flags |= av.inside_r ? CS_ROBOT_FLAG_INSIDE_R : 0u;

    float duty_left = 0.0f;
    float duty_right = 0.0f;
    cs_velocity_track_out_t tr = {0};
    if (watchdog_expired(robot, now_us)) {
        flags |= CS_ROBOT_FLAG_FAILSAFE;
    }
    if ((flags & CS_ROBOT_FLAG_FAILSAFE) != 0u || !wheels_ok) {
        cs_wheel_pid_reset(&robot->wheel_left);
        cs_wheel_pid_reset(&robot->wheel_right);
    } else {
        float xdot = av.vx_mps + (av.inside_r ? 0.0f : robot->cmd_xdot_mps);
        float ydot = av.vy_mps + (av.inside_r ? 0.0f : robot->cmd_ydot_mps);
        /* On an error each leaves a safe output: tr all zeros (stop), the duty unchanged from the last tick. */
        (void)cs_velocity_track(&robot->track_cfg, robot->est.heading_rad, xdot, ydot, &tr); /* see above */
        (void)cs_wheel_pid_update(&robot->wheel_left, tr.left_radps, dt, &duty_left);    /* see above */
        (void)cs_wheel_pid_update(&robot->wheel_right, tr.right_radps, dt, &duty_right); /* see above */
    }
    hal->motors_set(hal->user, duty_left, duty_right);

    st->time_us = now_us;
    st->ticks++;
    st->x_m = robot->est.x_m;
    st->y_m = robot->est.y_m;
    st->heading_rad = robot->est.heading_rad;
    st->v_ref_mps = tr.v_mps;
    st->omega_ref_radps = tr.omega_radps;
    st->duty_left = duty_left;
    st->duty_right = duty_right;
    st->cmd_xdot_mps = robot->cmd_xdot_mps;
    st->cmd_ydot_mps = robot->cmd_ydot_mps;
    st->avoid_vx_mps = av.vx_mps;
    st->avoid_vy_mps = av.vy_mps;
    st->flags = flags;
    st->uwb_accepted = robot->est.uwb_accepted;
    st->uwb_rejected = robot->est.uwb_rejected;
    return CS_OK;
}

void cs_robot_status(const cs_robot_t *robot, cs_robot_status_t *out) {
    if (robot == NULL || out == NULL) {
        return;
    }
    *out = robot->status;
    out->obstacle_count = (uint8_t)robot->obstacle_count;
}
