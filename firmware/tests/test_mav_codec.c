/// mav_codec: signing policy, replay table, timestamps and argument checks (byte-exactness: test_vectors.c).
#include <string.h>

#include "mav_codec.h"
#include "unity.h"

static const uint8_t KEY[CS_MAV_KEY_LEN] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16,
                                            17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32};
static uint8_t buf[CS_MAV_MAX_PACKET_LEN];
static cs_mav_rx_t rx;
static cs_mav_parser_t parser;
static mavlink_message_t msg;

void setUp(void) {
    const cs_mav_rx_cfg_t cfg = {KEY, NULL, 0u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &cfg));
    cs_mav_parser_reset(&parser);
}
void tearDown(void) {}

static int pack_actuators(cs_mav_tx_t *tx, uint64_t sim_time_us, uint64_t ts_10us) {
    mavlink_cs_hil_actuators_t a;
    memset(&a, 0, sizeof(a));
    a.sim_time_us = sim_time_us;
    a.left_duty = 0.5f;
    a.right_duty = -0.25f;
    return cs_mav_tx_pack(tx, MAVLINK_MSG_ID_CS_HIL_ACTUATORS, &a, sizeof(a), ts_10us, buf, sizeof(buf));
}

static int feed_all(size_t length) {
    int accepted = 0;
    for (size_t i = 0; i < length; i++) {
        accepted += cs_mav_rx_byte(&rx, &parser, buf[i], &msg);
    }
    return accepted;
}

static void init_tx(cs_mav_tx_t *tx, uint8_t sysid, uint8_t link_id, const uint8_t *key) {
    const cs_mav_tx_cfg_t cfg = {sysid, 1u, link_id, 0u, key};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(tx, &cfg));
}

static void test_signed_round_trip_decodes_the_fields(void) {
    cs_mav_tx_t tx;
    init_tx(&tx, 2u, 0u, KEY);
    const int n = pack_actuators(&tx, 777u, 1000u);
    TEST_ASSERT_TRUE(n > 0);
    TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)n));
    mavlink_cs_hil_actuators_t out;
    mavlink_msg_cs_hil_actuators_decode(&msg, &out);
    TEST_ASSERT_TRUE(out.sim_time_us == 777u);  /* no 64-bit asserts: Unity may lack them on the M4 */
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 0.5f, out.left_duty);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, -0.25f, out.right_duty);
    TEST_ASSERT_EQUAL_UINT8(2u, msg.sysid);
}

static void test_repeated_timestamps_are_raised_so_every_packet_is_accepted(void) {
    cs_mav_tx_t tx;
    init_tx(&tx, 2u, 0u, KEY);
    for (uint64_t i = 0; i < 5u; i++) {
        const int n = pack_actuators(&tx, i, 50u);  // same caller timestamp every time
        TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)n));
    }
    TEST_ASSERT_EQUAL_UINT32(5u, rx.counters.accepted);
    TEST_ASSERT_EQUAL_UINT32(0u, rx.counters.replayed);
    TEST_ASSERT_TRUE(tx.last_timestamp_10us == 54u);
}

static void test_older_timestamp_on_the_same_stream_is_a_replay_but_another_link_id_is_not(void) {
    cs_mav_tx_t tx;
    init_tx(&tx, 2u, 0u, KEY);
    TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)pack_actuators(&tx, 1u, 1000u)));
    init_tx(&tx, 2u, 0u, KEY);  // a restarted sender whose clock went back
    TEST_ASSERT_EQUAL_INT(0, feed_all((size_t)pack_actuators(&tx, 2u, 999u)));
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.replayed);
    init_tx(&tx, 2u, 7u, KEY);  // same system, other link id: its own stream
    TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)pack_actuators(&tx, 3u, 10u)));
}

static void test_new_stream_far_behind_the_newest_timestamp_is_refused_when_a_window_is_set(void) {
    const cs_mav_rx_cfg_t cfg = {KEY, NULL, 0u, 6000000u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &cfg));
    cs_mav_tx_t tx;
    init_tx(&tx, 2u, 0u, KEY);
    TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)pack_actuators(&tx, 1u, 10000000u)));
    init_tx(&tx, 3u, 0u, KEY);
    TEST_ASSERT_EQUAL_INT(0, feed_all((size_t)pack_actuators(&tx, 1u, 3999999u)));
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.replayed);
    TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)pack_actuators(&tx, 1u, 4000000u)));
}

static void test_stream_table_full_refuses_new_streams_and_keeps_known_ones(void) {
    cs_mav_tx_t tx;
    for (uint8_t s = 0; s < CS_MAV_MAX_STREAMS; s++) {
        init_tx(&tx, (uint8_t)(10u + s), 0u, KEY);
        TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)pack_actuators(&tx, 1u, 100u)));
    }
    init_tx(&tx, 200u, 0u, KEY);
    TEST_ASSERT_EQUAL_INT(0, feed_all((size_t)pack_actuators(&tx, 1u, 100u)));
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.streams_full);
    init_tx(&tx, 10u, 0u, KEY);
    TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)pack_actuators(&tx, 1u, 101u)));
}

static void test_unsigned_policy_list_and_signing_off(void) {
    cs_mav_tx_t tx;
    init_tx(&tx, 2u, 0u, NULL);
    const int n = pack_actuators(&tx, 1u, 0u);
    TEST_ASSERT_EQUAL_INT(0, feed_all((size_t)n));
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.unsigned_rejected);
    const uint32_t allowed[] = {MAVLINK_MSG_ID_HEARTBEAT, MAVLINK_MSG_ID_CS_HIL_ACTUATORS};
    cs_mav_rx_cfg_t cfg = {KEY, allowed, 2u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &cfg));
    TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)n));
    cfg.key = NULL;  // signing off: unsigned and signed (unchecked) both accepted
    cfg.unsigned_count = 0u;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &cfg));
    TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)n));
    uint8_t other[CS_MAV_KEY_LEN];
    memset(other, 0xA5, sizeof(other));
    init_tx(&tx, 2u, 0u, other);
    TEST_ASSERT_EQUAL_INT(1, feed_all((size_t)pack_actuators(&tx, 1u, 5u)));
}

static void test_pack_rejects_bad_arguments_and_changes_nothing(void) {
    cs_mav_tx_t tx;
    init_tx(&tx, 2u, 0u, KEY);
    mavlink_cs_hil_actuators_t a;
    memset(&a, 0, sizeof(a));
    TEST_ASSERT_EQUAL_INT(CS_ERR_NOT_FOUND, cs_mav_tx_pack(&tx, 41999u, &a, sizeof(a), 1u, buf, sizeof(buf)));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_mav_tx_pack(&tx, MAVLINK_MSG_ID_CS_HIL_ACTUATORS, &a, 100u, 1u, buf,
                                                          sizeof(buf)));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_mav_tx_pack(&tx, MAVLINK_MSG_ID_CS_HIL_ACTUATORS, &a, sizeof(a),
                                                          CS_MAV_TIMESTAMP_MAX + 1u, buf, sizeof(buf)));
    TEST_ASSERT_EQUAL_INT(CS_ERR_CAPACITY, cs_mav_tx_pack(&tx, MAVLINK_MSG_ID_CS_HIL_ACTUATORS, &a, sizeof(a), 1u,
                                                          buf, 20u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_mav_tx_pack(NULL, 0u, &a, 1u, 1u, buf, sizeof(buf)));
    TEST_ASSERT_EQUAL_UINT8(0u, tx.status.current_tx_seq);
    TEST_ASSERT_FALSE(tx.any_sent);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_mav_rx_byte(NULL, &parser, 0u, &msg));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_mav_rx_init(&rx, NULL));
    const cs_mav_rx_cfg_t too_many = {KEY, NULL, CS_MAV_MAX_UNSIGNED_IDS + 1u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_mav_rx_init(&rx, &too_many));
}

static void test_rx_bytes_stops_after_the_first_accepted_packet(void) {
    cs_mav_tx_t tx;
    init_tx(&tx, 2u, 0u, KEY);
    uint8_t two[2u * CS_MAV_MAX_PACKET_LEN];
    const int n1 = pack_actuators(&tx, 1u, 10u);
    memcpy(two, buf, (size_t)n1);
    const int n2 = pack_actuators(&tx, 2u, 11u);
    memcpy(two + n1, buf, (size_t)n2);
    size_t used = 0u;
    TEST_ASSERT_EQUAL_INT(1, cs_mav_rx_bytes(&rx, &parser, two, (size_t)(n1 + n2), &used, &msg));
    TEST_ASSERT_EQUAL_size_t((size_t)n1, used);
    size_t used2 = 0u;
    TEST_ASSERT_EQUAL_INT(1, cs_mav_rx_bytes(&rx, &parser, two + used, (size_t)(n1 + n2) - used, &used2, &msg));
    TEST_ASSERT_EQUAL_size_t((size_t)n2, used2);
    TEST_ASSERT_EQUAL_UINT8(1u, msg.seq);
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_signed_round_trip_decodes_the_fields);
    RUN_TEST(test_repeated_timestamps_are_raised_so_every_packet_is_accepted);
    RUN_TEST(test_older_timestamp_on_the_same_stream_is_a_replay_but_another_link_id_is_not);
    RUN_TEST(test_new_stream_far_behind_the_newest_timestamp_is_refused_when_a_window_is_set);
    RUN_TEST(test_stream_table_full_refuses_new_streams_and_keeps_known_ones);
    RUN_TEST(test_unsigned_policy_list_and_signing_off);
    RUN_TEST(test_pack_rejects_bad_arguments_and_changes_nothing);
    RUN_TEST(test_rx_bytes_stops_after_the_first_accepted_packet);
    return UNITY_END();
}
