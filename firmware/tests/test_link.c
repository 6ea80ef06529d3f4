/* Unity tests of the link module: signed dispatch to a real cs_robot_t, the signing policy and its counters,
   the PARAM protocol, COMMAND_LONG arm/disarm/stop with COMMAND_ACK, obstacle list assembly, telemetry and
   heartbeat contents, and the CAN FD transport. The station side is the real codec with the test key. */
#include <math.h>
#include <string.h>

#include "link.h"
#include "test_link_support.h"
#include "unity.h"

static tls_t t;
static cs_link_t link;
static cs_robot_t robot;

/* A link of robot 2 whose session the station has opened, disarmed, at station time 0 = local time 0 (the ack and
   the CS_LINK_STATUS that follow are sent and forgotten). */
static void init_link(bool use_radio, bool use_can, const uint8_t *key) {
    tls_init(&t);
    cs_robot_config_t rc;
    cs_robot_config_default(&rc);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_init(&robot, &rc));
    cs_link_config_t cfg = {.system_id = 2u, .key = key, .link_id = 0u, .timestamp_base_10us = 0u,
                            .boot_nonce = TLS_NONCE, .use_radio = use_radio, .use_can = use_can};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_link_init(&link, &cfg, &t.io));
    tls_session_open(&t, key != NULL ? &t.signer : &t.plain, 2u, TLS_NONCE, 0u);
    TEST_ASSERT_EQUAL_INT(1, cs_link_radio_input(&link, &robot, t.packet, t.packet_len, 0u));
    TEST_ASSERT_TRUE(link.session.open);
    TEST_ASSERT_EQUAL_INT(2, cs_link_service(&link, &robot, 0u, 0u)); /* the ack and CS_LINK_STATUS */
    t.radio_len = 0u;
    t.can_len = 0u;
    link.counters.tx_packets = 0u;
    link.counters.radio_tx_bytes = 0u;
    link.counters.can_tx_frames = 0u;
}

void setUp(void) {
    init_link(true, false, tls_key);
}
void tearDown(void) {}

static int deliver(uint64_t now_us) {
    return cs_link_radio_input(&link, &robot, t.packet, t.packet_len, now_us);
}

static int send_command_long_raw(cs_mav_tx_t *tx, uint16_t command, float p1, float p2) {
    mavlink_command_long_t c;
    memset(&c, 0, sizeof c);
    c.target_system = 2u;
    c.target_component = 1u;
    c.command = command;
    c.param1 = p1;
    c.param2 = p2;
    tls_pack(&t, tx, MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
    return deliver(0u);
}

static void send_command_long(cs_mav_tx_t *tx, uint16_t command, float p1, float p2) {
    TEST_ASSERT_EQUAL_INT(1, send_command_long_raw(tx, command, p1, p2));
}

static void arm_with(cs_mav_tx_t *tx) {
    tls_session_open(&t, tx, 2u, TLS_NONCE, 1u);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_TRUE(cs_link_armed(&link));
}

static void arm(void) {
    arm_with(&t.signer);
}

#define ROBOTS_1_TO_3 0x7u /* robot_mask of a 3-robot cluster */

/* A velocity broadcast to the robots of mask, made at station time now_us (the station's clock reads the robot's
   since the opening). */
static void send_velocity(cs_mav_tx_t *tx, uint16_t seq, uint32_t mask, float vx, uint64_t now_us) {
    mavlink_cs_velocity_broadcast_t cmd;
    tls_velocity(&cmd, seq, mask, vx);
    cmd.station_time_us = now_us;
    tls_pack(&t, tx, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
    (void)deliver(now_us); /* a count; callers check the effect */
}

static void last_state(mavlink_cs_robot_state_t *st) {
    TEST_ASSERT_TRUE(cs_link_service(&link, &robot, 20000u, CS_LINK_DUE_TELEMETRY) >= 1);
    mavlink_message_t msg;
    tls_last(&t, MAVLINK_MSG_ID_CS_ROBOT_STATE, &msg);
    mavlink_msg_cs_robot_state_decode(&msg, st);
}

/* The CS_LINK_STATUS that goes out with the next heartbeat (LSTAT_PERIOD 1). */
static void last_status(mavlink_cs_link_status_t *st) {
    TEST_ASSERT_TRUE(cs_link_service(&link, &robot, 20000u, CS_LINK_DUE_HEARTBEAT) >= 2);
    mavlink_message_t msg;
    tls_last(&t, MAVLINK_MSG_ID_CS_LINK_STATUS, &msg);
    mavlink_msg_cs_link_status_decode(&msg, st);
}

static void test_init_refuses_bad_system_id_and_missing_transport(void) {
    cs_link_t other;
    cs_link_config_t cfg = {.system_id = 0u, .use_radio = true};
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_link_init(&other, &cfg, &t.io));
    cfg.system_id = (uint8_t)(CS_LINK_MAX_ROBOT_ID + 1u); /* the broadcast carries robots 1..32 */
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_link_init(&other, &cfg, &t.io));
    cfg.system_id = 1u;
    cfg.use_radio = false;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_link_init(&other, &cfg, &t.io));
    cs_hal_t no_can = t.io;
    no_can.can_write = NULL;
    cfg.use_can = true;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_link_init(&other, &cfg, &no_can));
}

static void test_signed_velocity_command_reaches_the_robot_element_of_its_id(void) {
    arm();
    send_velocity(&t.signer, 77u, ROBOTS_1_TO_3, 0.2f, 5000u);
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.commands_accepted);
    TEST_ASSERT_TRUE(robot.have_cmd);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.21f, robot.cmd_xdot_mps); /* elements 2 and 3 = robot 2 */
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, -0.02f, robot.cmd_ydot_mps);
    TEST_ASSERT_EQUAL_UINT64(5000u, robot.cmd_us);
    mavlink_cs_robot_state_t st;
    last_state(&st);
    TEST_ASSERT_EQUAL_UINT16(77u, st.cmd_seq);
}

static void test_velocity_command_ignored_while_disarmed_and_counted(void) {
    send_velocity(&t.signer, 1u, ROBOTS_1_TO_3, 0.2f, 0u);
    TEST_ASSERT_FALSE(robot.have_cmd);
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.commands_disarmed);
    TEST_ASSERT_EQUAL_UINT32(0u, link.counters.commands_accepted);
}

static void test_command_without_this_robots_bit_is_not_applied(void) {
    arm();
    send_velocity(&t.signer, 1u, 0x1u, 0.2f, 0u); /* only robot 1 */
    TEST_ASSERT_FALSE(robot.have_cmd);
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.not_for_us);
    mavlink_cs_velocity_broadcast_t cmd;
    tls_velocity(&cmd, 2u, 0xFFFFFFFDu, 0.2f); /* every robot but robot 2 */
    cmd.velocity_mmps[2] = 500; /* a value in robot 2's slot without its bit: not taken */
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_FALSE(robot.have_cmd);
    TEST_ASSERT_EQUAL_UINT32(2u, link.counters.not_for_us);
    TEST_ASSERT_EQUAL_UINT32(0u, link.counters.commands_invalid);
}

static void test_the_robot_with_the_highest_id_reads_the_last_slot(void) {
    tls_init(&t);
    cs_robot_config_t rc;
    cs_robot_config_default(&rc);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_init(&robot, &rc));
    const uint8_t id = (uint8_t)CS_LINK_MAX_ROBOT_ID;
    cs_link_config_t cfg = {.system_id = id, .key = tls_key, .boot_nonce = TLS_NONCE, .use_radio = true};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_link_init(&link, &cfg, &t.io));
    tls_session_open(&t, &t.signer, id, TLS_NONCE, 1u);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    mavlink_cs_velocity_broadcast_t cmd;
    tls_velocity(&cmd, 5u, UINT32_C(1) << (id - 1u), 0.0f);
    cmd.velocity_mmps[2u * (id - 1u)] = -123;
    cmd.velocity_mmps[2u * (id - 1u) + 1u] = 456;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_TRUE(robot.have_cmd);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, -0.123f, robot.cmd_xdot_mps);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.456f, robot.cmd_ydot_mps);
}

static void test_the_largest_fixed_point_command_is_held_to_the_robots_speed_limit(void) {
    arm();
    mavlink_cs_velocity_broadcast_t cmd;
    tls_velocity(&cmd, 3u, ROBOTS_1_TO_3, 0.1f);
    cmd.velocity_mmps[2] = INT16_MAX;
    cmd.velocity_mmps[3] = INT16_MIN;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_TRUE(robot.have_cmd);
    const float limit = cs_param(cs_robot_params(&robot), CS_PARAM_CMD_MAX_MPS);
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, limit, hypotf(robot.cmd_xdot_mps, robot.cmd_ydot_mps));
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, -32.768f / 32.767f, robot.cmd_ydot_mps / robot.cmd_xdot_mps); /* direction */
}

static void test_unsigned_wrongly_signed_and_replayed_commands_are_dropped_and_reported(void) {
    arm();
    send_velocity(&t.plain, 1u, ROBOTS_1_TO_3, 0.2f, 0u);
    send_velocity(&t.wrong_signer, 2u, ROBOTS_1_TO_3, 0.2f, 0u);
    TEST_ASSERT_FALSE(robot.have_cmd);
    send_velocity(&t.signer, 3u, ROBOTS_1_TO_3, 0.2f, 0u);
    TEST_ASSERT_TRUE(robot.have_cmd);
    cs_robot_clear_command(&robot);
    TEST_ASSERT_EQUAL_INT(0, deliver(0u)); /* the same signed bytes again: a replay */
    TEST_ASSERT_FALSE(robot.have_cmd);
    mavlink_cs_link_status_t ls;
    last_status(&ls);
    TEST_ASSERT_EQUAL_UINT32(1u, ls.rx_unsigned);
    TEST_ASSERT_EQUAL_UINT32(1u, ls.rx_bad_signature);
    TEST_ASSERT_EQUAL_UINT32(1u, ls.rx_replayed);
    mavlink_cs_robot_state_t st;
    last_state(&st);
    TEST_ASSERT_EQUAL_UINT16(3u, st.cmd_seq);
}

static void test_corrupted_packet_counts_a_crc_error(void) {
    arm();
    mavlink_cs_velocity_broadcast_t cmd;
    tls_velocity(&cmd, 3u, ROBOTS_1_TO_3, 0.1f);
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
    t.packet[14] ^= 0x20u;
    TEST_ASSERT_EQUAL_INT(0, deliver(0u));
    TEST_ASSERT_FALSE(robot.have_cmd);
    mavlink_cs_link_status_t ls;
    last_status(&ls);
    TEST_ASSERT_EQUAL_UINT32(1u, ls.rx_crc_errors);
}

static void test_unsigned_heartbeat_is_accepted_and_changes_nothing(void) {
    mavlink_heartbeat_t hb;
    memset(&hb, 0, sizeof hb);
    hb.type = MAV_TYPE_GCS;
    hb.mavlink_version = 3u;
    tls_pack(&t, &t.plain, MAVLINK_MSG_ID_HEARTBEAT, &hb, sizeof hb);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    TEST_ASSERT_EQUAL_UINT32(0u, link.rx.counters.unsigned_rejected);
}

static void test_insecure_link_takes_unsigned_commands_and_sends_unsigned(void) {
    init_link(true, false, NULL);
    arm_with(&t.plain);
    send_velocity(&t.plain, 4u, ROBOTS_1_TO_3, 0.1f, 0u);
    TEST_ASSERT_TRUE(robot.have_cmd);
    TEST_ASSERT_TRUE(cs_link_service(&link, &robot, 0u, CS_LINK_DUE_HEARTBEAT) >= 1);
    TEST_ASSERT_TRUE(t.radio_len > 0u);
    TEST_ASSERT_EQUAL_HEX8(0u, t.radio[2] & MAVLINK_IFLAG_SIGNED);
}

static void test_param_request_list_sends_every_parameter_over_a_few_services(void) {
    mavlink_param_request_list_t req = {.target_system = 2u, .target_component = 1u};
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_PARAM_REQUEST_LIST, &req, sizeof req);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    size_t services = 0;
    while (link.params_pending != 0u && services < 20u) {
        TEST_ASSERT_TRUE(cs_link_service(&link, &robot, 0u, 0u) <= (int)CS_LINK_PARAMS_PER_SERVICE);
        services++;
    }
    TEST_ASSERT_EQUAL_UINT32((CS_PARAM_COUNT + CS_LINK_PARAMS_PER_SERVICE - 1u) / CS_LINK_PARAMS_PER_SERVICE,
                             services);
    cs_mav_rx_cfg_t r = {tls_key, NULL, 0u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&t.rx, &r));
    size_t offset = 0;
    uint32_t seen = 0;
    mavlink_message_t msg;
    while (tls_next(&t, &offset, MAVLINK_MSG_ID_PARAM_VALUE, &msg)) {
        mavlink_param_value_t pv;
        mavlink_msg_param_value_decode(&msg, &pv);
        TEST_ASSERT_EQUAL_UINT16(CS_PARAM_COUNT, pv.param_count);
        TEST_ASSERT_TRUE(pv.param_index < CS_PARAM_COUNT);
        const cs_param_def_t *def = cs_params_def(pv.param_index);
        TEST_ASSERT_EQUAL_INT(0, strncmp(def->name, pv.param_id, CS_PARAM_NAME_MAX));
        TEST_ASSERT_FLOAT_WITHIN(0.0f, def->default_value, pv.param_value);
        TEST_ASSERT_EQUAL_UINT8(MAV_PARAM_TYPE_REAL32, pv.param_type);
        seen |= 1u << pv.param_index;
    }
    TEST_ASSERT_EQUAL_HEX32((uint32_t)((1ull << CS_PARAM_COUNT) - 1u), seen);
}

static void set_param(cs_mav_tx_t *tx, const char *name, float value) {
    mavlink_param_set_t ps;
    memset(&ps, 0, sizeof ps);
    ps.target_system = 2u;
    ps.target_component = 1u;
    strncpy(ps.param_id, name, sizeof ps.param_id);
    ps.param_value = value;
    ps.param_type = MAV_PARAM_TYPE_REAL32;
    tls_pack(&t, tx, MAVLINK_MSG_ID_PARAM_SET, &ps, sizeof ps);
    (void)deliver(0u);                              /* a count; callers check the effect */
    (void)cs_link_service(&link, &robot, 0u, 0u); /* sends the PARAM_VALUE answer */
}

static float answered_value(void) {
    mavlink_message_t msg;
    mavlink_param_value_t pv;
    tls_last(&t, MAVLINK_MSG_ID_PARAM_VALUE, &msg);
    mavlink_msg_param_value_decode(&msg, &pv);
    return pv.param_value;
}

static void test_param_set_in_range_is_applied_and_answered(void) {
    set_param(&t.signer, "WD_TIMEOUT", 0.8f);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.8f, cs_param(cs_robot_params(&robot), CS_PARAM_WD_TIMEOUT));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.8f, answered_value());
    TEST_ASSERT_EQUAL_UINT32(0u, link.counters.params_rejected);
}

static void test_param_set_out_of_range_or_unsigned_is_refused_and_answers_the_old_value(void) {
    const float before = cs_param(cs_robot_params(&robot), CS_PARAM_WD_TIMEOUT);
    set_param(&t.signer, "WD_TIMEOUT", 1.0e6f);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, before, cs_param(cs_robot_params(&robot), CS_PARAM_WD_TIMEOUT));
    TEST_ASSERT_FLOAT_WITHIN(0.0f, before, answered_value());
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.params_rejected);
    set_param(&t.signer, "NO_SUCH_PARAM", 1.0f);
    TEST_ASSERT_EQUAL_UINT32(2u, link.counters.params_rejected);
    t.radio_len = 0;
    set_param(&t.plain, "WD_TIMEOUT", 0.7f);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, before, cs_param(cs_robot_params(&robot), CS_PARAM_WD_TIMEOUT));
    TEST_ASSERT_EQUAL_UINT32(1u, link.rx.counters.unsigned_rejected);
    TEST_ASSERT_EQUAL_size_t(0u, tls_count(&t, MAVLINK_MSG_ID_PARAM_VALUE));
}

static void test_param_request_read_by_name_and_by_index(void) {
    mavlink_param_request_read_t rr;
    memset(&rr, 0, sizeof rr);
    rr.target_system = 2u;
    rr.param_index = -1;
    strncpy(rr.param_id, "AV_K", sizeof rr.param_id);
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_PARAM_REQUEST_READ, &rr, sizeof rr);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    rr.param_index = (int16_t)CS_PARAM_WD_TIMEOUT;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_PARAM_REQUEST_READ, &rr, sizeof rr);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_EQUAL_INT(2, cs_link_service(&link, &robot, 0u, 0u));
    TEST_ASSERT_EQUAL_size_t(2u, tls_count(&t, MAVLINK_MSG_ID_PARAM_VALUE));
}

static uint8_t last_ack_result(uint16_t *command) {
    mavlink_message_t msg;
    mavlink_command_ack_t ack;
    (void)cs_link_service(&link, &robot, 0u, 0u); /* sends the queued ack, read below */
    tls_last(&t, MAVLINK_MSG_ID_COMMAND_ACK, &msg);
    mavlink_msg_command_ack_decode(&msg, &ack);
    *command = ack.command;
    TEST_ASSERT_EQUAL_UINT8(TLS_STATION_SYSID, ack.target_system);
    return ack.result;
}

static void test_arm_disarm_and_stop_are_acknowledged_and_drop_the_command(void) {
    uint16_t command = 0;
    arm();
    TEST_ASSERT_EQUAL_UINT8(MAV_RESULT_ACCEPTED, last_ack_result(&command));
    TEST_ASSERT_EQUAL_UINT16(MAV_CMD_COMPONENT_ARM_DISARM, command);
    send_velocity(&t.signer, 1u, ROBOTS_1_TO_3, 0.2f, 0u);
    TEST_ASSERT_TRUE(robot.have_cmd);
    send_command_long(&t.signer, MAV_CMD_DO_PAUSE_CONTINUE, 0.0f, 0.0f); /* stop */
    TEST_ASSERT_FALSE(robot.have_cmd);
    TEST_ASSERT_TRUE(cs_link_armed(&link));
    TEST_ASSERT_EQUAL_UINT8(MAV_RESULT_ACCEPTED, last_ack_result(&command));
    TEST_ASSERT_EQUAL_UINT16(MAV_CMD_DO_PAUSE_CONTINUE, command);
    send_velocity(&t.signer, 2u, ROBOTS_1_TO_3, 0.2f, 0u);
    TEST_ASSERT_TRUE(robot.have_cmd);
    send_command_long(&t.signer, MAV_CMD_COMPONENT_ARM_DISARM, 0.0f, 0.0f);
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    TEST_ASSERT_FALSE(robot.have_cmd);
}

static void test_unknown_and_malformed_commands_are_answered_not_obeyed(void) {
    uint16_t command = 0;
    send_command_long(&t.signer, MAV_CMD_NAV_TAKEOFF, 0.0f, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(MAV_RESULT_UNSUPPORTED, last_ack_result(&command));
    send_command_long(&t.signer, MAV_CMD_COMPONENT_ARM_DISARM, 0.5f, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(MAV_RESULT_DENIED, last_ack_result(&command));
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    TEST_ASSERT_EQUAL_INT(0, send_command_long_raw(&t.plain, MAV_CMD_COMPONENT_ARM_DISARM, 1.0f, 0.0f));
    TEST_ASSERT_FALSE(cs_link_armed(&link)); /* unsigned: dropped */
    send_command_long(&t.signer, MAV_CMD_COMPONENT_ARM_DISARM, 1.0f, 0.0f);
    TEST_ASSERT_EQUAL_UINT8(MAV_RESULT_DENIED, last_ack_result(&command)); /* signed, but no boot nonce in it */
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.arm_refused);
}

static void send_obstacle(uint64_t station_us, uint8_t index, uint8_t count, float x_m) {
    mavlink_cs_obstacle_t ob;
    memset(&ob, 0, sizeof ob);
    ob.station_time_us = station_us;
    ob.x_m = x_m;
    ob.y_m = 1.0f;
    ob.influence_radius_m = 1.2f;
    ob.collision_radius_m = 0.4f;
    ob.nu = 1.0f;
    ob.xi = 1.0f;
    ob.index = index;
    ob.count = count;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_CS_OBSTACLE, &ob, sizeof ob);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
}

static void test_obstacle_list_is_applied_only_when_complete(void) {
    send_obstacle(100u, 2u, 3u, 3.0f);
    send_obstacle(100u, 0u, 3u, 1.0f);
    TEST_ASSERT_EQUAL_size_t(0u, robot.obstacle_count);
    send_obstacle(100u, 1u, 3u, 2.0f);
    TEST_ASSERT_EQUAL_size_t(3u, robot.obstacle_count);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 2.0f, robot.obstacles[1].x_m);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 1.2f, robot.obstacles[1].detect_radius_m);
    /* A newer list that never completes leaves the old one; an empty list clears it. */
    send_obstacle(200u, 0u, 2u, 5.0f);
    TEST_ASSERT_EQUAL_size_t(3u, robot.obstacle_count);
    send_obstacle(300u, 0u, 0u, 0.0f);
    TEST_ASSERT_EQUAL_size_t(0u, robot.obstacle_count);
    TEST_ASSERT_EQUAL_UINT32(2u, link.counters.obstacle_lists);
    send_obstacle(250u, 0u, 1u, 5.0f); /* older than the applied list */
    TEST_ASSERT_EQUAL_size_t(0u, robot.obstacle_count);
}

static void test_robot_state_reports_pose_and_status_bits_and_link_status_the_cpu_load(void) {
    arm();
    cs_link_set_cpu_load(&link, 373u);
    robot.status.x_m = 1.25f;
    robot.status.y_m = -2.5f;
    robot.status.heading_rad = -3.14159f; /* -179.9998 deg: -17999.98 cdeg rounds to -18000 */
    mavlink_cs_robot_state_t st;
    last_state(&st);
    /* armed, no command yet (failsafe), estimator degraded (no fix yet) */
    TEST_ASSERT_EQUAL_HEX16(CS_ROBOT_STATUS_ARMED | CS_ROBOT_STATUS_FAILSAFE | CS_ROBOT_STATUS_ESTIMATOR_DEGRADED,
                            st.status);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 1.25f, st.x_m);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, -2.5f, st.y_m);
    TEST_ASSERT_EQUAL_INT16(-18000, st.heading_cdeg);
    robot.status.heading_rad = 0.7853982f; /* 45 deg */
    last_state(&st);
    TEST_ASSERT_EQUAL_INT16(4500, st.heading_cdeg);
    robot.status.heading_rad = NAN; /* never sent as a heading: the station refuses INT16_MIN */
    last_state(&st);
    TEST_ASSERT_EQUAL_INT16(INT16_MIN, st.heading_cdeg);
    mavlink_cs_link_status_t ls;
    last_status(&ls);
    TEST_ASSERT_EQUAL_UINT16(373u, ls.cpu_load);
    TEST_ASSERT_EQUAL_UINT64(20000u, ls.time_us);
    cs_link_set_cpu_load(&link, 5000u);
    TEST_ASSERT_EQUAL_UINT16(1000u, link.cpu_load_dpct);
    TEST_ASSERT_EQUAL_HEX16(CS_ROBOT_STATUS_SENSOR_FAULT | CS_ROBOT_STATUS_ARMED,
                            cs_link_status_bits(&link, CS_ROBOT_FLAG_SENSOR_FAULT));
}

static void test_link_status_goes_with_every_lstat_period_th_heartbeat(void) {
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_param_set(&robot, CS_PARAM_LSTAT_PERIOD, 3.0f));
    int statuses = 0;
    for (int second = 0; second < 9; second++) {
        t.radio_len = 0u;
        TEST_ASSERT_TRUE(cs_link_service(&link, &robot, (uint64_t)second * 1000000u, CS_LINK_DUE_HEARTBEAT) >= 1);
        TEST_ASSERT_EQUAL_size_t(1u, tls_count(&t, MAVLINK_MSG_ID_HEARTBEAT));
        statuses += (int)tls_count(&t, MAVLINK_MSG_ID_CS_LINK_STATUS);
    }
    TEST_ASSERT_EQUAL_INT(3, statuses);
    arm(); /* a session opening reports at once, whatever the period */
    t.radio_len = 0u;
    TEST_ASSERT_TRUE(cs_link_service(&link, &robot, 9000000u, 0u) >= 1); /* the status, at least */
    TEST_ASSERT_EQUAL_size_t(1u, tls_count(&t, MAVLINK_MSG_ID_CS_LINK_STATUS));
}

static void test_packets_from_other_robots_are_dropped_before_any_signature_work(void) {
    arm();
    cs_mav_tx_t other;
    cs_mav_tx_t other_wrong;
    cs_mav_tx_cfg_t c = {3u, 1u, 0u, 0u, tls_key}; /* robot 3 */
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&other, &c));
    c.key = tls_wrong_key;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&other_wrong, &c));
    mavlink_cs_robot_state_t state;
    memset(&state, 0, sizeof state);
    state.x_m = 1.0f;
    tls_pack(&t, &other, MAVLINK_MSG_ID_CS_ROBOT_STATE, &state, sizeof state);
    TEST_ASSERT_EQUAL_INT(0, deliver(0u));
    mavlink_cs_velocity_broadcast_t cmd; /* even a command claiming robot 3 as its sender */
    tls_velocity(&cmd, 9u, ROBOTS_1_TO_3, 0.3f);
    tls_pack(&t, &other_wrong, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
    TEST_ASSERT_EQUAL_INT(0, deliver(0u));
    TEST_ASSERT_FALSE(robot.have_cmd);
    TEST_ASSERT_EQUAL_UINT32(2u, link.rx.counters.ignored_sysid);
    TEST_ASSERT_EQUAL_UINT32(0u, link.rx.counters.bad_signature);
    TEST_ASSERT_EQUAL_size_t(1u, link.rx.stream_count); /* only the station's stream */
    send_velocity(&t.signer, 10u, ROBOTS_1_TO_3, 0.3f, 0u); /* the station is heard as before */
    TEST_ASSERT_TRUE(robot.have_cmd);
}

static void test_a_header_by_chance_in_another_robots_signature_is_no_crc_error_and_loses_no_command(void) {
    /* The other robots' signature blocks are searched again (bytes may have been lost there): on a clean radio they
       hold random bytes, now and then a start byte and a header that passes every check, whose CRC then fails. */
    arm();
    cs_mav_tx_t other;
    cs_mav_tx_cfg_t c = {3u, 1u, 0u, 0u, tls_key}; /* robot 3 */
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&other, &c));
    mavlink_cs_robot_state_t state;
    memset(&state, 0, sizeof state);
    state.x_m = 1.0f;
    tls_pack(&t, &other, MAVLINK_MSG_ID_CS_ROBOT_STATE, &state, sizeof state);
    const uint8_t planted[MAVLINK_SIGNATURE_BLOCK_LEN] = {0xFDu, 20u, 0u, 0u, 0u, 9u, 9u, (uint8_t)MAVLINK_MSG_ID_SYS_STATUS,
                                                          0u, 0u, 0x5Au, 0xA5u, 0x3Cu};
    memcpy(t.packet + t.packet_len - sizeof planted, planted, sizeof planted);
    const uint32_t crc_before = link.rx.counters.crc_errors;
    TEST_ASSERT_EQUAL_INT(0, deliver(0u));
    send_velocity(&t.signer, 10u, ROBOTS_1_TO_3, 0.3f, 0u); /* its first 19 bytes complete the planted frame */
    TEST_ASSERT_TRUE(robot.have_cmd);
    TEST_ASSERT_EQUAL_UINT32(1u, link.rx.counters.ignored_sysid);
    TEST_ASSERT_EQUAL_UINT32(crc_before, link.rx.counters.crc_errors);
}

static void test_can_frames_from_robot_node_ids_are_not_reassembled(void) {
    init_link(false, true, tls_key);
    cs_canfd_tx_t robot3_can;
    cs_canfd_frame_t frames[CS_CANFD_FRAMES_PER_PACKET];
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&robot3_can, 3u));
    tls_session_open(&t, &t.signer, 2u, TLS_NONCE, 1u); /* a station packet, sent from robot 3's node id */
    int n = cs_canfd_tx_segment(&robot3_can, CS_CANFD_PRIO_COMMAND, t.packet, t.packet_len, frames, 5u);
    for (int i = 0; i < n; i++) {
        TEST_ASSERT_EQUAL_INT(0, cs_link_can_input(&link, &robot, &frames[i], 0u));
    }
    TEST_ASSERT_EQUAL_UINT32((uint32_t)n, link.counters.other_robot_frames);
    TEST_ASSERT_EQUAL_UINT32(0u, link.can_rx.counters.frames);
    TEST_ASSERT_FALSE(cs_link_armed(&link));
}

static void test_heartbeat_says_ground_rover_and_armed_state(void) {
    mavlink_message_t msg;
    mavlink_heartbeat_t hb;
    TEST_ASSERT_EQUAL_INT(2, cs_link_service(&link, &robot, 0u, CS_LINK_DUE_HEARTBEAT)); /* and CS_LINK_STATUS */
    tls_last(&t, MAVLINK_MSG_ID_HEARTBEAT, &msg);
    mavlink_msg_heartbeat_decode(&msg, &hb);
    TEST_ASSERT_EQUAL_UINT8(MAV_TYPE_GROUND_ROVER, hb.type);
    TEST_ASSERT_EQUAL_UINT8(0u, hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED);
    TEST_ASSERT_EQUAL_UINT8(2u, msg.sysid);
    arm();
    TEST_ASSERT_TRUE(cs_link_service(&link, &robot, 0u, CS_LINK_DUE_HEARTBEAT) >= 1);
    tls_last(&t, MAVLINK_MSG_ID_HEARTBEAT, &msg);
    mavlink_msg_heartbeat_decode(&msg, &hb);
    TEST_ASSERT_EQUAL_UINT8(MAV_MODE_FLAG_SAFETY_ARMED, hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED);
}

static void test_outgoing_signatures_follow_the_newest_station_timestamp(void) {
    arm(); /* station timestamp 1200 (10 us units) */
    TEST_ASSERT_EQUAL_INT(3, cs_link_service(&link, &robot, 0u, CS_LINK_DUE_HEARTBEAT)); /* ack, heartbeat, status */
    mavlink_message_t msg;
    tls_last(&t, MAVLINK_MSG_ID_HEARTBEAT, &msg);
    uint64_t ts = 0;
    for (size_t i = 0; i < 6u; i++) {
        ts |= (uint64_t)msg.signature[1u + i] << (8u * i);
    }
    TEST_ASSERT_TRUE(ts > t.station_ts_10us);
}

static void test_a_full_radio_queue_drops_packets_and_counts_them(void) {
    t.radio_room = 10u;
    TEST_ASSERT_EQUAL_INT(0, cs_link_service(&link, &robot, 0u, CS_LINK_DUE_HEARTBEAT | CS_LINK_DUE_TELEMETRY));
    TEST_ASSERT_EQUAL_UINT32(3u, link.counters.tx_dropped); /* state, heartbeat, link status */
    TEST_ASSERT_EQUAL_UINT32(0u, link.counters.radio_tx_bytes);
}

static void test_can_transport_carries_commands_in_and_telemetry_out(void) {
    init_link(false, true, tls_key);
    cs_canfd_tx_t station_can;
    cs_canfd_frame_t frames[CS_CANFD_FRAMES_PER_PACKET];
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&station_can, TLS_STATION_SYSID));
    tls_session_open(&t, &t.signer, 2u, TLS_NONCE, 1u);
    int n = cs_canfd_tx_segment(&station_can, CS_CANFD_PRIO_COMMAND, t.packet, t.packet_len, frames, 5u);
    TEST_ASSERT_TRUE(n >= 1);
    int accepted = 0;
    for (int i = 0; i < n; i++) {
        accepted += cs_link_can_input(&link, &robot, &frames[i], 0u);
    }
    TEST_ASSERT_EQUAL_INT(1, accepted);
    TEST_ASSERT_TRUE(cs_link_armed(&link));
    TEST_ASSERT_TRUE(cs_link_service(&link, &robot, 0u, CS_LINK_DUE_TELEMETRY) >= 1);
    TEST_ASSERT_EQUAL_size_t(0u, t.radio_len);
    TEST_ASSERT_EQUAL_UINT32(t.can_len, link.counters.can_tx_frames);
    /* Reassemble the robot's frames and find its ack and its state. */
    cs_canfd_rx_t rx;
    cs_canfd_chunk_t chunk;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_rx_init(&rx));
    for (size_t i = 0; i < t.can_len; i++) {
        TEST_ASSERT_EQUAL_HEX32(CS_CAN_EFF_FLAG, t.can[i].can_id & CS_CAN_EFF_FLAG);
        TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&rx, &t.can[i], &chunk));
        TEST_ASSERT_EQUAL_UINT8(2u, chunk.node_id);
        memcpy(t.radio + t.radio_len, chunk.data, chunk.length);
        t.radio_len += chunk.length;
    }
    TEST_ASSERT_EQUAL_size_t(1u, tls_count(&t, MAVLINK_MSG_ID_COMMAND_ACK));
    TEST_ASSERT_EQUAL_size_t(1u, tls_count(&t, MAVLINK_MSG_ID_CS_ROBOT_STATE));
    TEST_ASSERT_EQUAL_size_t(1u, tls_count(&t, MAVLINK_MSG_ID_CS_LINK_STATUS)); /* after the opening */
}

static int station_can_command(cs_canfd_tx_t *station_can, float param1) {
    cs_canfd_frame_t frames[CS_CANFD_FRAMES_PER_PACKET];
    if (param1 == 1.0f) {
        tls_session_open(&t, &t.signer, 2u, TLS_NONCE, 1u); /* arming: the session opening */
    } else {
        mavlink_command_long_t c;
        memset(&c, 0, sizeof c);
        c.target_system = 2u;
        c.command = MAV_CMD_COMPONENT_ARM_DISARM;
        c.param1 = param1;
        tls_pack(&t, &t.signer, MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
    }
    int n = cs_canfd_tx_segment(station_can, CS_CANFD_PRIO_COMMAND, t.packet, t.packet_len, frames, 5u);
    int accepted = 0;
    for (int i = 0; i < n; i++) {
        accepted += cs_link_can_input(&link, &robot, &frames[i], 0u);
    }
    return accepted;
}

static void rogue_can_flood(uint8_t first_node, uint32_t count) {
    cs_canfd_frame_t f;
    memset(&f, 0x5A, sizeof f);
    f.len = 64u;
    for (uint32_t k = 0; k < count; k++) {
        f.can_id = cs_canfd_make_id(0u, true, 64u, (uint8_t)(first_node + k), 0u);
        (void)cs_link_can_input(&link, &robot, &f, 0u); /* junk: accepts none; the counters tell */
    }
}

static void test_made_up_can_node_ids_cannot_lock_the_station_out(void) {
    init_link(false, true, tls_key);
    cs_canfd_tx_t station_can;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&station_can, TLS_STATION_SYSID));
    rogue_can_flood(100u, CS_LINK_CAN_PARSERS); /* the rogue speaks first and fills every entry */
    TEST_ASSERT_EQUAL_INT(1, station_can_command(&station_can, 1.0f));
    TEST_ASSERT_TRUE(cs_link_armed(&link));
    rogue_can_flood(1u, 250u); /* now the station holds a trusted entry: a flood cannot push it out */
    TEST_ASSERT_EQUAL_INT(1, station_can_command(&station_can, 0.0f));
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    TEST_ASSERT_TRUE(link.can_rx.counters.evicted > 0u);
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_init_refuses_bad_system_id_and_missing_transport);
    RUN_TEST(test_signed_velocity_command_reaches_the_robot_element_of_its_id);
    RUN_TEST(test_velocity_command_ignored_while_disarmed_and_counted);
    RUN_TEST(test_command_without_this_robots_bit_is_not_applied);
    RUN_TEST(test_the_robot_with_the_highest_id_reads_the_last_slot);
    RUN_TEST(test_the_largest_fixed_point_command_is_held_to_the_robots_speed_limit);
    RUN_TEST(test_unsigned_wrongly_signed_and_replayed_commands_are_dropped_and_reported);
    RUN_TEST(test_corrupted_packet_counts_a_crc_error);
    RUN_TEST(test_unsigned_heartbeat_is_accepted_and_changes_nothing);
    RUN_TEST(test_insecure_link_takes_unsigned_commands_and_sends_unsigned);
    RUN_TEST(test_param_request_list_sends_every_parameter_over_a_few_services);
    RUN_TEST(test_param_set_in_range_is_applied_and_answered);
    RUN_TEST(test_param_set_out_of_range_or_unsigned_is_refused_and_answers_the_old_value);
    RUN_TEST(test_param_request_read_by_name_and_by_index);
    RUN_TEST(test_arm_disarm_and_stop_are_acknowledged_and_drop_the_command);
    RUN_TEST(test_unknown_and_malformed_commands_are_answered_not_obeyed);
    RUN_TEST(test_obstacle_list_is_applied_only_when_complete);
    RUN_TEST(test_robot_state_reports_pose_and_status_bits_and_link_status_the_cpu_load);
    RUN_TEST(test_link_status_goes_with_every_lstat_period_th_heartbeat);
    RUN_TEST(test_packets_from_other_robots_are_dropped_before_any_signature_work);
    RUN_TEST(test_a_header_by_chance_in_another_robots_signature_is_no_crc_error_and_loses_no_command);
    RUN_TEST(test_can_frames_from_robot_node_ids_are_not_reassembled);
    RUN_TEST(test_heartbeat_says_ground_rover_and_armed_state);
    RUN_TEST(test_outgoing_signatures_follow_the_newest_station_timestamp);
    RUN_TEST(test_a_full_radio_queue_drops_packets_and_counts_them);
    RUN_TEST(test_can_transport_carries_commands_in_and_telemetry_out);
    RUN_TEST(test_made_up_can_node_ids_cannot_lock_the_station_out);
    return UNITY_END();
}
