/// clusterspace firmware: the robot's MAVLink link (see link.h).
#include "link.h"

#include <string.h>

#define LINK_FORCE_MAGIC 21196.0f  /* MAVLink's "force" value of MAV_CMD_COMPONENT_ARM_DISARM param2 */

/* Table widths: a bit per parameter, a bit per obstacle entry, a mask bit and two elements per robot id, a parser
   per CAN source; the robot ids (ignored on receipt) below the other senders' ids. */
CS_STATIC_ASSERT(CS_MEMBER_BITS(cs_link_t, params_pending) >= CS_PARAM_COUNT, "params_pending: a bit per parameter");
CS_STATIC_ASSERT(CS_MEMBER_BITS(cs_link_t, obstacles_have) >= CS_AVOIDANCE_MAX_OBSTACLES,
                 "obstacles_have: a bit per obstacle entry");
CS_STATIC_ASSERT(CS_MEMBER_BITS(mavlink_cs_velocity_broadcast_t, robot_mask) >= CS_LINK_MAX_ROBOT_ID,
                 "CS_VELOCITY_BROADCAST has a mask bit for every robot id");
CS_STATIC_ASSERT(sizeof(((mavlink_cs_velocity_broadcast_t *)0)->velocity_mmps) / sizeof(int16_t) >=
                     2u * CS_LINK_MAX_ROBOT_ID,
                 "CS_VELOCITY_BROADCAST has two elements for every robot id");
CS_STATIC_ASSERT(CS_LINK_MAX_ROBOT_ID < (unsigned)CS_SYSTEM_ID_POSITIONING &&
                     CS_LINK_MAX_ROBOT_ID < (unsigned)CS_SYSTEM_ID_STATION,
                 "the robot ids a robot ignores leave the positioning system and the station heard");
CS_STATIC_ASSERT(CS_LINK_CAN_PARSERS <= CS_CANFD_MAX_SOURCES, "a parser per CAN source entry at most");

static const uint32_t g_unsigned_ids[] = {MAVLINK_MSG_ID_HEARTBEAT};

int cs_link_init(cs_link_t *link, const cs_link_config_t *cfg, const cs_hal_t *io) {
    if (link == NULL || cfg == NULL || io == NULL || cfg->system_id < 1u || cfg->system_id > CS_LINK_MAX_ROBOT_ID ||
        cfg->boot_nonce == 0u || (!cfg->use_radio && !cfg->use_can) || (cfg->use_radio && io->radio_write == NULL) ||
        (cfg->use_can && io->can_write == NULL)) {
        return CS_ERR_ARGUMENT;
    }
    memset(link, 0, sizeof(*link));
    link->cfg = *cfg;
    link->cfg.key = NULL; /* copied into rx and tx below; the caller's buffer need not outlive the link */
    link->io = io;
    cs_mav_rx_cfg_t rx_cfg = {
        .key = cfg->key,
        .unsigned_msgids = g_unsigned_ids,
        .unsigned_count = sizeof g_unsigned_ids / sizeof g_unsigned_ids[0],
        .new_stream_window_10us = 0u,
        .ignore_sysid_first = 1u, /* robots do not listen to robots (link.h) */
        .ignore_sysid_last = (uint8_t)CS_LINK_MAX_ROBOT_ID,
    };
    cs_mav_tx_cfg_t tx_cfg = {
        .system_id = cfg->system_id,
        .component_id = CS_LINK_COMPONENT_ID,
        .link_id = cfg->link_id,
        .first_seq = 0u,
        .key = cfg->key,
    };
    /* The arguments were checked above (a pointer to link, an id in range, a nonce not 0): these cannot fail. */
    (void)cs_mav_rx_init(&link->rx, &rx_cfg);
    (void)cs_mav_tx_init(&link->tx, &tx_cfg); /* cannot fail: see above */
    cs_mav_parser_reset(&link->radio_parser);
    for (size_t i = 0; i < CS_LINK_CAN_PARSERS; i++) {
        cs_mav_parser_reset(&link->can_parsers[i]);
    }
    (void)cs_canfd_rx_init(&link->can_rx);                       /* cannot fail: see above */
    (void)cs_canfd_rx_limit(&link->can_rx, CS_LINK_CAN_PARSERS); /* one MAVLink parser per source entry */
    (void)cs_canfd_tx_init(&link->can_tx, cfg->system_id);       /* cannot fail: see above */
    (void)cs_session_init(&link->session, cfg->boot_nonce);      /* cannot fail: see above */
    link->status_due = true; /* the station learns the boot nonce from the first tick on */
    return CS_OK;
}

static bool for_us(const cs_link_t *link, uint8_t target_system) {
    return target_system == 0u || target_system == link->cfg.system_id;
}

/* ---------- sending ---------- */

static uint64_t sign_time_10us(const cs_link_t *link, uint64_t now_us) {
    uint64_t ts = link->cfg.timestamp_base_10us + now_us / 10u;
    if (link->rx.newest_timestamp_10us >= ts) {
        ts = link->rx.newest_timestamp_10us + 1u;
    }
    return ts > CS_MAV_TIMESTAMP_MAX ? CS_MAV_TIMESTAMP_MAX : ts;
}

/* The priority class protocol/constants.toml [can_priority] gives each message (cs_constants.h), BULK for others. */
static uint8_t can_priority(uint32_t msgid) {
#define LINK_PRIORITY_CASE(message, priority_class) \
    case MAVLINK_MSG_ID_##message:                  \
        return (uint8_t)CS_CANFD_PRIO_##priority_class;
    switch (msgid) {
        CS_CAN_PRIORITY_TABLE(LINK_PRIORITY_CASE)
    default:
        return (uint8_t)CS_CANFD_PRIO_BULK;
    }
#undef LINK_PRIORITY_CASE
}

/* Packs and sends one message on every enabled transport. Returns 1 when at least one transport took it. */
static int send_msg(cs_link_t *link, uint32_t msgid, const void *payload, size_t payload_len, uint64_t now_us) {
    uint8_t packet[CS_MAV_MAX_PACKET_LEN];
    int length = cs_mav_tx_pack(&link->tx, msgid, payload, payload_len, sign_time_10us(link, now_us), packet,
                                sizeof packet);
    if (length <= 0) {
        link->counters.tx_dropped++;
        return 0;
    }
    int sent = 0;
    const cs_hal_t *io = link->io;
    if (link->cfg.use_radio) {
        int took = io->radio_write(io->user, packet, (size_t)length);
        if (took > 0) {
            link->counters.radio_tx_bytes += (uint32_t)took;
        }
        if (took == length) {
            sent = 1;
        } else {
            link->counters.tx_dropped++;
        }
    }
    if (link->cfg.use_can) {
        cs_canfd_frame_t frames[CS_CANFD_FRAMES_PER_PACKET];
        int count = cs_canfd_tx_segment(&link->can_tx, can_priority(msgid), packet, (size_t)length, frames,
                                        CS_CANFD_FRAMES_PER_PACKET);
        bool all = count > 0;
        for (int i = 0; i < count && all; i++) {
            if (io->can_write(io->user, &frames[i]) == 1) {
                link->counters.can_tx_frames++;
            } else {
                all = false;
            }
        }
        if (all) {
            sent = 1;
        } else {
            link->counters.tx_dropped++;
        }
    }
    link->counters.tx_packets += (uint32_t)sent;
    return sent;
}

static void queue_ack(cs_link_t *link, uint16_t command, uint8_t result, const mavlink_message_t *from) {
    if (link->ack_count >= CS_LINK_ACK_QUEUE) {
        link->counters.tx_dropped++;
        return;
    }
    mavlink_command_ack_t ack;
    memset(&ack, 0, sizeof ack);
    ack.command = command;
    ack.result = result;
    ack.target_system = from->sysid;
    ack.target_component = from->compid;
    link->acks[link->ack_count++] = ack;
}

static int send_param(cs_link_t *link, const cs_robot_t *robot, size_t index, uint64_t now_us) {
    const cs_param_def_t *def = cs_params_def(index);
    float value = 0.0f;
    if (def == NULL || cs_params_get(cs_robot_params(robot), index, &value) != CS_OK) {
        return 0;
    }
    mavlink_param_value_t pv;
    memset(&pv, 0, sizeof pv);
    size_t n = strlen(def->name);
    memcpy(pv.param_id, def->name, n < CS_PARAM_NAME_MAX ? n : CS_PARAM_NAME_MAX);
    pv.param_value = value;
    pv.param_type = MAV_PARAM_TYPE_REAL32;
    pv.param_count = (uint16_t)CS_PARAM_COUNT;
    pv.param_index = (uint16_t)index;
    return send_msg(link, MAVLINK_MSG_ID_PARAM_VALUE, &pv, sizeof pv, now_us);
}

uint16_t cs_link_status_bits(const cs_link_t *link, uint32_t robot_flags) {
    uint16_t bits = 0u;
    bits |= (robot_flags & CS_ROBOT_FLAG_FAILSAFE) != 0u ? (uint16_t)CS_ROBOT_STATUS_FAILSAFE : 0u;
    bits |= (robot_flags & CS_ROBOT_FLAG_AVOID_ACTIVE) != 0u ? (uint16_t)CS_ROBOT_STATUS_AVOIDANCE_ACTIVE : 0u;
    bits |= (robot_flags & CS_ROBOT_FLAG_INSIDE_R) != 0u ? (uint16_t)CS_ROBOT_STATUS_INSIDE_COLLISION_RADIUS : 0u;
    bits |= (robot_flags & CS_ROBOT_FLAG_EST_DEGRADED) != 0u ? (uint16_t)CS_ROBOT_STATUS_ESTIMATOR_DEGRADED : 0u;
    bits |= (robot_flags & CS_ROBOT_FLAG_SENSOR_FAULT) != 0u ? (uint16_t)CS_ROBOT_STATUS_SENSOR_FAULT : 0u;
    bits |= (link != NULL && link->armed) ? (uint16_t)CS_ROBOT_STATUS_ARMED : 0u;
    return bits;
}

/* Heading in CS_ROBOT_STATE's centidegrees, rounded; a heading that is not finite is sent as INT16_MIN (outside
   (-18000, 18000]), which the station refuses as it refuses a non-finite position. */
static int16_t heading_counts(float heading_rad) {
    if (!cs_is_finite_f(heading_rad)) {
        return INT16_MIN;
    }
    const float counts = cs_clamp_f(heading_rad / CS_HEADING_UNIT_RAD, -18000.0f, 18000.0f);
    return (int16_t)(counts >= 0.0f ? counts + 0.5f : counts - 0.5f);
}

static int send_state(cs_link_t *link, const cs_robot_t *robot, uint64_t now_us) {
    cs_robot_status_t st;
    cs_robot_status(robot, &st);
    mavlink_cs_robot_state_t m;
    memset(&m, 0, sizeof m);
    m.x_m = st.x_m;
    m.y_m = st.y_m;
    m.heading_cdeg = heading_counts(st.heading_rad);
    m.status = cs_link_status_bits(link, st.flags);
    m.cmd_seq = link->cmd_seq;
    return send_msg(link, MAVLINK_MSG_ID_CS_ROBOT_STATE, &m, sizeof m, now_us);
}

void cs_link_status_message(const cs_link_t *link, const cs_robot_t *robot, uint64_t now_us,
                            mavlink_cs_link_status_t *st) {
    if (link == NULL || robot == NULL || st == NULL) {
        return;
    }
    const cs_mav_rx_counters_t *rx = &link->rx.counters;
    memset(st, 0, sizeof(*st));
    st->time_us = now_us;
    st->session_time_us = link->session.open ? link->session.opened_station_us : 0u;
    st->boot_nonce = link->session.boot_nonce;
    st->rx_crc_errors = rx->crc_errors;
    st->rx_unsigned = rx->unsigned_rejected;
    st->rx_bad_signature = rx->bad_signature;
    st->rx_replayed = rx->replayed;
    st->rx_stale = link->counters.stale_commands;
    st->rx_old_session = rx->too_old + link->counters.no_session;
    st->rx_unknown_msgid = rx->unknown_msgid;
    st->rx_bad_flags = rx->bad_flags;
    st->rx_bad_length = rx->bad_length;
    st->rx_can_gaps = link->can_rx.counters.lost;
    st->rx_streams_full = rx->streams_full;
    cs_robot_status_t rs;
    cs_robot_status(robot, &rs);
    st->fixes_rejected = rs.uwb_rejected;
    st->cpu_load = link->cpu_load_dpct;
}

static int send_link_status(cs_link_t *link, const cs_robot_t *robot, uint64_t now_us) {
    mavlink_cs_link_status_t st;
    cs_link_status_message(link, robot, now_us, &st);
    link->status_due = false;
    return send_msg(link, MAVLINK_MSG_ID_CS_LINK_STATUS, &st, sizeof st, now_us);
}

static int send_heartbeat(cs_link_t *link, const cs_robot_t *robot, uint64_t now_us) {
    cs_robot_status_t st;
    cs_robot_status(robot, &st);
    mavlink_heartbeat_t hb;
    memset(&hb, 0, sizeof hb);
    hb.type = MAV_TYPE_GROUND_ROVER;
    hb.autopilot = MAV_AUTOPILOT_GENERIC;
    hb.base_mode = link->armed ? (uint8_t)MAV_MODE_FLAG_SAFETY_ARMED : 0u;
    hb.custom_mode = cs_link_status_bits(link, st.flags);
    if ((st.flags & CS_ROBOT_FLAG_SENSOR_FAULT) != 0u) {
        hb.system_status = MAV_STATE_CRITICAL;
    } else {
        hb.system_status = link->armed ? (uint8_t)MAV_STATE_ACTIVE : (uint8_t)MAV_STATE_STANDBY;
    }
    hb.mavlink_version = 3u;
    return send_msg(link, MAVLINK_MSG_ID_HEARTBEAT, &hb, sizeof hb, now_us);
}

int cs_link_service(cs_link_t *link, const cs_robot_t *robot, uint64_t now_us, uint32_t due_mask) {
    if (link == NULL || robot == NULL) {
        return CS_ERR_ARGUMENT;
    }
    int sent = 0;
    for (size_t i = 0; i < link->ack_count; i++) {
        sent += send_msg(link, MAVLINK_MSG_ID_COMMAND_ACK, &link->acks[i], sizeof link->acks[i], now_us);
    }
    link->ack_count = 0;
    size_t params = 0;
    /* Nothing pending (nearly every tick): the loop would only test CS_PARAM_COUNT clear bits. */
    for (size_t i = 0; link->params_pending != 0u && i < CS_PARAM_COUNT && params < CS_LINK_PARAMS_PER_SERVICE; i++) {
        if ((link->params_pending & (1u << i)) != 0u) {
            link->params_pending &= ~(1u << i);
            sent += send_param(link, robot, i, now_us);
            params++;
        }
    }
    if ((due_mask & CS_LINK_DUE_TELEMETRY) != 0u) {
        sent += send_state(link, robot, now_us);
    }
    if ((due_mask & CS_LINK_DUE_HEARTBEAT) != 0u) {
        sent += send_heartbeat(link, robot, now_us);
        /* CS_LINK_STATUS with every LSTAT_PERIOD-th heartbeat: diagnostics may go slower than the heartbeat on a
           crowded radio (the link budget); a changed session or boot goes out at once (status_due). */
        const float period = cs_param(cs_robot_params(robot), CS_PARAM_LSTAT_PERIOD) + 0.5f;
        link->heartbeats_since_status++;
        if (link->heartbeats_since_status >= (uint32_t)period) {
            link->status_due = true;
        }
    }
    if (link->status_due) {
        sent += send_link_status(link, robot, now_us);
        link->heartbeats_since_status = 0u;
    }
    return sent;
}

/* ---------- receiving ---------- */

static void on_velocity(cs_link_t *link, cs_robot_t *robot, const mavlink_message_t *msg, uint64_t now_us) {
    mavlink_cs_velocity_broadcast_t cmd;
    mavlink_msg_cs_velocity_broadcast_decode(msg, &cmd);
    const size_t slot = (size_t)link->cfg.system_id - 1u; /* robot k: bit k-1, elements 2(k-1) and 2(k-1)+1 */
    if ((cmd.robot_mask & (UINT32_C(1) << slot)) == 0u) {
        link->counters.not_for_us++;
    } else if (!link->armed) {
        link->counters.commands_disarmed++;
    } else {
        const float xdot_mps = (float)cmd.velocity_mmps[2u * slot] * CS_VELOCITY_UNIT_MPS;
        const float ydot_mps = (float)cmd.velocity_mmps[2u * slot + 1u] * CS_VELOCITY_UNIT_MPS;
        const float max_age_s = cs_param(cs_robot_params(robot), CS_PARAM_CMD_MAX_AGE);
        const int fresh = cs_session_take_command(&link->session, cmd.station_time_us, now_us,
                                                  (uint64_t)(max_age_s * 1e6f));
        if (fresh == CS_ERR_REJECTED) {
            link->counters.stale_commands++;
        } else if (fresh != CS_OK || cs_robot_set_command(robot, xdot_mps, ydot_mps, now_us) != CS_OK) {
            link->counters.commands_invalid++;
        } else {
            link->cmd_seq = cmd.seq;
            link->counters.commands_accepted++;
        }
    }
}

static void on_obstacle(cs_link_t *link, cs_robot_t *robot, const mavlink_message_t *msg, uint64_t now_us) {
    mavlink_cs_obstacle_t ob;
    mavlink_msg_cs_obstacle_decode(msg, &ob);
    if (ob.count > CS_AVOIDANCE_MAX_OBSTACLES || (ob.count > 0u && ob.index >= ob.count)) {
        link->counters.commands_invalid++;
        return;
    }
    if (link->obstacles_applied && ob.station_time_us <= link->obstacles_applied_us) {
        link->counters.ignored++; /* a repeat of a list already applied, or an older one */
        return;
    }
    if (ob.station_time_us != link->obstacles_time_us || ob.count != link->obstacles_count) {
        link->obstacles_time_us = ob.station_time_us;
        link->obstacles_count = ob.count;
        link->obstacles_have = 0u;
    }
    if (ob.count > 0u) {
        cs_obstacle_t *o = &link->obstacles[ob.index];
        o->x_m = ob.x_m;
        o->y_m = ob.y_m;
        o->nu = ob.nu;
        o->xi = ob.xi;
        o->detect_radius_m = ob.influence_radius_m;
        o->avoid_radius_m = ob.collision_radius_m;
        link->obstacles_have = (uint8_t)(link->obstacles_have | (1u << ob.index));
    }
    const uint8_t complete = (uint8_t)((1u << ob.count) - 1u);
    if (link->obstacles_have == complete) {
        if (cs_robot_set_obstacles(robot, link->obstacles, ob.count, now_us) == CS_OK) {
            link->counters.obstacle_lists++;
        } else {
            link->counters.commands_invalid++;
        }
        link->obstacles_have = 0u;
        link->obstacles_applied = true;
        link->obstacles_applied_us = ob.station_time_us;
    }
}

static void on_param_request_list(cs_link_t *link, const mavlink_message_t *msg) {
    mavlink_param_request_list_t req;
    mavlink_msg_param_request_list_decode(msg, &req);
    if (!for_us(link, req.target_system)) {
        link->counters.not_for_us++;
        return;
    }
    link->params_pending = (uint32_t)((1ull << CS_PARAM_COUNT) - 1u);
}

static int param_index_by_id(const char id[16]) {
    char name[CS_PARAM_NAME_MAX + 1u];
    memcpy(name, id, CS_PARAM_NAME_MAX);
    name[CS_PARAM_NAME_MAX] = '\0';
    return cs_params_find(name);
}

static void on_param_request_read(cs_link_t *link, const mavlink_message_t *msg) {
    mavlink_param_request_read_t req;
    mavlink_msg_param_request_read_decode(msg, &req);
    if (!for_us(link, req.target_system)) {
        link->counters.not_for_us++;
        return;
    }
    int index = req.param_index >= 0 ? (int)req.param_index : param_index_by_id(req.param_id);
    if (index < 0 || (size_t)index >= CS_PARAM_COUNT) {
        link->counters.commands_invalid++;
        return;
    }
    link->params_pending |= 1u << (uint32_t)index;
}

static void on_param_set(cs_link_t *link, cs_robot_t *robot, const mavlink_message_t *msg) {
    mavlink_param_set_t req;
    mavlink_msg_param_set_decode(msg, &req);
    if (!for_us(link, req.target_system)) {
        link->counters.not_for_us++;
        return;
    }
    int index = param_index_by_id(req.param_id);
    if (index < 0) {
        link->counters.params_rejected++;
        return;
    }
    if (req.param_type != MAV_PARAM_TYPE_REAL32 || cs_robot_param_set(robot, (size_t)index, req.param_value) != CS_OK) {
        link->counters.params_rejected++;
    }
    link->params_pending |= 1u << (uint32_t)index; /* answer the value now in force, changed or not */
}

static void on_command(cs_link_t *link, cs_robot_t *robot, const mavlink_message_t *msg) {
    mavlink_command_long_t cmd;
    mavlink_msg_command_long_decode(msg, &cmd);
    if (!for_us(link, cmd.target_system)) {
        link->counters.not_for_us++;
        return;
    }
    uint8_t result = MAV_RESULT_ACCEPTED;
    const bool arm_or_disarm = cmd.command == MAV_CMD_COMPONENT_ARM_DISARM &&
                               (cmd.param2 == 0.0f || cmd.param2 == LINK_FORCE_MAGIC);
    if (arm_or_disarm && cmd.param1 == 0.0f) {
        link->armed = false;
        cs_robot_clear_command(robot);
    } else if (arm_or_disarm && cmd.param1 == 1.0f) {
        link->counters.arm_refused++; /* it carries no boot nonce: a recording could replay it */
        result = MAV_RESULT_DENIED;
    } else if (cmd.command == MAV_CMD_DO_PAUSE_CONTINUE && (cmd.param1 == 0.0f || cmd.param1 == 1.0f)) {
        if (cmd.param1 == 0.0f) {
            cs_robot_clear_command(robot);
        }
    } else if (cmd.command == MAV_CMD_COMPONENT_ARM_DISARM || cmd.command == MAV_CMD_DO_PAUSE_CONTINUE) {
        link->counters.commands_invalid++;
        result = MAV_RESULT_DENIED;
    } else {
        result = MAV_RESULT_UNSUPPORTED;
    }
    queue_ack(link, cmd.command, result, msg);
}

static void on_session_open(cs_link_t *link, cs_robot_t *robot, const mavlink_message_t *msg, uint64_t now_us) {
    mavlink_cs_session_open_t so;
    mavlink_msg_cs_session_open_decode(msg, &so);
    if (so.target_system != link->cfg.system_id) {
        link->counters.not_for_us++;
        return;
    }
    if (so.arm > 1u) {
        link->counters.commands_invalid++;
        return;
    }
    const int opened = cs_session_open(&link->session, so.boot_nonce, so.station_time_us, now_us);
    if (opened == CS_ERR_REJECTED) {
        link->counters.no_session++; /* another boot's session: a recording, or a station that missed the reboot */
        return;
    }
    if (opened != CS_OK) {
        link->counters.commands_invalid++;
        return;
    }
    const uint64_t sign_ts = cs_mav_signature_timestamp(msg);
    if (sign_ts > 0u) {
        (void)cs_mav_rx_set_floor(&link->rx, sign_ts, msg); /* cannot fail: a 48-bit timestamp */
        /* From now on sign on the station's time base (MAVLink's epoch when the station signs on it). */
        const uint64_t elapsed_10us = now_us / 10u;
        link->cfg.timestamp_base_10us = sign_ts > elapsed_10us ? sign_ts - elapsed_10us : 0u;
    }
    link->armed = so.arm == 1u;
    if (!link->armed) {
        cs_robot_clear_command(robot);
    }
    link->status_due = true;
    queue_ack(link, MAV_CMD_COMPONENT_ARM_DISARM, MAV_RESULT_ACCEPTED, msg);
}

static void dispatch(cs_link_t *link, cs_robot_t *robot, const mavlink_message_t *msg, uint64_t now_us) {
    if (msg->msgid == MAVLINK_MSG_ID_CS_SESSION_OPEN) {
        on_session_open(link, robot, msg, now_us);
        return;
    }
    if (msg->msgid == MAVLINK_MSG_ID_HEARTBEAT) {
        link->counters.ignored++; /* discovery only: it changes nothing */
        return;
    }
    if (!link->session.open) {
        link->counters.no_session++;
        return;
    }
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST:
        on_velocity(link, robot, msg, now_us);
        break;
    case MAVLINK_MSG_ID_CS_OBSTACLE:
        on_obstacle(link, robot, msg, now_us);
        break;
    case MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
        on_param_request_list(link, msg);
        break;
    case MAVLINK_MSG_ID_PARAM_REQUEST_READ:
        on_param_request_read(link, msg);
        break;
    case MAVLINK_MSG_ID_PARAM_SET:
        on_param_set(link, robot, msg);
        break;
    case MAVLINK_MSG_ID_COMMAND_LONG:
        on_command(link, robot, msg);
        break;
    default:
        link->counters.ignored++; /* messages for other systems or of no use to a robot */
        break;
    }
}

/* Returns the count of accepted messages; *signed_accepted tells whether one of them carried a good signature. */
static int feed(cs_link_t *link, cs_robot_t *robot, cs_mav_parser_t *parser, const uint8_t *bytes, size_t length,
                uint64_t now_us, bool *signed_accepted) {
    int accepted = 0;
    size_t offset = 0;
    mavlink_message_t msg;
    /* Each pass consumes input or takes a packet the parser held (a frame found again after a resynchronisation):
       at most length passes plus one per packet it holds (a packet is at least 12 bytes) plus the last. */
    for (size_t pass = 0; pass <= length + CS_MAV_MAX_PACKET_LEN / 12u + 1u; pass++) {
        size_t used = 0;
        const int r = cs_mav_rx_bytes(&link->rx, parser, bytes + offset, length - offset, &used, &msg);
        offset += used;
        if (r != 1) {
            break;
        }
        *signed_accepted = *signed_accepted || (msg.incompat_flags & MAVLINK_IFLAG_SIGNED) != 0u;
        dispatch(link, robot, &msg, now_us);
        accepted++;
    }
    return accepted;
}

int cs_link_radio_input(cs_link_t *link, cs_robot_t *robot, const uint8_t *bytes, size_t length, uint64_t now_us) {
    if (link == NULL || robot == NULL || (bytes == NULL && length > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    bool signed_accepted = false;
    return feed(link, robot, &link->radio_parser, bytes, length, now_us, &signed_accepted);
}

int cs_link_can_input(cs_link_t *link, cs_robot_t *robot, const cs_canfd_frame_t *frame, uint64_t now_us) {
    if (link == NULL || robot == NULL || frame == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const uint8_t node = cs_canfd_source_node(frame->can_id);
    if (node >= 1u && node <= CS_LINK_MAX_ROBOT_ID) {
        link->counters.other_robot_frames++; /* an acceptance filter: robots do not listen to robots */
        return 0;
    }
    cs_canfd_chunk_t chunk;
    if (cs_canfd_rx_accept(&link->can_rx, frame, &chunk) != 1) {
        return 0;
    }
    if (chunk.source_index >= CS_LINK_CAN_PARSERS) {
        link->counters.can_sources_full++;
        return 0;
    }
    cs_mav_parser_t *parser = &link->can_parsers[chunk.source_index];
    if (chunk.restart) {
        cs_mav_parser_reset(parser);
    }
    bool signed_accepted = false;
    int accepted = feed(link, robot, parser, chunk.data, chunk.length, now_us, &signed_accepted);
    if (signed_accepted) { /* a source that proved it holds the key keeps its reassembly entry */
        (void)cs_canfd_rx_trust(&link->can_rx, chunk.source_index); /* the index rx_accept just gave */
    }
    return accepted;
}

void cs_link_set_cpu_load(cs_link_t *link, uint32_t load_dpct) {
    if (link != NULL) {
        link->cpu_load_dpct = (uint16_t)(load_dpct > 1000u ? 1000u : load_dpct);
    }
}

bool cs_link_armed(const cs_link_t *link) {
    return link != NULL && link->armed;
}
