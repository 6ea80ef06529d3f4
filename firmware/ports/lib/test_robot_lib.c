/* Unity tests of the firmware library's in-memory port (robot_lib.h): its options, one step's answer and outputs,
   the same bytes as cs_app_step on a plain port, a step that waits for bytes the totals promise, CAN datagrams in
   and out, two robots in one process that do not touch each other, and a restart with a new boot nonce. */
#include <string.h>

#include "robot_lib.h"
/* The link tests' station and port; this file uses a part of them. */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#include "test_link_support.h"
#pragma GCC diagnostic pop
#include "unity.h"

#define STEP_US CS_CONTROL_PERIOD_US

static tls_t t;
static cs_mav_tx_t hil_tx;
static cs_lib_robot_t robot_a;
static cs_lib_robot_t robot_b;
static uint8_t hil[128];
static size_t hil_length;

static cs_lib_options_t options(bool can) {
    cs_lib_options_t o = {.robot_id = 1u, .key = tls_key, .use_radio = !can, .use_can = can,
                          .sign_base_10us = 12345u, .boot_nonce = TLS_NONCE};
    return o;
}

void setUp(void) {
    tls_init(&t);
    const cs_mav_tx_cfg_t hc = {CS_SYSTEM_ID_POSITIONING, CS_COMPONENT_ID_POSITIONING, 0u, 0u, NULL};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&hil_tx, &hc));
    const cs_lib_options_t o = options(false);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_lib_robot_init(&robot_a, &o));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_lib_robot_init(&robot_b, &o));
}
void tearDown(void) {}

/* The HIL's CS_HIL_SENSORS for time_us with the given totals into hil[] (the next one replaces it). */
static void sensors_frame(uint64_t time_us, uint32_t radio_total, uint32_t can_total) {
    mavlink_cs_hil_sensors_t m;
    memset(&m, 0, sizeof m);
    m.sim_time_us = time_us;
    m.encoder_left_counts = (int32_t)(time_us / 1000u);
    m.gyro_z_radps = 0.01f;
    m.radio_rx_bytes_total = radio_total;
    m.can_rx_frames_total = can_total;
    const int n = cs_mav_tx_pack(&hil_tx, MAVLINK_MSG_ID_CS_HIL_SENSORS, &m, sizeof m, 0u, hil, sizeof hil);
    TEST_ASSERT_TRUE(n > 0);
    hil_length = (size_t)n;
}

static mavlink_cs_hil_actuators_t answer_of(const cs_lib_robot_t *r) {
    cs_mav_rx_t rx;
    cs_mav_parser_t parser;
    cs_mav_rx_cfg_t rc;
    memset(&rc, 0, sizeof rc); /* unsigned, no window: the HIL link */
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &rc));
    cs_mav_parser_reset(&parser);
    mavlink_message_t msg;
    size_t used = 0u;
    TEST_ASSERT_EQUAL_INT(1, cs_mav_rx_bytes(&rx, &parser, r->answer, r->answer_length, &used, &msg));
    TEST_ASSERT_EQUAL_UINT32(MAVLINK_MSG_ID_CS_HIL_ACTUATORS, msg.msgid);
    mavlink_cs_hil_actuators_t a;
    mavlink_msg_cs_hil_actuators_decode(&msg, &a);
    return a;
}

static void test_options_are_checked(void) {
    cs_lib_options_t o = options(false);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_lib_robot_init(NULL, &o));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_lib_robot_init(&robot_a, NULL));
    o.boot_nonce = 0u;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_lib_robot_init(&robot_a, &o));
    o = options(false);
    o.use_radio = false;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_lib_robot_init(&robot_a, &o));
    o = options(false);
    o.robot_id = 0u;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_lib_robot_init(&robot_a, &o));
    TEST_ASSERT_EQUAL_size_t(sizeof(cs_lib_robot_t), cs_lib_robot_sizeof());
    TEST_ASSERT_EQUAL_INT(CS_LIB_ABI_VERSION, cs_lib_abi_version());
}

static void test_a_step_answers_for_its_time_with_the_radio_total_of_what_it_wrote(void) {
    sensors_frame(0u, 0u, 0u);
    TEST_ASSERT_EQUAL_INT(1, cs_lib_robot_step(&robot_a, hil, hil_length, NULL, 0u, NULL, NULL, 0u));
    const mavlink_cs_hil_actuators_t a = answer_of(&robot_a);
    TEST_ASSERT_EQUAL_UINT64(0u, a.sim_time_us);
    TEST_ASSERT_TRUE(robot_a.radio_out_length > 0u); /* the first service's CS_LINK_STATUS and HEARTBEAT */
    TEST_ASSERT_EQUAL_UINT32((uint32_t)robot_a.radio_out_length, a.radio_tx_bytes_total);
    const size_t first = robot_a.radio_out_length;
    sensors_frame(STEP_US, 0u, 0u);
    TEST_ASSERT_EQUAL_INT(1, cs_lib_robot_step(&robot_a, hil, hil_length, NULL, 0u, NULL, NULL, 0u));
    const mavlink_cs_hil_actuators_t b = answer_of(&robot_a);
    TEST_ASSERT_EQUAL_UINT64(STEP_US, b.sim_time_us);
    TEST_ASSERT_EQUAL_UINT32((uint32_t)(first + robot_a.radio_out_length), b.radio_tx_bytes_total);
    TEST_ASSERT_EQUAL_UINT32(2u, robot_a.app.counters.ticks);
}

/* A plain cs_app_step port over the same bytes, for comparison. */
typedef struct {
    const uint8_t *hil;
    size_t hil_length, hil_offset;
    const uint8_t *radio;
    size_t radio_length, radio_offset;
    uint8_t answer[64];
    size_t answer_length;
} plain_t;

static int plain_hil_read(void *user, uint8_t *buffer, size_t capacity) {
    plain_t *p = user;
    const size_t n = p->hil_length - p->hil_offset < capacity ? p->hil_length - p->hil_offset : capacity;
    memcpy(buffer, p->hil + p->hil_offset, n);
    p->hil_offset += n;
    return (int)n;
}

static int plain_radio_read(void *user, uint8_t *buffer, size_t capacity) {
    plain_t *p = user;
    const size_t n = p->radio_length - p->radio_offset < capacity ? p->radio_length - p->radio_offset : capacity;
    memcpy(buffer, p->radio + p->radio_offset, n);
    p->radio_offset += n;
    return (int)n;
}

static int plain_hil_write(void *user, const uint8_t *bytes, size_t length) {
    plain_t *p = user;
    memcpy(p->answer, bytes, length);
    p->answer_length = length;
    return (int)length;
}

static void test_the_library_writes_the_bytes_of_cs_app_step_on_any_port(void) {
    cs_app_t app;
    cs_app_config_t cfg;
    cs_app_config_default(&cfg);
    cfg.link.key = tls_key;
    cfg.link.boot_nonce = TLS_NONCE;
    cfg.link.timestamp_base_10us = 12345u;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_app_init(&app, &cfg, &t.io));
    t.station_time_us = 0u;
    tls_session_open(&t, &t.signer, 1u, TLS_NONCE, 1u);
    uint8_t opening[CS_MAV_MAX_PACKET_LEN];
    const size_t opening_length = t.packet_len;
    memcpy(opening, t.packet, opening_length);
    uint32_t total = 0u;
    size_t plain_out = 0u;
    for (uint32_t k = 0; k < 30u; k++) {
        const bool carries = k == 3u;
        total += carries ? (uint32_t)opening_length : 0u;
        sensors_frame((uint64_t)k * STEP_US, total, 0u);
        plain_t p = {hil, hil_length, 0u, opening, carries ? opening_length : 0u, 0u, {0}, 0u};
        const cs_app_port_t port = {.user = &p, .hil_read = plain_hil_read, .hil_write = plain_hil_write,
                                    .radio_read = plain_radio_read, .can_read = NULL,
                                    .tick_begin = NULL, .tick_end = NULL};
        TEST_ASSERT_EQUAL_INT(1, cs_app_step(&app, &port));
        TEST_ASSERT_EQUAL_INT(1, cs_lib_robot_step(&robot_a, hil, hil_length, opening,
                                                   carries ? opening_length : 0u, NULL, NULL, 0u));
        TEST_ASSERT_EQUAL_size_t(p.answer_length, robot_a.answer_length);
        TEST_ASSERT_EQUAL_MEMORY(p.answer, robot_a.answer, p.answer_length);
        TEST_ASSERT_EQUAL_size_t(t.radio_len - plain_out, robot_a.radio_out_length);
        if (robot_a.radio_out_length > 0u) { /* Unity refuses to compare zero bytes */
            TEST_ASSERT_EQUAL_MEMORY(t.radio + plain_out, robot_a.radio_out, robot_a.radio_out_length);
        }
        plain_out = t.radio_len;
    }
    TEST_ASSERT_TRUE(cs_link_armed(&robot_a.app.link)); /* the opening armed both */
    TEST_ASSERT_TRUE(cs_link_armed(&app.link));
}

static void test_a_step_short_of_its_radio_total_fails_and_resumes_with_the_rest(void) {
    t.station_time_us = 0u;
    tls_session_open(&t, &t.signer, 1u, TLS_NONCE, 1u);
    sensors_frame(0u, (uint32_t)t.packet_len, 0u);
    TEST_ASSERT_EQUAL_INT(CS_ERR_PROTOCOL, cs_lib_robot_step(&robot_a, hil, hil_length, t.packet, 5u, NULL, NULL,
                                                             0u));
    TEST_ASSERT_TRUE(robot_a.app.lockstep.pending);
    TEST_ASSERT_EQUAL_size_t(5u, cs_lib_robot_radio_taken(&robot_a));
    TEST_ASSERT_EQUAL_INT(1, cs_lib_robot_step(&robot_a, NULL, 0u, t.packet + 5, t.packet_len - 5u, NULL, NULL, 0u));
    TEST_ASSERT_TRUE(cs_link_armed(&robot_a.app.link));
    TEST_ASSERT_EQUAL_UINT64(0u, answer_of(&robot_a).sim_time_us);
}

static void test_can_datagrams_go_in_and_out_as_linux_frames(void) {
    const cs_lib_options_t o = options(true);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_lib_robot_init(&robot_a, &o));
    uint8_t bad[CS_CANFD_LINUX_BYTES] = {0};
    const uint8_t lengths[1] = {20u}; /* neither 16 nor 72 bytes: malformed, yet counted toward the total */
    sensors_frame(0u, 0u, 1u);
    TEST_ASSERT_EQUAL_INT(1, cs_lib_robot_step(&robot_a, hil, hil_length, NULL, 0u, bad, lengths, 1u));
    TEST_ASSERT_EQUAL_UINT32(1u, robot_a.app.lockstep.can_rx_malformed);
    const mavlink_cs_hil_actuators_t a = answer_of(&robot_a);
    TEST_ASSERT_TRUE(robot_a.can_out_count > 0u);
    TEST_ASSERT_EQUAL_UINT32((uint32_t)robot_a.can_out_count, a.can_tx_frames_total);
    TEST_ASSERT_EQUAL_size_t(0u, robot_a.radio_out_length);
    cs_canfd_frame_t frame;
    TEST_ASSERT_EQUAL_INT(1, cs_canfd_frame_from_linux(robot_a.can_out[0], CS_CANFD_LINUX_BYTES, &frame));
    TEST_ASSERT_TRUE((frame.can_id & CS_CAN_EFF_FLAG) != 0u);
    TEST_ASSERT_EQUAL_HEX8(CS_CANFD_FDF | CS_CANFD_BRS, frame.flags);
}

static void test_two_robots_in_one_process_keep_apart(void) {
    for (uint32_t k = 0; k < 20u; k++) {
        sensors_frame((uint64_t)k * STEP_US, 0u, 0u);
        TEST_ASSERT_EQUAL_INT(1, cs_lib_robot_step(&robot_a, hil, hil_length, NULL, 0u, NULL, NULL, 0u));
        if (k % 2u == 0u) { /* b steps half as often */
            sensors_frame((uint64_t)k / 2u * STEP_US, 0u, 0u);
            TEST_ASSERT_EQUAL_INT(1, cs_lib_robot_step(&robot_b, hil, hil_length, NULL, 0u, NULL, NULL, 0u));
        }
    }
    TEST_ASSERT_EQUAL_UINT32(20u, robot_a.app.counters.ticks);
    TEST_ASSERT_EQUAL_UINT32(10u, robot_b.app.counters.ticks);
    TEST_ASSERT_EQUAL_UINT64(19u * STEP_US, robot_a.app.lockstep.time_us);
    TEST_ASSERT_EQUAL_UINT64(9u * STEP_US, robot_b.app.lockstep.time_us);
}

static void test_a_restart_is_a_new_boot_with_its_own_nonce(void) {
    sensors_frame(0u, 0u, 0u);
    TEST_ASSERT_EQUAL_INT(1, cs_lib_robot_step(&robot_a, hil, hil_length, NULL, 0u, NULL, NULL, 0u));
    cs_lib_options_t o = options(false);
    o.boot_nonce = TLS_NONCE + 1u;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_lib_robot_init(&robot_a, &o));
    TEST_ASSERT_EQUAL_UINT32(0u, robot_a.app.counters.ticks);
    TEST_ASSERT_EQUAL_UINT32(TLS_NONCE + 1u, robot_a.app.link.cfg.boot_nonce);
    TEST_ASSERT_FALSE(cs_link_armed(&robot_a.app.link));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_options_are_checked);
    RUN_TEST(test_a_step_answers_for_its_time_with_the_radio_total_of_what_it_wrote);
    RUN_TEST(test_the_library_writes_the_bytes_of_cs_app_step_on_any_port);
    RUN_TEST(test_a_step_short_of_its_radio_total_fails_and_resumes_with_the_rest);
    RUN_TEST(test_can_datagrams_go_in_and_out_as_linux_frames);
    RUN_TEST(test_two_robots_in_one_process_keep_apart);
    RUN_TEST(test_a_restart_is_a_new_boot_with_its_own_nonce);
    return UNITY_END();
}
