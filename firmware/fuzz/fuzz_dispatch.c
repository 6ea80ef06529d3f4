/// libFuzzer harness: the full receive path of one robot (radio bytes and CAN frames -> cs_link -> cs_robot), with
/// control ticks on a simulated HAL whose sensor readings also come from the input, under ASan and UBSan.
///
/// The link's key is NOT the shared vectors' key, so nothing of the untrusted operations can carry a valid
/// signature (the seeds' signed packets are, to this robot, wrongly signed). The station's own packets come only
/// from the trusted operation, which signs with the link's key. The input is a list of operations (low 3 bits):
///   0 radio:   n (1 byte), then n bytes of radio input;
///   1 can:     one CAN frame as in fuzz_can.c (id 4 bytes, length code, flags, data);
///   2 trusted: kind (1 byte: velocity, obstacle, PARAM_SET, COMMAND_LONG, PARAM_REQUEST_READ, arm by COMMAND_LONG
///              (refused), session opening), fix-up byte, payload bytes (the message's fields in wire order, NaN and
///              Inf included), signed by the station; the fix-ups make a session opening quote the boot nonce (or
///              not) at the station time = the robot's time, and give a velocity command an age of 0..150 ms or 1 s;
///   3 replay:  the last trusted packet again;
///   4 tick:    sensor readings (encoders 2 x 4 bytes, gyro, compass, UWB x and y as raw float bits, flags), then
///              one cs_robot_tick and one cs_link_service with telemetry and heartbeat due; time advances 10 ms;
///   5..7 gap:  time advances by the next byte in milliseconds (the watchdog must act).
/// Invariants:
///   - a radio, CAN or replay operation changes nothing the station controls: the robot's command (and watchdog
///     stamp), parameters, obstacle list, the armed state and the session (its opening and clock estimate) stay
///     byte for byte the same;
///   - the robot is armed only within a session; a velocity command is taken only when it is at most CMD_MAX_AGE
///     older than the robot's estimate of the station's clock (the stale check);
///   - after every operation the robot's command is finite and within CMD_MAX_MPS, every parameter is within its
///     range, every stored obstacle passes cs_obstacle_check;
///   - after every tick the motor duties given to the HAL are finite and within [-1, 1] and are zero when the robot
///     is disarmed or in failsafe, and the status the telemetry reports is finite;
///   - the watchdog: a tick WD_TIMEOUT or more after the last velocity command the robot accepted (or before any)
///     reports failsafe and gives zero duties.
#include <math.h>

#include "fuzz_common.h"
#include "link.h"

#define TICK_US 10000u
#define FUZZ_NONCE 0x0BADC0DEu

typedef struct {
    uint64_t time_us;
    int32_t enc_left, enc_right;
    float gyro_radps, compass_rad, uwb_x_m, uwb_y_m;
    uint8_t flags;  ///< Bit 0..3: encoder, gyro, compass, UWB read fails; bit 4: a UWB fix is there.
    float duty_left, duty_right;
    unsigned motors_calls;
    size_t radio_bytes;
    size_t can_frames;
} sim_t;

static uint64_t sim_time_us(void *user) {
    return ((sim_t *)user)->time_us;
}

static void sim_motors_set(void *user, float left, float right) {
    sim_t *s = user;
    s->duty_left = left;
    s->duty_right = right;
    s->motors_calls++;
}

static int sim_encoders_read(void *user, int32_t *left, int32_t *right) {
    sim_t *s = user;
    *left = s->enc_left;
    *right = s->enc_right;
    return (s->flags & 0x01u) != 0u ? CS_ERR_STATE : CS_OK;
}

static int sim_gyro_read(void *user, float *rate) {
    sim_t *s = user;
    *rate = s->gyro_radps;
    return (s->flags & 0x02u) != 0u ? CS_ERR_STATE : CS_OK;
}

static int sim_compass_read(void *user, float *heading) {
    sim_t *s = user;
    *heading = s->compass_rad;
    return (s->flags & 0x04u) != 0u ? CS_ERR_STATE : CS_OK;
}

static int sim_uwb_read(void *user, float *x, float *y) {
    sim_t *s = user;
    *x = s->uwb_x_m;
    *y = s->uwb_y_m;
    return (s->flags & 0x08u) != 0u ? CS_ERR_STATE : ((s->flags & 0x10u) != 0u ? 1 : 0);
}

static int sim_radio_write(void *user, const uint8_t *bytes, size_t length) {
    sim_t *s = user;
    (void)bytes;
    s->radio_bytes += length;
    return (int)length;
}

static int sim_can_write(void *user, const cs_canfd_frame_t *frame) {
    sim_t *s = user;
    FUZZ_CHECK(frame->len <= CS_CANFD_MAX_DATA);
    s->can_frames++;
    return 1;
}

/// The link's key: the vectors' key with every byte inverted (so no seed is validly signed for it).
static void link_key(uint8_t key[CS_MAV_KEY_LEN]) {
    for (size_t i = 0; i < CS_MAV_KEY_LEN; i++) {
        key[i] = (uint8_t)~fuzz_key()[i];
    }
}

typedef struct {
    sim_t sim;
    cs_hal_t hal;
    cs_robot_t robot;
    cs_link_t link;
    cs_mav_tx_t station;
    uint64_t station_ts_10us;
    uint8_t last[CS_MAV_MAX_PACKET_LEN];
    size_t last_len;
    bool commanded;            ///< The robot accepted a velocity command (the harness's own record, for the watchdog).
    uint64_t last_command_us;  ///< When it accepted the last one.
} dispatch_t;

/// What only the station may change.
typedef struct {
    float cmd_xdot_mps, cmd_ydot_mps;
    uint64_t cmd_us;
    bool have_cmd;
    cs_params_t params;
    cs_obstacle_t obstacles[CS_AVOIDANCE_MAX_OBSTACLES];
    size_t obstacle_count;
    bool armed;
    cs_session_t session;
} controlled_t;

static void snapshot(const dispatch_t *d, controlled_t *c) {
    memset(c, 0, sizeof(*c));
    c->cmd_xdot_mps = d->robot.cmd_xdot_mps;
    c->cmd_ydot_mps = d->robot.cmd_ydot_mps;
    c->cmd_us = d->robot.cmd_us;
    c->have_cmd = d->robot.have_cmd;
    c->params = d->robot.params;
    memcpy(c->obstacles, d->robot.obstacles, sizeof(c->obstacles));
    c->obstacle_count = d->robot.obstacle_count;
    c->armed = cs_link_armed(&d->link);
    c->session = d->link.session;
}

static void check_unchanged(const dispatch_t *d, const controlled_t *before) {
    controlled_t now;
    snapshot(d, &now);
    FUZZ_CHECK(memcmp(&now, before, sizeof(now)) == 0);
}

static void check_robot(const dispatch_t *d) {
    const cs_robot_t *r = &d->robot;
    FUZZ_CHECK(cs_is_finite_f(r->cmd_xdot_mps) && cs_is_finite_f(r->cmd_ydot_mps));
    const float limit = cs_param(&r->params, CS_PARAM_CMD_MAX_MPS);
    const float speed = sqrtf(r->cmd_xdot_mps * r->cmd_xdot_mps + r->cmd_ydot_mps * r->cmd_ydot_mps);
    if (!(speed <= limit * 1.0001f)) {
        fprintf(stderr, "command (%a, %a) m/s, speed %a above CMD_MAX_MPS %a\n", (double)r->cmd_xdot_mps,
                (double)r->cmd_ydot_mps, (double)speed, (double)limit);
    }
    FUZZ_CHECK(speed <= limit * 1.0001f);
    for (size_t i = 0; i < CS_PARAM_COUNT; i++) {
        const cs_param_def_t *def = cs_params_def(i);
        const float v = r->params.values[i];
        FUZZ_CHECK(def != NULL && cs_is_finite_f(v) && v >= def->min && v <= def->max);
    }
    FUZZ_CHECK(r->obstacle_count <= CS_AVOIDANCE_MAX_OBSTACLES);
    for (size_t i = 0; i < r->obstacle_count; i++) {
        FUZZ_CHECK(cs_obstacle_check(&r->avoid_cfg, &r->obstacles[i]) == CS_OK);
    }
}

static void radio_op(dispatch_t *d, const uint8_t *bytes, size_t n) {
    const int r = cs_link_radio_input(&d->link, &d->robot, bytes, n, d->sim.time_us);
    FUZZ_CHECK(r >= 0);
}

static void trusted_op(dispatch_t *d, fuzz_in_t *in) {
    static const uint32_t kinds[] = {MAVLINK_MSG_ID_CS_VELOCITY_CMD, MAVLINK_MSG_ID_CS_OBSTACLE,
                                     MAVLINK_MSG_ID_PARAM_SET, MAVLINK_MSG_ID_COMMAND_LONG,
                                     MAVLINK_MSG_ID_PARAM_REQUEST_READ, MAVLINK_MSG_ID_COMMAND_LONG,
                                     MAVLINK_MSG_ID_CS_SESSION_OPEN};
    const size_t kind = fuzz_u8(in) % (sizeof kinds / sizeof kinds[0]);
    const uint8_t fix = fuzz_u8(in);
    union {
        mavlink_cs_velocity_cmd_t velocity;
        mavlink_cs_obstacle_t obstacle;
        mavlink_param_set_t param_set;
        mavlink_command_long_t command;
        mavlink_param_request_read_t read;
        mavlink_cs_session_open_t session;
        uint8_t bytes[MAVLINK_MAX_PAYLOAD_LEN];
    } p;
    memset(&p, 0, sizeof(p));
    (void)fuzz_bytes(in, p.bytes, fuzz_u8(in));
    /* Fix-ups steer the fuzzer to the branches that take effect (bit 0 set: leave the fields as they came). */
    if ((fix & 0x01u) == 0u) {
        switch (kind) {
        case 0u: {
            p.velocity.robot_count = (uint8_t)(1u + (fix >> 1) % CS_LINK_MAX_ROBOT_ID);
            const uint64_t age_us = (fix & 0x80u) != 0u ? 1000000u : 10000u * ((fix >> 3) & 0xFu);
            const uint64_t now = cs_session_station_now_us(&d->link.session, d->sim.time_us);
            p.velocity.station_time_us = now > age_us ? now - age_us : 0u;
            break;
        }
        case 1u:
            p.obstacle.count = (uint8_t)((fix >> 1) % (CS_AVOIDANCE_MAX_OBSTACLES + 1u));
            p.obstacle.index = (uint8_t)((fix >> 5) % (p.obstacle.count > 0u ? p.obstacle.count : 1u));
            break;
        case 2u: {
            const cs_param_def_t *def = cs_params_def((fix >> 1) % CS_PARAM_COUNT);
            memset(p.param_set.param_id, 0, sizeof(p.param_set.param_id));
            memcpy(p.param_set.param_id, def->name, strlen(def->name));
            p.param_set.param_type = MAV_PARAM_TYPE_REAL32;
            p.param_set.target_system = 1u;
            break;
        }
        case 3u:
            p.command.target_system = 1u;
            p.command.command = (fix & 0x02u) != 0u ? MAV_CMD_COMPONENT_ARM_DISARM : MAV_CMD_DO_PAUSE_CONTINUE;
            break;
        case 4u:
            p.read.target_system = 0u;
            break;
        case 5u: /* arm by COMMAND_LONG: refused, it quotes no boot nonce */
            p.command.target_system = 1u;
            p.command.command = MAV_CMD_COMPONENT_ARM_DISARM;
            p.command.param1 = 1.0f;
            p.command.param2 = 0.0f;
            break;
        default: /* the session opening */
            p.session.target_system = 1u;
            p.session.boot_nonce = (fix & 0x02u) != 0u ? p.session.boot_nonce : FUZZ_NONCE;
            p.session.arm = (uint8_t)((fix >> 2) & 0x1u);
            p.session.station_time_us = d->sim.time_us;
            break;
        }
    }
    mavlink_cs_velocity_cmd_t sent_velocity;
    memcpy(&sent_velocity, p.bytes, sizeof sent_velocity);
    const uint64_t station_now_us = cs_session_station_now_us(&d->link.session, d->sim.time_us);
    const uint32_t commands = d->link.counters.commands_accepted;
    d->station_ts_10us += 1000u;
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(kinds[kind]);
    FUZZ_CHECK(entry != NULL);
    const int n = cs_mav_tx_pack(&d->station, kinds[kind], p.bytes, entry->max_msg_len, d->station_ts_10us, d->last,
                                 sizeof(d->last));
    FUZZ_CHECK(n > 0);
    d->last_len = (size_t)n;
    cs_mav_parser_reset(&d->link.radio_parser); /* the station's packet follows a gap: it must get through */
    const uint32_t accepted = d->link.rx.counters.accepted;
    radio_op(d, d->last, d->last_len);
    FUZZ_CHECK(d->link.rx.counters.accepted == accepted + 1u);
    if (d->link.counters.commands_accepted != commands) { /* the stale check held */
        d->commanded = true;
        d->last_command_us = d->sim.time_us;
        const uint64_t max_age_us = (uint64_t)(cs_param(&d->robot.params, CS_PARAM_CMD_MAX_AGE) * 1e6f);
        FUZZ_CHECK(kinds[kind] == MAVLINK_MSG_ID_CS_VELOCITY_CMD && d->link.session.open);
        FUZZ_CHECK(sent_velocity.station_time_us + max_age_us >= station_now_us);
    }
}

static float raw_float(fuzz_in_t *in) {
    const uint32_t bits = (uint32_t)fuzz_uint(in, 4u);
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

static void tick_op(dispatch_t *d, fuzz_in_t *in) {
    sim_t *s = &d->sim;
    s->enc_left = (int32_t)(uint32_t)fuzz_uint(in, 4u);
    s->enc_right = (int32_t)(uint32_t)fuzz_uint(in, 4u);
    s->gyro_radps = raw_float(in);
    s->compass_rad = raw_float(in);
    s->uwb_x_m = raw_float(in);
    s->uwb_y_m = raw_float(in);
    s->flags = fuzz_u8(in);
    const unsigned calls = s->motors_calls;
    FUZZ_CHECK(cs_robot_tick(&d->robot, &d->hal) == CS_OK);
    FUZZ_CHECK(s->motors_calls == calls + 1u);
    FUZZ_CHECK(cs_is_finite_f(s->duty_left) && cs_is_finite_f(s->duty_right));
    FUZZ_CHECK(fabsf(s->duty_left) <= 1.0f && fabsf(s->duty_right) <= 1.0f);
    cs_robot_status_t st;
    cs_robot_status(&d->robot, &st);
    if (!cs_link_armed(&d->link) || (st.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u) {
        FUZZ_CHECK(s->duty_left == 0.0f && s->duty_right == 0.0f);
    }
    const uint64_t watchdog_us = (uint64_t)(cs_param(&d->robot.params, CS_PARAM_WD_TIMEOUT) * 1.0e6f);
    if (!d->commanded || s->time_us - d->last_command_us >= watchdog_us) {
        FUZZ_CHECK((st.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u && s->duty_left == 0.0f && s->duty_right == 0.0f);
    }
    const float reported[] = {st.x_m, st.y_m, st.heading_rad, st.v_mps, st.omega_radps, st.v_ref_mps,
                              st.omega_ref_radps, st.cmd_xdot_mps, st.cmd_ydot_mps, st.avoid_vx_mps, st.avoid_vy_mps};
    for (size_t i = 0; i < sizeof reported / sizeof reported[0]; i++) {
        if (!cs_is_finite_f(reported[i])) {
            fprintf(stderr, "status field %zu (x, y, heading, v, omega, v_ref, omega_ref, cmd x, y, avoid x, y) "
                            "is %g\n", i, (double)reported[i]);
        }
        FUZZ_CHECK(cs_is_finite_f(reported[i]));
    }
    FUZZ_CHECK(cs_link_service(&d->link, &d->robot, s->time_us, CS_LINK_DUE_TELEMETRY | CS_LINK_DUE_HEARTBEAT) >= 0);
    s->time_us += TICK_US;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    static dispatch_t d; /* large (two frame buffers per parser): kept off the stack, reset on every input */
    memset(&d, 0, sizeof(d));
    d.sim.time_us = 1000000u;
    d.hal = (cs_hal_t){.user = &d.sim, .time_us = sim_time_us, .motors_set = sim_motors_set,
                       .encoders_read = sim_encoders_read, .gyro_read = sim_gyro_read,
                       .compass_read = sim_compass_read, .uwb_read = sim_uwb_read, .radio_write = sim_radio_write,
                       .can_write = sim_can_write};
    cs_robot_config_t rcfg;
    cs_robot_config_default(&rcfg);
    FUZZ_CHECK(cs_robot_init(&d.robot, &rcfg) == CS_OK);
    uint8_t key[CS_MAV_KEY_LEN];
    link_key(key);
    const cs_link_config_t lcfg = {.system_id = 1u, .key = key, .link_id = 0u, .timestamp_base_10us = 0u,
                                   .boot_nonce = FUZZ_NONCE, .use_radio = true, .use_can = true};
    FUZZ_CHECK(cs_link_init(&d.link, &lcfg, &d.hal) == CS_OK);
    const cs_mav_tx_cfg_t scfg = {255u, 190u, 0u, 0u, key};
    FUZZ_CHECK(cs_mav_tx_init(&d.station, &scfg) == CS_OK);
    d.station_ts_10us = 5000u;

    fuzz_in_t in;
    fuzz_in_init(&in, data, size);
    uint8_t raw[255];
    cs_canfd_frame_t frame;
    static const uint8_t fd_lengths[16] = {0u, 1u, 2u, 3u, 4u, 5u, 6u, 7u, 8u, 12u, 16u, 20u, 24u, 32u, 48u, 64u};
    while (!in.done) {
        const uint8_t op = fuzz_u8(&in);
        controlled_t before;
        snapshot(&d, &before);
        switch (op & 0x7u) {
        case 0u:
            radio_op(&d, raw, fuzz_bytes(&in, raw, fuzz_u8(&in)));
            check_unchanged(&d, &before);
            break;
        case 1u:
            memset(&frame, 0, sizeof(frame));
            frame.can_id = (uint32_t)fuzz_uint(&in, 4u);
            frame.len = fd_lengths[fuzz_u8(&in) & 0x0Fu];
            frame.flags = fuzz_u8(&in);
            (void)fuzz_bytes(&in, frame.data, frame.len);
            FUZZ_CHECK(cs_link_can_input(&d.link, &d.robot, &frame, d.sim.time_us) >= 0);
            check_unchanged(&d, &before);
            break;
        case 2u:
            trusted_op(&d, &in);
            break;
        case 3u:
            cs_mav_parser_reset(&d.link.radio_parser);
            radio_op(&d, d.last, d.last_len);
            check_unchanged(&d, &before);
            break;
        case 4u:
            tick_op(&d, &in);
            break;
        default:
            d.sim.time_us += 1000u * (uint64_t)fuzz_u8(&in);
            break;
        }
        check_robot(&d);
        FUZZ_CHECK(!cs_link_armed(&d.link) || d.link.session.open); /* armed only within a session */
    }
    return 0;
}
