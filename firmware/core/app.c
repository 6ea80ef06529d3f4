/// clusterspace firmware: the robot application (see app.h).
#include "app.h"

#include <string.h>

void cs_app_config_default(cs_app_config_t *cfg) {
    if (cfg == NULL) {
        return;
    }
    memset(cfg, 0, sizeof(*cfg));
    cs_robot_config_default(&cfg->robot);
    cfg->link.system_id = 1u;
    cfg->link.key = NULL;
    cfg->link.use_radio = true;
    cfg->link.use_can = false;
}

int cs_app_init(cs_app_t *app, const cs_app_config_t *cfg, const cs_hal_t *io) {
    if (app == NULL || cfg == NULL || io == NULL) {
        return CS_ERR_ARGUMENT;
    }
    memset(app, 0, sizeof(*app));
    if (cs_robot_init(&app->robot, &cfg->robot) != CS_OK || cs_link_init(&app->link, &cfg->link, io) != CS_OK) {
        return CS_ERR_ARGUMENT;
    }
    (void)cs_scheduler_init(&app->sched, CS_SCHEDULER_BASE_HZ);
    app->rate_control = cs_scheduler_add(&app->sched, "control", CS_RATE_CONTROL_HZ);
    app->rate_telemetry = cs_scheduler_add(&app->sched, "telemetry", CS_RATE_TELEMETRY_HZ);
    app->rate_heartbeat = cs_scheduler_add(&app->sched, "heartbeat", CS_RATE_HEARTBEAT_HZ);
    cs_hil_hal_init(&app->hh);
    (void)cs_hil_hal_fill(&app->hh, &app->robot_hal);
    cs_mav_rx_cfg_t rx_cfg = {.key = NULL, .unsigned_msgids = NULL, .unsigned_count = 0u, .new_stream_window_10us = 0u};
    (void)cs_mav_rx_init(&app->hil_rx, &rx_cfg);
    cs_mav_parser_reset(&app->hil_parser);
    cs_mav_tx_cfg_t tx_cfg = {
        .system_id = cfg->link.system_id, .component_id = CS_LINK_COMPONENT_ID, .link_id = 0u, .first_seq = 0u,
        .key = NULL};
    (void)cs_mav_tx_init(&app->hil_tx, &tx_cfg);
    return CS_OK;
}

static void take_sensors(cs_app_t *app, const mavlink_message_t *msg) {
    mavlink_cs_hil_sensors_t m;
    mavlink_msg_cs_hil_sensors_decode(msg, &m);
    cs_hil_sensors_t s = {
        .sim_time_us = m.sim_time_us,
        .encoder_left_counts = m.encoder_left_counts,
        .encoder_right_counts = m.encoder_right_counts,
        .gyro_z_radps = m.gyro_z_radps,
        .compass_heading_rad = m.compass_heading_rad,
        .uwb_x_m = m.uwb_x_m,
        .uwb_y_m = m.uwb_y_m,
        .uwb_valid = m.uwb_valid == 1u,
    };
    if (cs_hil_hal_set_sensors(&app->hh, &s) != CS_OK) {
        app->counters.sensors_rejected++;
    }
    app->step_time_us = app->hh.time_us;
    app->step_radio_total = m.radio_rx_bytes_total;
    app->step_can_total = m.can_rx_frames_total;
    app->step_pending = true;
    app->counters.steps++;
}

int cs_app_hil_input(cs_app_t *app, const uint8_t *bytes, size_t length, size_t *consumed) {
    if (app == NULL || (bytes == NULL && length > 0u) || consumed == NULL) {
        return CS_ERR_ARGUMENT;
    }
    *consumed = 0u;
    if (app->step_pending) {
        return CS_ERR_STATE;
    }
    size_t offset = 0u;
    int result = 0;
    mavlink_message_t msg;
    /* Each pass consumes input or takes a message the parser held after a resynchronisation (see link.c). */
    for (size_t pass = 0; pass <= length + CS_MAV_MAX_PACKET_LEN / 12u + 1u && result == 0; pass++) {
        size_t used = 0u;
        const int r = cs_mav_rx_bytes(&app->hil_rx, &app->hil_parser, bytes + offset, length - offset, &used, &msg);
        offset += used;
        if (r != 1) {
            break;
        }
        if (msg.msgid == MAVLINK_MSG_ID_CS_HIL_SENSORS) {
            take_sensors(app, &msg);
            result = 1;
        } else {
            app->counters.hil_other++;
        }
    }
    *consumed = offset;
    return result;
}

int cs_app_step_totals(const cs_app_t *app, uint32_t *radio_rx_bytes_total, uint32_t *can_rx_frames_total) {
    if (app == NULL || radio_rx_bytes_total == NULL || can_rx_frames_total == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (!app->step_pending) {
        return CS_ERR_STATE;
    }
    *radio_rx_bytes_total = app->step_radio_total;
    *can_rx_frames_total = app->step_can_total;
    return CS_OK;
}

void cs_app_set_time(cs_app_t *app, uint64_t now_us) {
    if (app != NULL) {
        cs_hil_hal_set_time(&app->hh, now_us);
    }
}

int cs_app_radio_input(cs_app_t *app, const uint8_t *bytes, size_t length) {
    if (app == NULL) {
        return CS_ERR_ARGUMENT;
    }
    return cs_link_radio_input(&app->link, &app->robot, bytes, length, app->hh.time_us);
}

int cs_app_can_input(cs_app_t *app, const cs_canfd_frame_t *frame) {
    if (app == NULL) {
        return CS_ERR_ARGUMENT;
    }
    return cs_link_can_input(&app->link, &app->robot, frame, app->hh.time_us);
}

/* TELEM_HZ is a parameter (PARAM_SET may change it at any time): follow it at the next tick boundary. */
static void apply_telemetry_rate(cs_app_t *app) {
    float hz = cs_param(cs_robot_params(&app->robot), CS_PARAM_TELEM_HZ);
    float ticks = (float)CS_SCHEDULER_BASE_HZ / hz + 0.5f;
    uint32_t divider = (uint32_t)cs_clamp_f(ticks, 1.0f, (float)CS_SCHEDULER_BASE_HZ);
    (void)cs_scheduler_set_divider(&app->sched, app->rate_telemetry, divider);
}

int cs_app_tick(cs_app_t *app) {
    if (app == NULL) {
        return CS_ERR_ARGUMENT;
    }
    apply_telemetry_rate(app);
    cs_scheduler_tick(&app->sched);
    if (cs_scheduler_due(&app->sched, app->rate_control)) {
        (void)cs_robot_tick(&app->robot, &app->robot_hal);
    }
    uint32_t due = 0u;
    due |= cs_scheduler_due(&app->sched, app->rate_telemetry) ? CS_LINK_DUE_TELEMETRY : 0u;
    due |= cs_scheduler_due(&app->sched, app->rate_heartbeat) ? CS_LINK_DUE_HEARTBEAT : 0u;
    (void)cs_link_service(&app->link, &app->robot, app->hh.time_us, due);
    app->step_pending = false;
    app->counters.ticks++;
    return CS_OK;
}

int cs_app_hil_actuators(cs_app_t *app, uint8_t *out, size_t capacity) {
    if (app == NULL || out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    mavlink_cs_hil_actuators_t m;
    memset(&m, 0, sizeof m);
    m.sim_time_us = app->step_time_us;
    m.left_duty = app->hh.left_duty;
    m.right_duty = app->hh.right_duty;
    m.status = cs_link_status_bits(&app->link, app->robot.status.flags);
    m.radio_tx_bytes_total = app->link.counters.radio_tx_bytes;
    m.can_tx_frames_total = app->link.counters.can_tx_frames;
    return cs_mav_tx_pack(&app->hil_tx, MAVLINK_MSG_ID_CS_HIL_ACTUATORS, &m, sizeof m, 0u, out, capacity);
}

void cs_app_set_cpu_load(cs_app_t *app, uint32_t load_dpct) {
    if (app != NULL) {
        cs_link_set_cpu_load(&app->link, load_dpct);
    }
}
