/* Sessions and fresh commands: the session module's station-clock estimate and age check, and the link's rules
   around them with a real cs_robot_t and the real codec: nothing but the opening (and heartbeats) before a session,
   an opening quoting another boot's nonce refused, packets signed before the opening refused after it, arming only
   through the opening, stale velocity commands refused (also held CAN frames released late), CS_LINK_STATUS
   contents, and signing on the station's time base after the opening. */
#include <string.h>

#include "link.h"
#include "session.h"
#include "test_link_support.h"
#include "unity.h"

#define ROBOT_ID 1u

static tls_t t;
static cs_link_t link;
static cs_robot_t robot;

void setUp(void) {
    tls_init(&t);
    cs_robot_config_t rc;
    cs_robot_config_default(&rc);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_init(&robot, &rc));
    const cs_link_config_t cfg = {.system_id = ROBOT_ID, .key = tls_key, .link_id = 0u, .timestamp_base_10us = 0u,
                                  .boot_nonce = TLS_NONCE, .use_radio = true, .use_can = true};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_link_init(&link, &cfg, &t.io));
}
void tearDown(void) {}

static int deliver(uint64_t now_us) {
    return cs_link_radio_input(&link, &robot, t.packet, t.packet_len, now_us);
}

static void open_session(uint64_t station_us, uint64_t now_us, uint8_t arm) {
    t.station_time_us = station_us;
    tls_session_open(&t, &t.signer, ROBOT_ID, TLS_NONCE, arm);
    TEST_ASSERT_EQUAL_INT(1, deliver(now_us));
    TEST_ASSERT_TRUE(link.session.open);
}

static void pack_velocity(uint16_t seq, uint64_t station_us) {
    mavlink_cs_velocity_broadcast_t cmd;
    tls_velocity(&cmd, seq, 0xFFu, 0.2f); /* an 8-robot cluster: 71 bytes signed, two CAN FD frames */
    cmd.station_time_us = station_us;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
}

/* ---------- the session module ---------- */

static void test_session_refuses_a_zero_nonce_and_another_boots_nonce(void) {
    cs_session_t s;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_session_init(&s, 0u));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_session_init(&s, 77u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_STATE, cs_session_take_command(&s, 0u, 0u, 200000u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_REJECTED, cs_session_open(&s, 78u, 5000000u, 100u));
    TEST_ASSERT_FALSE(s.open);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_session_open(&s, 77u, CS_SESSION_TIME_MAX_US + 1u, 100u));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_session_open(&s, 77u, 5000000u, 100u));
    TEST_ASSERT_TRUE(cs_session_station_now_us(&s, 1100u) == 5001000u);
}

static void test_command_older_than_the_bound_is_stale_and_a_fresh_one_moves_the_estimate_forward(void) {
    cs_session_t s;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_session_init(&s, 5u));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_session_open(&s, 5u, 10000000u, 0u)); /* station 10 s at local 0 */
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_session_take_command(&s, 10950000u, 1000000u, 200000u)); /* 50 ms old */
    TEST_ASSERT_EQUAL_INT(CS_ERR_REJECTED, cs_session_take_command(&s, 10790000u, 1000000u, 200000u));
    /* A command showing the station 30 ms further ahead (the opening was delayed) raises the estimate ... */
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_session_take_command(&s, 11030000u, 1000000u, 200000u));
    TEST_ASSERT_TRUE(cs_session_station_now_us(&s, 1000000u) == 11030000u);
    /* ... so a command held since then and released 0.21 s later is stale, though 0.18 s after the opening's view. */
    TEST_ASSERT_EQUAL_INT(CS_ERR_REJECTED, cs_session_take_command(&s, 11030000u, 1210000u, 200000u));
}

static void test_estimate_follows_a_slower_station_clock_within_the_drift_allowance(void) {
    cs_session_t s;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_session_init(&s, 5u));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_session_open(&s, 5u, 0u, 0u));
    /* The station's clock runs 500 ppm slow: an hour later its commands, 20 ms in flight, are still fresh. */
    uint64_t local = 0u;
    for (int i = 0; i < 72000; i++) { /* 20 Hz for an hour */
        local += 50000u;
        const uint64_t station = local - local / 2000u - 20000u;
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_session_take_command(&s, station, local, 200000u));
    }
    const uint64_t now = cs_session_station_now_us(&s, local);
    const uint64_t truth = local - local / 2000u;
    TEST_ASSERT_TRUE(now <= truth && truth - now < 30000u);
}

/* ---------- the link's session rules ---------- */

static void test_before_a_session_only_the_opening_and_heartbeats_are_taken(void) {
    mavlink_heartbeat_t hb;
    memset(&hb, 0, sizeof hb);
    tls_pack(&t, &t.plain, MAVLINK_MSG_ID_HEARTBEAT, &hb, sizeof hb);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    mavlink_param_set_t ps;
    memset(&ps, 0, sizeof ps);
    ps.target_system = ROBOT_ID;
    strncpy(ps.param_id, "VT_V_MAX", sizeof ps.param_id);
    ps.param_value = 0.1f;
    ps.param_type = MAV_PARAM_TYPE_REAL32;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_PARAM_SET, &ps, sizeof ps);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u)); /* correctly signed, so accepted by the codec ... */
    pack_velocity(1u, 0u);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    mavlink_command_long_t c;
    memset(&c, 0, sizeof c);
    c.target_system = ROBOT_ID;
    c.command = MAV_CMD_COMPONENT_ARM_DISARM;
    c.param1 = 1.0f;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_EQUAL_UINT32(3u, link.counters.no_session); /* ... and dropped by the link */
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 0.8f, cs_param(cs_robot_params(&robot), CS_PARAM_VT_V_MAX));
    TEST_ASSERT_EQUAL_INT(1, cs_link_service(&link, &robot, 0u, 0u)); /* only the CS_LINK_STATUS of boot */
    TEST_ASSERT_EQUAL_size_t(1u, tls_count(&t, MAVLINK_MSG_ID_CS_LINK_STATUS));
}

static void test_an_opening_quoting_another_boots_nonce_is_refused_and_counted(void) {
    t.station_time_us = 0u;
    tls_session_open(&t, &t.signer, ROBOT_ID, TLS_NONCE + 1u, 1u);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_FALSE(link.session.open);
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.no_session);
    tls_session_open(&t, &t.signer, 2u, TLS_NONCE, 1u); /* for robot 2 */
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_FALSE(link.session.open);
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.not_for_us);
}

static void test_a_recording_of_the_session_replayed_after_a_new_opening_is_refused_as_too_old(void) {
    uint8_t recording[6][CS_MAV_MAX_PACKET_LEN];
    size_t lengths[6];
    open_session(0u, 0u, 1u);
    memcpy(recording[0], t.packet, t.packet_len);
    lengths[0] = t.packet_len;
    for (size_t i = 1; i < 6u; i++) {
        pack_velocity((uint16_t)i, 50000u * i);
        memcpy(recording[i], t.packet, t.packet_len);
        lengths[i] = t.packet_len;
        TEST_ASSERT_EQUAL_INT(1, cs_link_radio_input(&link, &robot, t.packet, t.packet_len, 50000u * i));
    }
    TEST_ASSERT_EQUAL_UINT32(5u, link.counters.commands_accepted);
    /* The station stops and disarms, later re-opens (disarmed). The recording cannot arm or drive the robot:
       everything in it is older than the new opening. */
    mavlink_command_long_t c;
    memset(&c, 0, sizeof c);
    c.target_system = ROBOT_ID;
    c.command = MAV_CMD_COMPONENT_ARM_DISARM;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
    TEST_ASSERT_EQUAL_INT(1, deliver(400000u));
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    open_session(500000u, 500000u, 0u);
    const uint32_t before = link.rx.counters.too_old + link.rx.counters.replayed;
    for (size_t i = 0; i < 6u; i++) {
        TEST_ASSERT_EQUAL_INT(0, cs_link_radio_input(&link, &robot, recording[i], lengths[i], 600000u));
    }
    TEST_ASSERT_EQUAL_UINT32(before + 6u, link.rx.counters.too_old);
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    TEST_ASSERT_EQUAL_UINT32(5u, link.counters.commands_accepted);
}

static void test_arming_is_only_through_the_opening_and_it_is_acknowledged(void) {
    open_session(0u, 0u, 0u);
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    mavlink_command_long_t c;
    memset(&c, 0, sizeof c);
    c.target_system = ROBOT_ID;
    c.command = MAV_CMD_COMPONENT_ARM_DISARM;
    c.param1 = 1.0f;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_FALSE(cs_link_armed(&link));
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.arm_refused);
    open_session(0u, 0u, 1u);
    TEST_ASSERT_TRUE(cs_link_armed(&link));
    TEST_ASSERT_TRUE(link.session.openings == 2u);
}

static void test_stale_velocity_command_is_refused_counted_and_does_not_feed_the_watchdog(void) {
    open_session(30000000u, 1000000u, 1u); /* station 30 s at robot 1 s */
    pack_velocity(1u, 30050000u);
    TEST_ASSERT_EQUAL_INT(1, deliver(1100000u)); /* 50 ms old */
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.commands_accepted);
    const uint64_t fed = robot.cmd_us;
    pack_velocity(2u, 30100000u);
    TEST_ASSERT_EQUAL_INT(1, deliver(1400000u)); /* 300 ms old */
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.stale_commands);
    TEST_ASSERT_TRUE(robot.cmd_us == fed);
    TEST_ASSERT_EQUAL_UINT16(1u, link.cmd_seq);
    /* CMD_MAX_AGE is a parameter with a safe range. */
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_param_set(&robot, CS_PARAM_CMD_MAX_AGE, 0.5f));
    pack_velocity(3u, 30150000u);
    TEST_ASSERT_EQUAL_INT(1, deliver(1450000u)); /* 300 ms old, bound 0.5 s */
    TEST_ASSERT_EQUAL_UINT32(2u, link.counters.commands_accepted);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_robot_param_set(&robot, CS_PARAM_CMD_MAX_AGE, 2.0f));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_robot_param_set(&robot, CS_PARAM_CMD_MAX_AGE, 0.0f));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_robot_param_set(&robot, CS_PARAM_WD_TIMEOUT, 10.0f));
}

/* Station CAN frames of one command; the attacker interleaves a frame with a wrong sequence number after the first. */
static void test_can_hold_and_release_of_a_command_is_refused_as_stale(void) {
    cs_canfd_tx_t station_can;
    cs_canfd_frame_t frames[CS_CANFD_FRAMES_PER_PACKET];
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&station_can, TLS_STATION_SYSID));
    t.station_time_us = 0u;
    tls_session_open(&t, &t.signer, ROBOT_ID, TLS_NONCE, 1u);
    int n = cs_canfd_tx_segment(&station_can, CS_CANFD_PRIO_COMMAND, t.packet, t.packet_len, frames, 5u);
    for (int i = 0; i < n; i++) {
        (void)cs_link_can_input(&link, &robot, &frames[i], 0u); /* a count; the opening is checked */
    }
    TEST_ASSERT_TRUE(cs_link_armed(&link));
    cs_canfd_frame_t held[10][2];
    for (uint16_t k = 0; k < 10u; k++) {
        pack_velocity((uint16_t)(100u + k), 50000u * (k + 1u));
        n = cs_canfd_tx_segment(&station_can, CS_CANFD_PRIO_COMMAND, t.packet, t.packet_len, frames, 5u);
        TEST_ASSERT_EQUAL_INT(2, n); /* 71 bytes: two frames */
        const uint64_t now = 50000u * (k + 1u);
        TEST_ASSERT_EQUAL_INT(0, cs_link_can_input(&link, &robot, &frames[0], now));
        cs_canfd_frame_t bad = frames[1];
        bad.can_id = cs_canfd_make_id(CS_CANFD_PRIO_COMMAND, false, 1u, TLS_STATION_SYSID,
                                      (uint8_t)((bad.can_id & 0xFFu) + 7u)); /* a gap: the receiver drops the rest */
        TEST_ASSERT_EQUAL_INT(0, cs_link_can_input(&link, &robot, &bad, now));
        TEST_ASSERT_EQUAL_INT(0, cs_link_can_input(&link, &robot, &frames[1], now));
        held[k][0] = frames[0];
        held[k][1] = frames[1];
    }
    TEST_ASSERT_EQUAL_UINT32(0u, link.counters.commands_accepted);
    TEST_ASSERT_TRUE(link.can_rx.counters.lost >= 10u);
    /* One second later, the station silent, the attacker releases them in order: all complete, all stale. */
    int accepted = 0;
    for (size_t k = 0; k < 10u; k++) {
        accepted += cs_link_can_input(&link, &robot, &held[k][0], 1500000u);
        accepted += cs_link_can_input(&link, &robot, &held[k][1], 1500000u);
    }
    TEST_ASSERT_EQUAL_INT(10, accepted); /* good signatures, new timestamps ... */
    TEST_ASSERT_EQUAL_UINT32(10u, link.counters.stale_commands); /* ... and too old to act on */
    TEST_ASSERT_EQUAL_UINT32(0u, link.counters.commands_accepted);
    TEST_ASSERT_FALSE(robot.have_cmd);
    mavlink_cs_link_status_t st;
    cs_link_status_message(&link, &robot, 1500000u, &st);
    TEST_ASSERT_EQUAL_UINT32(10u, st.rx_stale);
    TEST_ASSERT_EQUAL_UINT32(link.can_rx.counters.lost, st.rx_can_gaps);
}

static void test_link_status_reports_the_nonce_the_session_and_every_drop_counter(void) {
    TEST_ASSERT_EQUAL_INT(1, cs_link_service(&link, &robot, 0u, 0u)); /* first service: CS_LINK_STATUS */
    mavlink_message_t msg;
    tls_last(&t, MAVLINK_MSG_ID_CS_LINK_STATUS, &msg);
    mavlink_cs_link_status_t st;
    mavlink_msg_cs_link_status_decode(&msg, &st);
    TEST_ASSERT_EQUAL_UINT32(TLS_NONCE, st.boot_nonce);
    TEST_ASSERT_TRUE(st.session_time_us == 0u);
    TEST_ASSERT_EQUAL_INT(0, cs_link_service(&link, &robot, 10000u, 0u)); /* not again until the heartbeat */
    const uint8_t fake[] = {0xFDu, 200u, 0x04u, 0u, 0u, 9u, 9u, 1u, 0u, 0u,    /* unknown incompat flag */
                            0xFDu, 40u, 0u, 0u, 0u, 9u, 9u, 0x55u, 0x55u, 0x55u, /* unknown id */
                            0xFDu, 200u, 0u, 0u, 0u, 9u, 9u, 0u, 0u, 0u};        /* HEARTBEAT is 9 bytes */
    (void)cs_link_radio_input(&link, &robot, fake, sizeof fake, 10000u); /* none accepted; counters tell */
    open_session(7000000u, 20000u, 1u);
    const uint64_t opening_ts = t.station_ts_10us;
    pack_velocity(1u, 6000000u);
    (void)deliver(30000u); /* a second old */
    TEST_ASSERT_TRUE(cs_link_service(&link, &robot, 30000u, 0u) >= 2); /* the ack and CS_LINK_STATUS */
    tls_last(&t, MAVLINK_MSG_ID_CS_LINK_STATUS, &msg);
    mavlink_msg_cs_link_status_decode(&msg, &st);
    TEST_ASSERT_TRUE(st.session_time_us == 7000000u && st.time_us == 30000u);
    TEST_ASSERT_EQUAL_UINT32(1u, st.rx_bad_flags);
    TEST_ASSERT_EQUAL_UINT32(1u, st.rx_unknown_msgid);
    TEST_ASSERT_EQUAL_UINT32(1u, st.rx_bad_length);
    TEST_ASSERT_EQUAL_UINT32(1u, st.rx_stale);
    /* After the opening the robot signs on the station's time base: the opening's timestamp plus 10 ms. */
    TEST_ASSERT_TRUE(cs_mav_signature_timestamp(&msg) >= opening_ts + 1000u);
}

static void test_a_signed_common_message_the_robot_has_no_use_for_is_ignored_not_a_crc_error(void) {
    open_session(0u, 0u, 0u);
    mavlink_attitude_t att;
    memset(&att, 0, sizeof att);
    att.roll = 0.5f;
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_ATTITUDE, &att, sizeof att);
    TEST_ASSERT_EQUAL_INT(1, deliver(0u));
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.ignored);
    TEST_ASSERT_EQUAL_UINT32(0u, link.rx.counters.crc_errors);
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_session_refuses_a_zero_nonce_and_another_boots_nonce);
    RUN_TEST(test_command_older_than_the_bound_is_stale_and_a_fresh_one_moves_the_estimate_forward);
    RUN_TEST(test_estimate_follows_a_slower_station_clock_within_the_drift_allowance);
    RUN_TEST(test_before_a_session_only_the_opening_and_heartbeats_are_taken);
    RUN_TEST(test_an_opening_quoting_another_boots_nonce_is_refused_and_counted);
    RUN_TEST(test_a_recording_of_the_session_replayed_after_a_new_opening_is_refused_as_too_old);
    RUN_TEST(test_arming_is_only_through_the_opening_and_it_is_acknowledged);
    RUN_TEST(test_stale_velocity_command_is_refused_counted_and_does_not_feed_the_watchdog);
    RUN_TEST(test_can_hold_and_release_of_a_command_is_refused_as_stale);
    RUN_TEST(test_link_status_reports_the_nonce_the_session_and_every_drop_counter);
    RUN_TEST(test_a_signed_common_message_the_robot_has_no_use_for_is_ignored_not_a_crc_error);
    return UNITY_END();
}
