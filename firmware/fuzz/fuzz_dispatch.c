/// libFuzzer harness: the full receive path of one robot (radio bytes and CAN frames -> cs_link -> cs_robot), with
/// whole lockstep steps (cs_app_step, the one every port runs) whose sensor readings also come from the input,
/// under ASan and UBSan.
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
///   4 tick:    one lockstep step on an in-memory port: sensor readings (encoders 2 x 4 bytes, gyro, compass, UWB x
///              and y as raw float bits, flags: bits 0..3 make the encoder, gyro, compass or UWB read fail, bit 4 is
///              the fix's uwb_valid) packed as the HIL's CS_HIL_SENSORS, then cs_app_step: it takes them, drains
///              what the operation byte queued, ticks and answers; time advances 10 ms. Operation byte bit 3: n
///              (1 byte) and n untrusted radio bytes for the step to drain; bit 4: one CAN frame (as operation 1)
///              for it to drain; bit 5: the HIL link hands the message over 7 bytes a read; bit 6: the message's
///              time is 1 ms before the last step's (its readings are refused, the step still runs); bit 7: a
///              CS_VELOCITY_BROADCAST signed with the link's key leads the step's radio bytes: a byte b (bit 0: sent
///              by robot id 1 + (b >> 3) % 32 instead of the station; bit 1: keep the mask as given, else robot 1's
///              bit is set; bits 2-3: 0, 50 or 100 ms or 1 s older than the robot's estimate of the station's clock),
///              the robot mask (4 bytes), n (1 byte) and n bytes of velocity_mmps (at most all 64 elements);
///   5..7 gap:  time advances by the next byte in milliseconds (the watchdog must act).
/// Invariants:
///   - a radio, CAN or replay operation changes nothing the station controls: the robot's command (and watchdog
///     stamp), parameters, obstacle list, the armed state and the session (its opening and clock estimate) stay
///     byte for byte the same;
///   - the robot is armed only within a session; a velocity command is taken only when it is at most CMD_MAX_AGE
///     older than the robot's estimate of the station's clock (the stale check);
///   - after every operation the robot's command is finite and within CMD_MAX_MPS, every parameter is within its
///     range, every stored obstacle passes cs_obstacle_check;
///   - what a step drains (untrusted radio bytes and CAN frames) changes nothing the station controls either (checked
///     in its tick_begin hook, between the drain and the tick), and it drains exactly to its totals;
///   - a step's broadcast from a robot id is dropped after its CRC (counted) and changes nothing; the station's is
///     dropped outside a session, counted not for us without robot 1's bit, ignored while disarmed, else taken when
///     fresh (stale otherwise, never when older than CMD_MAX_AGE), and then the robot's command is its own slot's
///     velocities in m/s (limited to CMD_MAX_MPS in their direction), stamped with the step's time, with the
///     broadcast's seq; nothing else the station controls changes;
///   - every step is answered: one CS_HIL_ACTUATORS for the step's time whose duties are those given to the motors,
///     finite and within [-1, 1] and zero when the robot is disarmed or in failsafe, whose transmit totals are what
///     the robot wrote, and the status the telemetry reports is finite.
#include <math.h>

#include "app.h"
#include "fuzz_common.h"

#define TICK_US CS_CONTROL_PERIOD_US
#define FUZZ_NONCE 0x0BADC0DEu
#define HIL_SPLIT_READ_BYTES 7u  ///< With tick bit 5: the HIL link hands over at most this many bytes a read.

/// The port side of the robot: the clock of the radio and CAN operations, and what the link wrote.
typedef struct {
    uint64_t time_us;
    uint8_t flags;  ///< Bit 0..3: encoder, gyro, compass, UWB read fails; bit 4: a UWB fix is there.
    uint32_t radio_bytes;
    uint32_t can_frames;
} sim_t;

static int sim_radio_write(void *user, const uint8_t *bytes, size_t length) {
    sim_t *s = user;
    (void)bytes; /* only the count matters: the answer's transmit total must match it */
    s->radio_bytes += (uint32_t)length;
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

/// What the station may change (snapshot and check_unchanged below).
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

/// One step's in-memory HIL link, radio and CAN (cs_app_port_t), as an in-process HIL would hand them over.
typedef struct {
    uint8_t hil[2u * CS_MAV_MAX_PACKET_LEN];  ///< The step's HIL link bytes (a stray byte, CS_HIL_SENSORS).
    size_t hil_length, hil_offset, hil_chunk;
    uint8_t radio[CS_MAV_MAX_PACKET_LEN + 255u];  ///< A signed broadcast (bit 7), then untrusted radio bytes.
    size_t radio_length, radio_offset;
    cs_canfd_frame_t frame;                   ///< An untrusted CAN frame for the step to drain.
    bool frame_queued;
    uint8_t answer[CS_MAV_MAX_PACKET_LEN];    ///< What hil_write got.
    size_t answer_length;
    uint32_t answers;
    controlled_t before;                      ///< Snapshot before the step; compared in tick_begin.
    bool broadcast;                           ///< Bit 7: the step's radio starts with a signed broadcast ...
    uint8_t broadcast_sender;                 ///< ... from this system id (the station's, or a robot's) ...
    uint64_t broadcast_age_us;                ///< ... this much older than the station's clock (as the robot knows it)
    mavlink_cs_velocity_broadcast_t sent;     ///< ... with these fields.
    cs_link_counters_t counters_before;       ///< The link's counters before the step.
    uint32_t ignored_sysid_before;            ///< Frames dropped for their system id before the step.
} step_io_t;

typedef struct {
    sim_t sim;
    cs_hal_t io;                  ///< The link's radio_write and can_write.
    cs_app_t app;                 ///< The robot and its link, stepped by cs_app_step.
    cs_hal_t hil_hal;             ///< The app's own HIL-fed HAL, wrapped by the failing reads below.
    cs_mav_tx_t station;
    cs_mav_tx_t hil;              ///< The HIL's end of the lockstep link.
    uint32_t radio_total;         ///< Radio bytes handed to steps so far (the lockstep total).
    uint32_t can_total;
    uint64_t station_ts_10us;     ///< Signing time of the station's (and the robots') next packet.
    uint16_t broadcast_seq;
    uint8_t key[CS_MAV_KEY_LEN];  ///< The link's key: the station and the robots sign with it.
    uint8_t last[CS_MAV_MAX_PACKET_LEN];
    size_t last_len;
    step_io_t step;
} dispatch_t;

/* The robot's sensor reads: the HIL-fed HAL's values, failing as the tick's flags ask (what a driver may return). */
static int failing_encoders_read(void *user, int32_t *left, int32_t *right) {
    dispatch_t *d = user;
    const int r = d->hil_hal.encoders_read(d->hil_hal.user, left, right);
    return (d->sim.flags & 0x01u) != 0u ? CS_ERR_STATE : r;
}

static int failing_gyro_read(void *user, float *rate) {
    dispatch_t *d = user;
    const int r = d->hil_hal.gyro_read(d->hil_hal.user, rate);
    return (d->sim.flags & 0x02u) != 0u ? CS_ERR_STATE : r;
}

static int failing_compass_read(void *user, float *heading) {
    dispatch_t *d = user;
    const int r = d->hil_hal.compass_read(d->hil_hal.user, heading);
    return (d->sim.flags & 0x04u) != 0u ? CS_ERR_STATE : r;
}

static int failing_uwb_read(void *user, float *x, float *y) {
    dispatch_t *d = user;
    const int r = d->hil_hal.uwb_read(d->hil_hal.user, x, y);
    return (d->sim.flags & 0x08u) != 0u ? CS_ERR_STATE : r;
}

static uint64_t passed_time_us(void *user) {
    dispatch_t *d = user;
    return d->hil_hal.time_us(d->hil_hal.user);
}

static void passed_motors_set(void *user, float left, float right) {
    dispatch_t *d = user;
    d->hil_hal.motors_set(d->hil_hal.user, left, right);
}

static void snapshot(const dispatch_t *d, controlled_t *c) {
    memset(c, 0, sizeof(*c));
    c->cmd_xdot_mps = d->app.robot.cmd_xdot_mps;
    c->cmd_ydot_mps = d->app.robot.cmd_ydot_mps;
    c->cmd_us = d->app.robot.cmd_us;
    c->have_cmd = d->app.robot.have_cmd;
    c->params = d->app.robot.params;
    memcpy(c->obstacles, d->app.robot.obstacles, sizeof(c->obstacles));
    c->obstacle_count = d->app.robot.obstacle_count;
    c->armed = cs_link_armed(&d->app.link);
    c->session = d->app.link.session;
}

static void check_unchanged(const dispatch_t *d, const controlled_t *before) {
    controlled_t now;
    snapshot(d, &now);
    FUZZ_CHECK(memcmp(&now, before, sizeof(now)) == 0);
}

static void check_robot(const dispatch_t *d) {
    const cs_robot_t *r = &d->app.robot;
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
    const int r = cs_link_radio_input(&d->app.link, &d->app.robot, bytes, n, d->sim.time_us);
    FUZZ_CHECK(r >= 0);
}

static void trusted_op(dispatch_t *d, fuzz_in_t *in) {
    static const uint32_t kinds[] = {MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, MAVLINK_MSG_ID_CS_OBSTACLE,
                                     MAVLINK_MSG_ID_PARAM_SET, MAVLINK_MSG_ID_COMMAND_LONG,
                                     MAVLINK_MSG_ID_PARAM_REQUEST_READ, MAVLINK_MSG_ID_COMMAND_LONG,
                                     MAVLINK_MSG_ID_CS_SESSION_OPEN};
    const size_t kind = fuzz_u8(in) % (sizeof kinds / sizeof kinds[0]);
    const uint8_t fix = fuzz_u8(in);
    union {
        mavlink_cs_velocity_broadcast_t velocity;
        mavlink_cs_obstacle_t obstacle;
        mavlink_param_set_t param_set;
        mavlink_command_long_t command;
        mavlink_param_request_read_t read;
        mavlink_cs_session_open_t session;
        uint8_t bytes[MAVLINK_MAX_PAYLOAD_LEN];
    } p;
    memset(&p, 0, sizeof(p));
    (void)fuzz_bytes(in, p.bytes, fuzz_u8(in)); /* fewer at the end of the input: the rest stays zero */
    /* Fix-ups steer the fuzzer to the branches that take effect (bit 0 set: leave the fields as they came). */
    if ((fix & 0x01u) == 0u) {
        switch (kind) {
        case 0u: {
            if ((fix & 0x02u) == 0u) {
                p.velocity.robot_mask |= 1u; /* robot 1's slot: the fuzzed robot's */
            }
            const uint64_t age_us = (fix & 0x80u) != 0u ? 1000000u : 10000u * ((fix >> 3) & 0xFu);
            const uint64_t now = cs_session_station_now_us(&d->app.link.session, d->sim.time_us);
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
    mavlink_cs_velocity_broadcast_t sent_velocity;
    memcpy(&sent_velocity, p.bytes, sizeof sent_velocity);
    const uint64_t station_now_us = cs_session_station_now_us(&d->app.link.session, d->sim.time_us);
    const uint32_t commands = d->app.link.counters.commands_accepted;
    d->station_ts_10us += 1000u;
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(kinds[kind]);
    FUZZ_CHECK(entry != NULL);
    const int n = cs_mav_tx_pack(&d->station, kinds[kind], p.bytes, entry->max_msg_len, d->station_ts_10us, d->last,
                                 sizeof(d->last));
    FUZZ_CHECK(n > 0);
    d->last_len = (size_t)n;
    cs_mav_parser_reset(&d->app.link.radio_parser); /* the station's packet follows a gap: it must get through */
    const uint32_t accepted = d->app.link.rx.counters.accepted;
    radio_op(d, d->last, d->last_len);
    FUZZ_CHECK(d->app.link.rx.counters.accepted == accepted + 1u);
    if (d->app.link.counters.commands_accepted != commands) { /* the stale check held */
        const uint64_t max_age_us = (uint64_t)(cs_param(&d->app.robot.params, CS_PARAM_CMD_MAX_AGE) * 1e6f);
        FUZZ_CHECK(kinds[kind] == MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST && d->app.link.session.open);
        FUZZ_CHECK(sent_velocity.station_time_us + max_age_us >= station_now_us);
        FUZZ_CHECK((sent_velocity.robot_mask & 1u) != 0u); /* a robot takes only its own slot */
    }
}

static float raw_float(fuzz_in_t *in) {
    const uint32_t bits = (uint32_t)fuzz_uint(in, 4u);
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

/* ---------- the step's in-memory port (cs_app_port_t) ---------- */

static size_t copy_out(const uint8_t *from, size_t length, size_t *offset, uint8_t *buffer, size_t capacity) {
    const size_t n = length - *offset < capacity ? length - *offset : capacity;
    memcpy(buffer, from + *offset, n);
    *offset += n;
    return n;
}

static int step_hil_read(void *user, uint8_t *buffer, size_t capacity) {
    step_io_t *io = &((dispatch_t *)user)->step;
    FUZZ_CHECK(capacity > 0u);
    return (int)copy_out(io->hil, io->hil_length, &io->hil_offset, buffer,
                         capacity < io->hil_chunk ? capacity : io->hil_chunk);
}

static int step_hil_write(void *user, const uint8_t *bytes, size_t length) {
    step_io_t *io = &((dispatch_t *)user)->step;
    FUZZ_CHECK(length <= sizeof io->answer);
    memcpy(io->answer, bytes, length);
    io->answer_length = length;
    io->answers++;
    return (int)length;
}

static int step_radio_read(void *user, uint8_t *buffer, size_t capacity) {
    step_io_t *io = &((dispatch_t *)user)->step;
    FUZZ_CHECK(capacity > 0u && capacity <= io->radio_length - io->radio_offset); /* never beyond the total */
    return (int)copy_out(io->radio, io->radio_length, &io->radio_offset, buffer, capacity);
}

static int step_can_read(void *user, cs_canfd_frame_t *frame) {
    step_io_t *io = &((dispatch_t *)user)->step;
    FUZZ_CHECK(io->frame_queued); /* asked only while the step's CAN total is not reached */
    *frame = io->frame;
    io->frame_queued = false;
    return 1;
}

/* The step's broadcast from the station, between the drain and the tick: counted as the robot's state and the mask
   say, and when taken, the robot's command is its slot's (limited in its direction) and nothing else changed. */
static void check_station_broadcast(const dispatch_t *d) {
    const step_io_t *io = &d->step;
    const cs_link_counters_t *was = &io->counters_before;
    const cs_link_counters_t *now = &d->app.link.counters;
    controlled_t expected = io->before;
    /* Exact counts: the step's untrusted bytes cannot carry a packet signed with the link's key. */
    if (!io->before.session.open) {
        FUZZ_CHECK(now->no_session == was->no_session + 1u);
    } else if ((io->sent.robot_mask & 1u) == 0u) {
        FUZZ_CHECK(now->not_for_us == was->not_for_us + 1u);
    } else if (!io->before.armed) {
        FUZZ_CHECK(now->commands_disarmed == was->commands_disarmed + 1u);
    } else if (now->commands_accepted == was->commands_accepted) {
        FUZZ_CHECK(io->broadcast_age_us > 0u && now->stale_commands == was->stale_commands + 1u);
    } else {
        FUZZ_CHECK(now->commands_accepted == was->commands_accepted + 1u && d->app.link.cmd_seq == io->sent.seq);
        const uint64_t max_age_us = (uint64_t)(cs_param(&d->app.robot.params, CS_PARAM_CMD_MAX_AGE) * 1e6f);
        FUZZ_CHECK(io->sent.station_time_us + max_age_us >=
                   cs_session_station_now_us(&io->before.session, d->app.hh.time_us)); /* the stale check held */
        const cs_robot_t *r = &d->app.robot;
        const float x = (float)io->sent.velocity_mmps[0] * CS_VELOCITY_UNIT_MPS; /* robot 1's slot */
        const float y = (float)io->sent.velocity_mmps[1] * CS_VELOCITY_UNIT_MPS;
        const float limit = cs_param(&r->params, CS_PARAM_CMD_MAX_MPS);
        if (sqrtf(x * x + y * y) <= 0.9999f * limit) { /* clearly within the limit: taken as sent */
            FUZZ_CHECK(r->cmd_xdot_mps == x && r->cmd_ydot_mps == y);
        } else { /* at or beyond it: the same direction, parallel and not reversed (check_robot checks the speed) */
            FUZZ_CHECK(fabsf(r->cmd_xdot_mps * y - r->cmd_ydot_mps * x) <= 1e-3f * sqrtf(x * x + y * y) * limit);
            FUZZ_CHECK(r->cmd_xdot_mps * x + r->cmd_ydot_mps * y >= 0.0f);
        }
        FUZZ_CHECK(r->cmd_us == d->app.hh.time_us && r->have_cmd);
        expected.cmd_xdot_mps = r->cmd_xdot_mps;
        expected.cmd_ydot_mps = r->cmd_ydot_mps;
        expected.cmd_us = r->cmd_us;
        expected.have_cmd = true;
        expected.session = d->app.link.session; /* the clock estimate follows a command taken */
    }
    if (io->broadcast_age_us == 0u && (io->sent.robot_mask & 1u) != 0u && io->before.armed) { /* in a session */
        FUZZ_CHECK(now->commands_accepted == was->commands_accepted + 1u); /* fresh, ours, armed: taken */
    }
    check_unchanged(d, &expected);
}

/* Between the drain and the tick: the untrusted bytes and frames the step took changed nothing of the station's; a
   broadcast from a robot id was dropped, the station's took effect as it says. */
static void step_tick_begin(void *user) {
    dispatch_t *d = user;
    const step_io_t *io = &d->step;
    if (io->broadcast && io->broadcast_sender == CS_SYSTEM_ID_STATION) {
        check_station_broadcast(d);
        return;
    }
    if (io->broadcast) { /* robots do not listen to robots: dropped after the CRC, however well signed */
        FUZZ_CHECK(d->app.link.rx.counters.ignored_sysid >= io->ignored_sysid_before + 1u);
    }
    check_unchanged(d, &io->before);
}

/* Bit 7 of a tick: a signed CS_VELOCITY_BROADCAST as the first radio bytes of the step (after a gap, so that the
   robot's parser starts on it), from the station or from a robot id. */
static void queue_broadcast(dispatch_t *d, fuzz_in_t *in) {
    step_io_t *io = &d->step;
    const uint8_t b = fuzz_u8(in);
    io->broadcast = true;
    io->broadcast_sender = (b & 0x01u) != 0u ? (uint8_t)(1u + (b >> 3) % CS_LINK_MAX_ROBOT_ID)
                                             : (uint8_t)CS_SYSTEM_ID_STATION;
    static const uint64_t ages_us[4] = {0u, 50000u, 100000u, 1000000u};
    io->broadcast_age_us = ages_us[(b >> 2) & 0x3u];
    memset(&io->sent, 0, sizeof io->sent);
    io->sent.robot_mask = (uint32_t)fuzz_uint(in, 4u);
    if ((b & 0x02u) == 0u) {
        io->sent.robot_mask |= 1u; /* robot 1's slot: the fuzzed robot's */
    }
    const size_t n = fuzz_u8(in);
    const size_t room = sizeof io->sent.velocity_mmps;
    /* fewer at the end of the input: the rest stays zero (and trims from the wire) */
    (void)fuzz_bytes(in, (uint8_t *)io->sent.velocity_mmps, n < room ? n : room);
    const uint64_t now = cs_session_station_now_us(&d->app.link.session, d->sim.time_us);
    io->sent.station_time_us = now > io->broadcast_age_us ? now - io->broadcast_age_us : 0u;
    io->sent.seq = ++d->broadcast_seq;
    cs_mav_tx_t tx = d->station;
    if (io->broadcast_sender != CS_SYSTEM_ID_STATION) {
        const cs_mav_tx_cfg_t cfg = {io->broadcast_sender, CS_LINK_COMPONENT_ID, 0u, 0u, d->key};
        FUZZ_CHECK(cs_mav_tx_init(&tx, &cfg) == CS_OK);
    }
    d->station_ts_10us += 1000u;
    const int n_packed = cs_mav_tx_pack(&tx, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &io->sent, sizeof io->sent,
                                        d->station_ts_10us, io->radio, CS_MAV_MAX_PACKET_LEN);
    FUZZ_CHECK(n_packed > 0);
    if (io->broadcast_sender == CS_SYSTEM_ID_STATION) {
        d->station = tx; /* its sequence number moves on */
    }
    io->radio_length = (size_t)n_packed;
    cs_mav_parser_reset(&d->app.link.radio_parser);
}

static void read_frame(fuzz_in_t *in, cs_canfd_frame_t *frame) {
    static const uint8_t fd_lengths[16] = {0u, 1u, 2u, 3u, 4u, 5u, 6u, 7u, 8u, 12u, 16u, 20u, 24u, 32u, 48u, 64u};
    memset(frame, 0, sizeof(*frame));
    frame->can_id = (uint32_t)fuzz_uint(in, 4u);
    frame->len = fd_lengths[fuzz_u8(in) & 0x0Fu];
    frame->flags = fuzz_u8(in);
    (void)fuzz_bytes(in, frame->data, frame->len); /* short at the end of the input: the rest stays zero */
}

/* Checks the step's answer: one CS_HIL_ACTUATORS for the step's time, with the duties given to the motors (finite,
   within [-1, 1], zero when disarmed or in failsafe) and the link's transmit totals. */
static void check_answer(const dispatch_t *d) {
    cs_mav_rx_t rx;
    cs_mav_parser_t parser;
    const cs_mav_rx_cfg_t cfg = {NULL, NULL, 0u, 0u, 0u, 0u};
    FUZZ_CHECK(cs_mav_rx_init(&rx, &cfg) == CS_OK);
    cs_mav_parser_reset(&parser);
    mavlink_message_t msg;
    size_t used = 0u;
    FUZZ_CHECK(cs_mav_rx_bytes(&rx, &parser, d->step.answer, d->step.answer_length, &used, &msg) == 1);
    FUZZ_CHECK(used == d->step.answer_length && msg.msgid == MAVLINK_MSG_ID_CS_HIL_ACTUATORS);
    mavlink_cs_hil_actuators_t a;
    mavlink_msg_cs_hil_actuators_decode(&msg, &a);
    const cs_app_t *app = &d->app;
    FUZZ_CHECK(a.sim_time_us == app->lockstep.time_us && a.sim_time_us == app->hh.time_us);
    FUZZ_CHECK(a.left_duty == app->hh.left_duty && a.right_duty == app->hh.right_duty);
    FUZZ_CHECK(cs_is_finite_f(a.left_duty) && cs_is_finite_f(a.right_duty));
    FUZZ_CHECK(fabsf(a.left_duty) <= 1.0f && fabsf(a.right_duty) <= 1.0f);
    if (!cs_link_armed(&app->link) || (app->robot.status.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u) {
        FUZZ_CHECK(a.left_duty == 0.0f && a.right_duty == 0.0f);
    }
    FUZZ_CHECK(a.radio_tx_bytes_total == d->sim.radio_bytes && a.can_tx_frames_total == d->sim.can_frames);
}

static void tick_op(dispatch_t *d, fuzz_in_t *in, uint8_t op) {
    mavlink_cs_hil_sensors_t m;
    memset(&m, 0, sizeof m);
    m.encoder_left_counts = (int32_t)(uint32_t)fuzz_uint(in, 4u);
    m.encoder_right_counts = (int32_t)(uint32_t)fuzz_uint(in, 4u);
    m.gyro_z_radps = raw_float(in);
    m.compass_heading_rad = raw_float(in);
    m.uwb_x_m = raw_float(in);
    m.uwb_y_m = raw_float(in);
    d->sim.flags = fuzz_u8(in);
    m.uwb_valid = (d->sim.flags & 0x10u) != 0u ? 1u : 0u;
    const bool backwards = (op & 0x40u) != 0u && d->app.hh.time_us >= 1000u;
    m.sim_time_us = backwards ? d->app.hh.time_us - 1000u : d->sim.time_us;
    step_io_t *io = &d->step;
    io->radio_length = 0u;
    io->radio_offset = 0u;
    io->broadcast = false;
    io->counters_before = d->app.link.counters;
    io->ignored_sysid_before = d->app.link.rx.counters.ignored_sysid;
    if ((op & 0x80u) != 0u) {
        queue_broadcast(d, in);
    }
    if ((op & 0x08u) != 0u) {
        io->radio_length += fuzz_bytes(in, io->radio + io->radio_length, fuzz_u8(in));
    }
    io->frame_queued = (op & 0x10u) != 0u;
    if (io->frame_queued) {
        read_frame(in, &io->frame);
    }
    d->radio_total += (uint32_t)io->radio_length;
    d->can_total += io->frame_queued ? 1u : 0u;
    m.radio_rx_bytes_total = d->radio_total;
    m.can_rx_frames_total = d->can_total;
    const int n = cs_mav_tx_pack(&d->hil, MAVLINK_MSG_ID_CS_HIL_SENSORS, &m, sizeof m, 0u, io->hil, sizeof io->hil);
    FUZZ_CHECK(n > 0);
    io->hil_length = (size_t)n;
    io->hil_offset = 0u;
    io->hil_chunk = (op & 0x20u) != 0u ? HIL_SPLIT_READ_BYTES : sizeof io->hil;
    snapshot(d, &io->before);
    const uint32_t motor_sets = d->app.hh.motor_sets;
    const uint32_t answers = io->answers;
    const cs_app_port_t port = {.user = d, .hil_read = step_hil_read, .hil_write = step_hil_write,
                                .radio_read = step_radio_read, .can_read = step_can_read,
                                .tick_begin = step_tick_begin, .tick_end = NULL};
    FUZZ_CHECK(cs_app_step(&d->app, &port) == 1);
    FUZZ_CHECK(io->answers == answers + 1u && io->hil_offset == io->hil_length);
    FUZZ_CHECK(io->radio_offset == io->radio_length && !io->frame_queued);
    FUZZ_CHECK(d->app.lockstep.radio_rx_bytes == d->radio_total && d->app.lockstep.can_rx_frames == d->can_total);
    FUZZ_CHECK(d->app.hh.motor_sets == motor_sets + 1u); /* the control rate is the step's */
    check_answer(d);
    cs_robot_status_t st;
    cs_robot_status(&d->app.robot, &st);
    const float reported[] = {st.x_m, st.y_m, st.heading_rad, st.v_mps, st.omega_radps, st.v_ref_mps,
                              st.omega_ref_radps, st.cmd_xdot_mps, st.cmd_ydot_mps, st.avoid_vx_mps, st.avoid_vy_mps};
    for (size_t i = 0; i < sizeof reported / sizeof reported[0]; i++) {
        if (!cs_is_finite_f(reported[i])) {
            fprintf(stderr, "status field %zu (x, y, heading, v, omega, v_ref, omega_ref, cmd x, y, avoid x, y) "
                            "is %g\n", i, (double)reported[i]);
        }
        FUZZ_CHECK(cs_is_finite_f(reported[i]));
    }
    d->sim.time_us += TICK_US;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    static dispatch_t d; /* large (two frame buffers per parser): kept off the stack, reset on every input */
    memset(&d, 0, sizeof(d));
    d.sim.time_us = 1000000u;
    d.io = (cs_hal_t){.user = &d.sim, .radio_write = sim_radio_write, .can_write = sim_can_write};
    uint8_t *key = d.key; /* the station signs with it, and so do the robots of a step's broadcast */
    link_key(key);
    cs_app_config_t cfg;
    cs_app_config_default(&cfg);
    cfg.link = (cs_link_config_t){.system_id = 1u, .key = key, .link_id = 0u, .timestamp_base_10us = 0u,
                                  .boot_nonce = FUZZ_NONCE, .use_radio = true, .use_can = true};
    FUZZ_CHECK(cs_app_init(&d.app, &cfg, &d.io) == CS_OK);
    /* The robot reads its sensors through the app's HIL-fed HAL, with the reads failing as a tick's flags ask. */
    d.hil_hal = d.app.robot_hal;
    d.app.robot_hal = (cs_hal_t){.user = &d, .time_us = passed_time_us, .motors_set = passed_motors_set,
                                 .encoders_read = failing_encoders_read, .gyro_read = failing_gyro_read,
                                 .compass_read = failing_compass_read, .uwb_read = failing_uwb_read};
    cs_app_set_time(&d.app, d.sim.time_us);
    const cs_mav_tx_cfg_t scfg = {CS_SYSTEM_ID_STATION, MAV_COMP_ID_MISSIONPLANNER, 0u, 0u, key};
    FUZZ_CHECK(cs_mav_tx_init(&d.station, &scfg) == CS_OK);
    const cs_mav_tx_cfg_t hcfg = {CS_SYSTEM_ID_POSITIONING, CS_COMPONENT_ID_POSITIONING, 0u, 0u, NULL};
    FUZZ_CHECK(cs_mav_tx_init(&d.hil, &hcfg) == CS_OK);
    d.station_ts_10us = 5000u;

    fuzz_in_t in;
    fuzz_in_init(&in, data, size);
    uint8_t raw[255];
    cs_canfd_frame_t frame;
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
            read_frame(&in, &frame);
            FUZZ_CHECK(cs_link_can_input(&d.app.link, &d.app.robot, &frame, d.sim.time_us) >= 0);
            check_unchanged(&d, &before);
            break;
        case 2u:
            trusted_op(&d, &in);
            break;
        case 3u:
            cs_mav_parser_reset(&d.app.link.radio_parser);
            radio_op(&d, d.last, d.last_len);
            check_unchanged(&d, &before);
            break;
        case 4u:
            tick_op(&d, &in, op);
            break;
        default:
            d.sim.time_us += 1000u * (uint64_t)fuzz_u8(&in);
            break;
        }
        check_robot(&d);
        FUZZ_CHECK(!cs_link_armed(&d.app.link) || d.app.link.session.open); /* armed only within a session */
    }
    return 0;
}
