/// clusterspace firmware: the robot application (see app.h).
#include "app.h"

#include <string.h>

/* The scheduler holds the three rates cs_app_init adds. */
CS_STATIC_ASSERT(CS_SCHEDULER_MAX_RATES >= 3u, "the scheduler holds the control, telemetry and heartbeat rates");
/* The step's HIL buffer takes at least one whole header, so each read can make progress on a frame. */
CS_STATIC_ASSERT(CS_APP_HIL_BUFFER_BYTES >= 16u && CS_APP_RADIO_CHUNK_BYTES >= 16u, "I/O chunks of a useful size");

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

static void apply_telemetry_rate(cs_app_t *app);

int cs_app_init(cs_app_t *app, const cs_app_config_t *cfg, const cs_hal_t *io) {
    if (app == NULL || cfg == NULL || io == NULL) {
        return CS_ERR_ARGUMENT;
    }
    memset(app, 0, sizeof(*app));
    if (cs_robot_init(&app->robot, &cfg->robot) != CS_OK || cs_link_init(&app->link, &cfg->link, io) != CS_OK) {
        return CS_ERR_ARGUMENT;
    }
    cs_mav_rx_cfg_t rx_cfg = {.key = NULL, .unsigned_msgids = NULL, .unsigned_count = 0u, .new_stream_window_10us = 0u};
    cs_mav_tx_cfg_t tx_cfg = {
        .system_id = cfg->link.system_id, .component_id = CS_LINK_COMPONENT_ID, .link_id = 0u, .first_seq = 0u,
        .key = NULL};
    /* Fixed, valid arguments: none of these can fail, and a broken invariant shows as a negative rate id. */
    int status = cs_scheduler_init(&app->sched, CS_SCHEDULER_BASE_HZ);
    app->rate_control = cs_scheduler_add(&app->sched, "control", CS_RATE_CONTROL_HZ);
    app->rate_telemetry = cs_scheduler_add(&app->sched, "telemetry", CS_RATE_TELEMETRY_HZ);
    app->rate_heartbeat = cs_scheduler_add(&app->sched, "heartbeat", CS_RATE_HEARTBEAT_HZ);
    /* Each robot sends in its own phase (its id's slot): a cluster that starts together does not burst the radio. */
    apply_telemetry_rate(app);
    if (status == CS_OK) {
        status = cs_scheduler_stagger(&app->sched, app->rate_telemetry, cfg->link.system_id - 1u);
    }
    if (status == CS_OK) {
        status = cs_scheduler_stagger(&app->sched, app->rate_heartbeat, cfg->link.system_id - 1u);
    }
    cs_hil_hal_init(&app->hh);
    if (status == CS_OK) {
        status = cs_hil_hal_fill(&app->hh, &app->robot_hal);
    }
    if (status == CS_OK) {
        status = cs_mav_rx_init(&app->hil_rx, &rx_cfg);
    }
    cs_mav_parser_reset(&app->hil_parser);
    if (status == CS_OK) {
        status = cs_mav_tx_init(&app->hil_tx, &tx_cfg);
    }
    if (status != CS_OK || app->rate_control < 0 || app->rate_telemetry < 0 || app->rate_heartbeat < 0) {
        return CS_ERR_STATE;
    }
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
    app->lockstep.time_us = app->hh.time_us;
    app->lockstep.radio_rx_target = m.radio_rx_bytes_total;
    app->lockstep.can_rx_target = m.can_rx_frames_total;
    app->lockstep.pending = true;
    app->counters.steps++;
}

int cs_app_hil_input(cs_app_t *app, const uint8_t *bytes, size_t length, size_t *consumed) {
    if (app == NULL || (bytes == NULL && length > 0u) || consumed == NULL) {
        return CS_ERR_ARGUMENT;
    }
    *consumed = 0u;
    if (app->lockstep.pending) {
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
    if (!app->lockstep.pending) {
        return CS_ERR_STATE;
    }
    *radio_rx_bytes_total = app->lockstep.radio_rx_target;
    *can_rx_frames_total = app->lockstep.can_rx_target;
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

/* TELEM_HZ is a parameter (PARAM_SET may change it at any time): follow it at the next tick boundary. The divider
   is a function of the value alone, and setting the same divider again changes nothing: work only on a change. */
static void apply_telemetry_rate(cs_app_t *app) {
    const float hz = cs_param(cs_robot_params(&app->robot), CS_PARAM_TELEM_HZ);
    if (hz == app->telemetry_hz_applied) {
        return;
    }
    app->telemetry_hz_applied = hz;
    float ticks = (float)CS_SCHEDULER_BASE_HZ / hz + 0.5f;
    uint32_t divider = (uint32_t)cs_clamp_f(ticks, 1.0f, (float)CS_SCHEDULER_BASE_HZ);
    (void)cs_scheduler_set_divider(&app->sched, app->rate_telemetry, divider); /* a valid id, a divider >= 1 */
}

int cs_app_tick(cs_app_t *app) {
    if (app == NULL) {
        return CS_ERR_ARGUMENT;
    }
    apply_telemetry_rate(app);
    cs_scheduler_tick(&app->sched);
    if (cs_scheduler_due(&app->sched, app->rate_control)) {
        (void)cs_robot_tick(&app->robot, &app->robot_hal); /* fails only for NULL; faults are in the status flags */
    }
    uint32_t due = 0u;
    due |= cs_scheduler_due(&app->sched, app->rate_telemetry) ? CS_LINK_DUE_TELEMETRY : 0u;
    due |= cs_scheduler_due(&app->sched, app->rate_heartbeat) ? CS_LINK_DUE_HEARTBEAT : 0u;
    (void)cs_link_service(&app->link, &app->robot, app->hh.time_us, due); /* a count; drops are counted inside */
    app->lockstep.pending = false;
    app->counters.ticks++;
    return CS_OK;
}

int cs_app_hil_actuators(cs_app_t *app, uint8_t *out, size_t capacity) {
    if (app == NULL || out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    mavlink_cs_hil_actuators_t m;
    memset(&m, 0, sizeof m);
    m.sim_time_us = app->lockstep.time_us;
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

/* ---------- the lockstep step (cs_app_step) ---------- */

static int step_failed(cs_app_t *app, cs_app_io_t io, int code) {
    app->lockstep.failed_io = io;
    return code;
}

/* Step 1: parses buffered HIL link bytes, reading more, until a CS_HIL_SENSORS makes a step pending.
   Returns 1, 0 (no message yet) or the failure. */
static int take_sensors_message(cs_app_t *app, const cs_app_port_t *port) {
    cs_app_lockstep_t *ls = &app->lockstep;
    uint32_t reads = 0u;
    /* Bounded: each pass parses the whole buffer (a message may end in it) or reads, at most READS_PER_CALL times. */
    for (uint32_t pass = 0u; !ls->pending && pass <= 2u * CS_APP_HIL_READS_PER_CALL; pass++) {
        if (ls->hil_offset >= ls->hil_length) {
            if (reads >= CS_APP_HIL_READS_PER_CALL) {
                return 0;
            }
            reads++;
            const int n = port->hil_read(port->user, ls->hil_buffer, sizeof ls->hil_buffer);
            if (n <= 0) {
                return n < 0 ? step_failed(app, CS_APP_IO_HIL_READ, n) : 0;
            }
            if ((size_t)n > sizeof ls->hil_buffer) {
                return step_failed(app, CS_APP_IO_HIL_READ, CS_ERR_IO);
            }
            ls->hil_length = (size_t)n;
            ls->hil_offset = 0u;
        }
        size_t used = 0u;
        /* 1 (a step) or 0 (none yet): app is valid and no step is pending here. */
        (void)cs_app_hil_input(app, ls->hil_buffer + ls->hil_offset, ls->hil_length - ls->hil_offset, &used);
        ls->hil_offset += used;
    }
    return ls->pending ? 1 : 0;
}

/* Step 2, the radio: reads until the step's total is reached, never beyond. *reads counts toward the bound. */
static int drain_radio(cs_app_t *app, const cs_app_port_t *port, uint32_t *reads) {
    cs_app_lockstep_t *ls = &app->lockstep;
    uint8_t chunk[CS_APP_RADIO_CHUNK_BYTES];
    for (; (int32_t)(ls->radio_rx_target - ls->radio_rx_bytes) > 0; (*reads)++) { /* bounded by *reads */
        if (*reads >= CS_APP_STEP_MAX_READS) {
            return step_failed(app, CS_APP_IO_RADIO_READ, CS_ERR_TIMEOUT);
        }
        const uint32_t missing = ls->radio_rx_target - ls->radio_rx_bytes;
        const size_t want = missing < sizeof chunk ? (size_t)missing : sizeof chunk;
        const int n = port->radio_read(port->user, chunk, want);
        if (n < 0 || (size_t)n > want) {
            return step_failed(app, CS_APP_IO_RADIO_READ, n < 0 ? n : CS_ERR_IO);
        }
        ls->radio_rx_bytes += (uint32_t)n;
        (void)cs_app_radio_input(app, chunk, (size_t)n); /* a count of messages; the link counts every drop */
    }
    return CS_OK;
}

/* Step 2, CAN: takes frames until the step's total is reached; a malformed datagram counts, as the bus sent it. */
static int drain_can(cs_app_t *app, const cs_app_port_t *port, uint32_t *reads) {
    cs_app_lockstep_t *ls = &app->lockstep;
    for (; (int32_t)(ls->can_rx_target - ls->can_rx_frames) > 0; (*reads)++) { /* bounded by *reads */
        if (*reads >= CS_APP_STEP_MAX_READS) {
            return step_failed(app, CS_APP_IO_CAN_READ, CS_ERR_TIMEOUT);
        }
        cs_canfd_frame_t frame;
        const int r = port->can_read(port->user, &frame);
        if (r == 1) {
            ls->can_rx_frames++;
            (void)cs_app_can_input(app, &frame); /* a count of messages; the link counts every drop */
        } else if (r == CS_ERR_PROTOCOL) {
            ls->can_rx_frames++;
            ls->can_rx_malformed++;
        } else if (r != 0) {
            return step_failed(app, CS_APP_IO_CAN_READ, r < 0 ? r : CS_ERR_IO);
        }
    }
    return CS_OK;
}

int cs_app_step(cs_app_t *app, const cs_app_port_t *port) {
    if (app == NULL || port == NULL || port->hil_read == NULL || port->hil_write == NULL) {
        return CS_ERR_ARGUMENT;
    }
    app->lockstep.failed_io = CS_APP_IO_NONE;
    int status = app->lockstep.pending ? 1 : take_sensors_message(app, port);
    if (status != 1) {
        return status;
    }
    /* The order of a step is the protocol's: every byte of the step in before the tick, none of the next. */
    uint32_t reads = 0u;
    status = port->radio_read != NULL ? drain_radio(app, port, &reads) : CS_OK;
    if (status == CS_OK && port->can_read != NULL) {
        status = drain_can(app, port, &reads);
    }
    if (status != CS_OK) {
        return status; /* still pending: a later call reads on toward the same totals */
    }
    if (port->tick_begin != NULL) {
        port->tick_begin(port->user);
    }
    (void)cs_app_tick(app); /* fails only for NULL */
    uint32_t load_dpct = 0u;
    if (port->tick_end != NULL && port->tick_end(port->user, &load_dpct)) {
        cs_app_set_cpu_load(app, load_dpct);
    }
    /* The answer goes last: the HIL reads the tick's radio bytes and CAN frames by the totals it carries. */
    uint8_t answer[CS_MAV_MAX_PACKET_LEN];
    const int length = cs_app_hil_actuators(app, answer, sizeof answer);
    if (length <= 0) {
        return step_failed(app, CS_APP_IO_NONE, length < 0 ? length : CS_ERR_CAPACITY);
    }
    const int written = port->hil_write(port->user, answer, (size_t)length);
    if (written != length) {
        return step_failed(app, CS_APP_IO_HIL_WRITE, written < 0 ? written : CS_ERR_IO);
    }
    return 1;
}
