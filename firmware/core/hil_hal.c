/// clusterspace firmware: the HIL-fed cs_hal_t (see hil_hal.h).
#include "hil_hal.h"

static uint64_t hh_time_us(void *user) {
    return ((const cs_hil_hal_t *)user)->time_us;
}

static void hh_motors_set(void *user, float left_duty, float right_duty) {
    cs_hil_hal_t *hh = user;
    /* A non-finite duty is treated as zero: the HIL must never receive NaN. */
    hh->left_duty = cs_is_finite_f(left_duty) ? cs_clamp_f(left_duty, -1.0f, 1.0f) : 0.0f;
    hh->right_duty = cs_is_finite_f(right_duty) ? cs_clamp_f(right_duty, -1.0f, 1.0f) : 0.0f;
    hh->motor_sets++;
}

static int hh_encoders_read(void *user, int32_t *left_counts, int32_t *right_counts) {
    const cs_hil_hal_t *hh = user;
    if (!hh->have_sensors) {
        return CS_ERR_STATE;
    }
    *left_counts = hh->sensors.encoder_left_counts;
    *right_counts = hh->sensors.encoder_right_counts;
    return CS_OK;
}

static int hh_gyro_read(void *user, float *rate_z_radps) {
    const cs_hil_hal_t *hh = user;
    if (!hh->have_sensors) {
        return CS_ERR_STATE;
    }
    *rate_z_radps = hh->sensors.gyro_z_radps;
    return CS_OK;
}

static int hh_compass_read(void *user, float *heading_rad) {
    const cs_hil_hal_t *hh = user;
    if (!hh->have_sensors) {
        return CS_ERR_STATE;
    }
    *heading_rad = hh->sensors.compass_heading_rad;
    return CS_OK;
}

static int hh_uwb_read(void *user, float *x_m, float *y_m) {
    cs_hil_hal_t *hh = user;
    if (!hh->have_sensors) {
        return CS_ERR_STATE;
    }
    if (!hh->uwb_fresh) {
        return 0;
    }
    hh->uwb_fresh = false;
    *x_m = hh->sensors.uwb_x_m;
    *y_m = hh->sensors.uwb_y_m;
    return 1;
}

void cs_hil_hal_init(cs_hil_hal_t *hh) {
    if (hh != NULL) {
        cs_hil_hal_t zero = {0};
        *hh = zero;
    }
}

int cs_hil_hal_fill(cs_hil_hal_t *hh, cs_hal_t *hal) {
    if (hh == NULL || hal == NULL) {
        return CS_ERR_ARGUMENT;
    }
    cs_hal_t filled = {0};
    filled.user = hh;
    filled.time_us = hh_time_us;
    filled.motors_set = hh_motors_set;
    filled.encoders_read = hh_encoders_read;
    filled.gyro_read = hh_gyro_read;
    filled.compass_read = hh_compass_read;
    filled.uwb_read = hh_uwb_read;
    *hal = filled;
    return CS_OK;
}

int cs_hil_hal_set_sensors(cs_hil_hal_t *hh, const cs_hil_sensors_t *sensors) {
    if (hh == NULL || sensors == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const bool finite = cs_is_finite_f(sensors->gyro_z_radps) && cs_is_finite_f(sensors->compass_heading_rad) &&
                        (!sensors->uwb_valid || (cs_is_finite_f(sensors->uwb_x_m) && cs_is_finite_f(sensors->uwb_y_m)));
    if (!finite || sensors->sim_time_us < hh->time_us) {
        hh->rejected++;
        return CS_ERR_ARGUMENT;
    }
    hh->sensors = *sensors;
    hh->time_us = sensors->sim_time_us;
    hh->have_sensors = true;
    hh->uwb_fresh = sensors->uwb_valid;
    return CS_OK;
}

void cs_hil_hal_set_time(cs_hil_hal_t *hh, uint64_t now_us) {
    if (hh != NULL && now_us > hh->time_us) {
        hh->time_us = now_us;
    }
}
