/* Unity tests of the robot application in HIL lockstep: CS_HIL_SENSORS in, one tick, CS_HIL_ACTUATORS out with
   the link's transmit totals; telemetry and heartbeat rates; the command watchdog seen from the HIL (signed
   commands drive the motors, 500 ms of simulated time after the last one the duties are zero and failsafe is set,
   cleared when commands return); sensor fault without HIL data. A small wheel plant closes the loop. */
#include <math.h>
#include <string.h>

#include "app.h"
#include "test_link_support.h"
#include "unity.h"

#define STEP_US CS_CONTROL_PERIOD_US
#define HIL_SYSID ((uint8_t)CS_SYSTEM_ID_POSITIONING)

static tls_t t;
static cs_app_t app;
static cs_mav_tx_t hil_tx;
static uint8_t hil_buf[2u * CS_MAV_MAX_PACKET_LEN];
static size_t hil_len;

typedef struct {
    uint64_t time_us;
    float left_pos_counts;
    float right_pos_counts;
    uint32_t radio_total; /* bytes "written" to the robot's radio so far */
} plant_t;
static plant_t plant;

void setUp(void) {
    tls_init(&t);
    cs_app_config_t cfg;
    cs_app_config_default(&cfg);
    cfg.link.system_id = 1u;
    cfg.link.key = tls_key;
    cfg.link.boot_nonce = TLS_NONCE;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_app_init(&app, &cfg, &t.io));
    cs_mav_tx_cfg_t hc = {HIL_SYSID, 1u, 0u, 0u, NULL};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&hil_tx, &hc));
    memset(&plant, 0, sizeof plant);
    hil_len = 0;
}
void tearDown(void) {}

/* Appends one CS_HIL_SENSORS of the plant's present state to hil_buf. */
static void pack_sensors(bool finite) {
    mavlink_cs_hil_sensors_t m;
    memset(&m, 0, sizeof m);
    m.sim_time_us = plant.time_us;
    m.encoder_left_counts = (int32_t)plant.left_pos_counts;
    m.encoder_right_counts = (int32_t)plant.right_pos_counts;
    m.gyro_z_radps = finite ? 0.0f : INFINITY;
    m.compass_heading_rad = 0.0f;
    m.uwb_valid = (plant.time_us / STEP_US) % 10u == 0u ? 1u : 0u;
    m.radio_rx_bytes_total = plant.radio_total;
    int n = cs_mav_tx_pack(&hil_tx, MAVLINK_MSG_ID_CS_HIL_SENSORS, &m, sizeof m, 0u, hil_buf + hil_len,
                           sizeof hil_buf - hil_len);
    TEST_ASSERT_TRUE(n > 0);
    hil_len += (size_t)n;
}

/* One lockstep step as the port runs it; returns the decoded answer. */
static mavlink_cs_hil_actuators_t step(void) {
    pack_sensors(true);
    size_t used = 0;
    TEST_ASSERT_EQUAL_INT(1, cs_app_hil_input(&app, hil_buf, hil_len, &used));
    TEST_ASSERT_EQUAL_size_t(hil_len, used);
    hil_len = 0;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_app_tick(&app));
    uint8_t out[CS_MAV_MAX_PACKET_LEN];
    int n = cs_app_hil_actuators(&app, out, sizeof out);
    TEST_ASSERT_TRUE(n > 0);
    cs_mav_rx_t rx;
    cs_mav_parser_t parser;
    cs_mav_rx_cfg_t rc = {NULL, NULL, 0u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &rc));
    cs_mav_parser_reset(&parser);
    mavlink_message_t msg;
    size_t consumed = 0;
    TEST_ASSERT_EQUAL_INT(1, cs_mav_rx_bytes(&rx, &parser, out, (size_t)n, &consumed, &msg));
    TEST_ASSERT_EQUAL_UINT32(MAVLINK_MSG_ID_CS_HIL_ACTUATORS, msg.msgid);
    mavlink_cs_hil_actuators_t act;
    mavlink_msg_cs_hil_actuators_decode(&msg, &act);
    /* plant: wheel speed follows the duty at once, 12 rad/s at duty 1 */
    const float counts_per_step = 12.0f * CS_ENCODER_COUNTS_PER_WHEEL_REV / CS_TWO_PI_F * 0.01f;
    plant.left_pos_counts += act.left_duty * counts_per_step;
    plant.right_pos_counts += act.right_duty * counts_per_step;
    plant.time_us += STEP_US;
    return act;
}

static void station_send(uint32_t msgid, const void *payload, size_t len) {
    tls_pack(&t, &t.signer, msgid, payload, len);
    plant.radio_total += (uint32_t)t.packet_len;
    (void)cs_app_radio_input(&app, t.packet, t.packet_len); /* a count; the tests check the effect */
}

/* The station opens the robot's session, armed; its clock reads the simulated time. */
static void station_arm(void) {
    t.station_time_us = plant.time_us;
    tls_session_open(&t, &t.signer, 1u, TLS_NONCE, 1u);
    plant.radio_total += (uint32_t)t.packet_len;
    (void)cs_app_radio_input(&app, t.packet, t.packet_len); /* a count; the tests check the effect */
}

static void station_velocity(uint16_t seq, float vx) {
    mavlink_cs_velocity_broadcast_t cmd;
    tls_velocity(&cmd, seq, 0x7u, vx);
    cmd.station_time_us = plant.time_us;
    station_send(MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
}

static void test_sensor_message_starts_a_step_with_its_totals_and_stops_there(void) {
    plant.radio_total = 1234u;
    pack_sensors(true);
    size_t first = hil_len;
    plant.time_us = STEP_US;
    pack_sensors(true);
    size_t used = 0;
    TEST_ASSERT_EQUAL_INT(1, cs_app_hil_input(&app, hil_buf, hil_len, &used));
    TEST_ASSERT_EQUAL_size_t(first, used);
    uint32_t radio = 0;
    uint32_t can = 7;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_app_step_totals(&app, &radio, &can));
    TEST_ASSERT_EQUAL_UINT32(1234u, radio);
    TEST_ASSERT_EQUAL_UINT32(0u, can);
    /* the next message waits until this step's tick ran */
    TEST_ASSERT_EQUAL_INT(CS_ERR_STATE, cs_app_hil_input(&app, hil_buf + used, hil_len - used, &used));
    TEST_ASSERT_EQUAL_size_t(0u, used);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_app_tick(&app));
    TEST_ASSERT_EQUAL_INT(CS_ERR_STATE, cs_app_step_totals(&app, &radio, &can));
    TEST_ASSERT_EQUAL_INT(1, cs_app_hil_input(&app, hil_buf + first, hil_len - first, &used));
    TEST_ASSERT_EQUAL_UINT64(STEP_US, app.hh.time_us);
}

static void test_actuators_answer_carries_time_and_the_bytes_the_robot_wrote(void) {
    plant.time_us = 50000u;
    mavlink_cs_hil_actuators_t act = step();
    TEST_ASSERT_EQUAL_UINT64(50000u, act.sim_time_us);
    TEST_ASSERT_TRUE(t.radio_len > 0u); /* first tick: telemetry and heartbeat */
    TEST_ASSERT_EQUAL_UINT32((uint32_t)t.radio_len, act.radio_tx_bytes_total);
    TEST_ASSERT_EQUAL_UINT32(0u, act.can_tx_frames_total);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 0.0f, act.left_duty);
    TEST_ASSERT_EQUAL_HEX16(CS_ROBOT_STATUS_FAILSAFE, act.status & CS_ROBOT_STATUS_FAILSAFE);
}

static void count_one_second(size_t *states, size_t *beats) {
    *states = 0;
    *beats = 0;
    for (int i = 0; i < 100; i++) {
        (void)step(); /* only the output is counted */
        *states += tls_count(&t, MAVLINK_MSG_ID_CS_ROBOT_STATE);
        *beats += tls_count(&t, MAVLINK_MSG_ID_HEARTBEAT);
        t.radio_len = 0; /* each step's output counted once */
    }
}

static void test_one_second_of_steps_sends_ten_states_by_default_and_one_heartbeat(void) {
    size_t states = 0;
    size_t beats = 0;
    count_one_second(&states, &beats);
    TEST_ASSERT_EQUAL_size_t(10u, states);
    TEST_ASSERT_EQUAL_size_t(1u, beats);
    TEST_ASSERT_EQUAL_UINT32(100u, app.counters.ticks);
}

static void test_telemetry_rate_follows_the_telem_hz_parameter(void) {
    int index = cs_params_find("TELEM_HZ");
    TEST_ASSERT_TRUE(index >= 0);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_param_set(&app.robot, (size_t)index, 20.0f));
    size_t states = 0;
    size_t beats = 0;
    count_one_second(&states, &beats);
    TEST_ASSERT_EQUAL_size_t(20u, states);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_param_set(&app.robot, (size_t)index, 3.0f)); /* 33 ticks: 3.03 Hz */
    (void)step(); /* let the present period end */
    t.radio_len = 0;
    count_one_second(&states, &beats);
    TEST_ASSERT_TRUE(states == 3u || states == 4u);
}

static void test_signed_commands_drive_and_the_watchdog_stops_500_ms_after_the_last(void) {
    station_arm();
    mavlink_cs_hil_actuators_t act = step();
    TEST_ASSERT_EQUAL_HEX16(CS_ROBOT_STATUS_ARMED, act.status & CS_ROBOT_STATUS_ARMED);
    uint64_t last_cmd_us = 0;
    for (uint16_t i = 0; i < 30u; i++) { /* 20 Hz commands for 1.5 s */
        if (i % 5u == 0u) {
            station_velocity(i, 0.3f);
            last_cmd_us = plant.time_us;
        }
        act = step();
    }
    TEST_ASSERT_TRUE(act.left_duty > 0.05f);
    TEST_ASSERT_TRUE(act.right_duty > 0.05f);
    TEST_ASSERT_EQUAL_HEX16(0u, act.status & CS_ROBOT_STATUS_FAILSAFE);
    while (plant.time_us < last_cmd_us + 490000u) {
        act = step();
        TEST_ASSERT_EQUAL_HEX16(0u, act.status & CS_ROBOT_STATUS_FAILSAFE);
    }
    act = step(); /* 500 ms after the last command */
    TEST_ASSERT_EQUAL_HEX16(CS_ROBOT_STATUS_FAILSAFE, act.status & CS_ROBOT_STATUS_FAILSAFE);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 0.0f, act.left_duty);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 0.0f, act.right_duty);
    station_velocity(100u, 0.3f);
    act = step();
    TEST_ASSERT_EQUAL_HEX16(0u, act.status & CS_ROBOT_STATUS_FAILSAFE);
    TEST_ASSERT_TRUE(act.left_duty > 0.0f);
}

static void test_without_hil_data_the_robot_reports_sensor_fault_with_motors_at_zero(void) {
    station_arm();
    cs_app_set_time(&app, 10000u);
    station_velocity(1u, 0.3f);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_app_tick(&app));
    TEST_ASSERT_EQUAL_HEX32(CS_ROBOT_FLAG_SENSOR_FAULT, app.robot.status.flags & CS_ROBOT_FLAG_SENSOR_FAULT);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 0.0f, app.hh.left_duty);
    mavlink_message_t msg;
    tls_last(&t, MAVLINK_MSG_ID_CS_ROBOT_STATE, &msg);
    TEST_ASSERT_EQUAL_HEX16(CS_ROBOT_STATUS_SENSOR_FAULT,
                            mavlink_msg_cs_robot_state_get_status(&msg) & CS_ROBOT_STATUS_SENSOR_FAULT);
}

static void test_bad_sensor_message_still_makes_a_step_and_other_messages_are_ignored(void) {
    mavlink_heartbeat_t hb;
    memset(&hb, 0, sizeof hb);
    int n = cs_mav_tx_pack(&hil_tx, MAVLINK_MSG_ID_HEARTBEAT, &hb, sizeof hb, 0u, hil_buf, sizeof hil_buf);
    TEST_ASSERT_TRUE(n > 0);
    hil_len = (size_t)n;
    plant.time_us = 20000u;
    pack_sensors(false);
    size_t used = 0;
    TEST_ASSERT_EQUAL_INT(1, cs_app_hil_input(&app, hil_buf, hil_len, &used));
    TEST_ASSERT_EQUAL_UINT32(1u, app.counters.hil_other);
    TEST_ASSERT_EQUAL_UINT32(1u, app.counters.sensors_rejected);
    TEST_ASSERT_EQUAL_UINT64(0u, app.hh.time_us); /* refused readings: time stays */
    TEST_ASSERT_EQUAL_UINT64(0u, app.lockstep.time_us);
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_sensor_message_starts_a_step_with_its_totals_and_stops_there);
    RUN_TEST(test_actuators_answer_carries_time_and_the_bytes_the_robot_wrote);
    RUN_TEST(test_one_second_of_steps_sends_ten_states_by_default_and_one_heartbeat);
    RUN_TEST(test_telemetry_rate_follows_the_telem_hz_parameter);
    RUN_TEST(test_signed_commands_drive_and_the_watchdog_stops_500_ms_after_the_last);
    RUN_TEST(test_without_hil_data_the_robot_reports_sensor_fault_with_motors_at_zero);
    RUN_TEST(test_bad_sensor_message_still_makes_a_step_and_other_messages_are_ignored);
    return UNITY_END();
}
