/* Hostile values in every field of the messages a robot obeys (CS_VELOCITY_BROADCAST, CS_OBSTACLE, PARAM_SET,
   COMMAND_LONG), correctly signed so that only the content checks stand between them and the robot: each is refused,
   counted, and nothing moves unexpectedly (the robot keeps its last good command, list, parameters and arm state;
   its motor duties stay finite and within [-1, 1]). Also: unsigned and wrongly signed versions of valid messages of
   every kind change nothing, and the regressions the fuzzers found (firmware/fuzz/). */
#include <math.h>
#include <string.h>

#include "link.h"
#include "test_link_support.h"
#include "unity.h"

#define ROBOT_ID 1u

static tls_t t;
static cs_link_t link;
static cs_robot_t robot;
static uint64_t now_us;
static float duty_l, duty_r;

/* A robot standing still: constant encoders, no rotation, compass east, UWB fixes at the origin. */
static uint64_t sim_time_us(void *user) {
    (void)user;
    return now_us;
}
static void sim_motors_set(void *user, float left, float right) {
    (void)user;
    duty_l = left;
    duty_r = right;
}
static int sim_encoders_read(void *user, int32_t *left, int32_t *right) {
    (void)user;
    *left = 0;
    *right = 0;
    return CS_OK;
}
static int sim_zero_read(void *user, float *value) {
    (void)user;
    *value = 0.0f;
    return CS_OK;
}
static int sim_uwb_read(void *user, float *x, float *y) {
    (void)user;
    *x = 0.0f;
    *y = 0.0f;
    return 1;
}

void setUp(void) {
    tls_init(&t);
    t.io.time_us = sim_time_us;
    t.io.motors_set = sim_motors_set;
    t.io.encoders_read = sim_encoders_read;
    t.io.gyro_read = sim_zero_read;
    t.io.compass_read = sim_zero_read;
    t.io.uwb_read = sim_uwb_read;
    cs_robot_config_t rc;
    cs_robot_config_default(&rc);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_init(&robot, &rc));
    const cs_link_config_t cfg = {.system_id = ROBOT_ID, .key = tls_key, .link_id = 0u, .timestamp_base_10us = 0u,
                                  .boot_nonce = TLS_NONCE, .use_radio = true, .use_can = false};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_link_init(&link, &cfg, &t.io));
    now_us = 1000000u;
    /* The station's clock reads the robot's (both 1 s); the session opens disarmed. */
    t.station_time_us = now_us;
    tls_session_open(&t, &t.signer, ROBOT_ID, TLS_NONCE, 0u);
    TEST_ASSERT_EQUAL_INT(1, cs_link_radio_input(&link, &robot, t.packet, t.packet_len, now_us));
    (void)cs_link_service(&link, &robot, now_us, 0u); /* its ack and CS_LINK_STATUS, forgotten */
    t.radio_len = 0u;
}
void tearDown(void) {}

static int deliver(void) {
    return cs_link_radio_input(&link, &robot, t.packet, t.packet_len, now_us);
}

static void send_signed(uint32_t msgid, const void *payload, size_t len) {
    tls_pack(&t, &t.signer, msgid, payload, len);
    TEST_ASSERT_EQUAL_INT_MESSAGE(1, deliver(), "a correctly signed packet must pass the signature check");
}

static void command_long(mavlink_command_long_t *c, uint16_t command, float p1, float p2) {
    memset(c, 0, sizeof(*c));
    c->target_system = ROBOT_ID;
    c->target_component = 1u;
    c->command = command;
    c->param1 = p1;
    c->param2 = p2;
}

static void arm(void) {
    t.station_time_us = now_us;
    tls_session_open(&t, &t.signer, ROBOT_ID, TLS_NONCE, 1u);
    TEST_ASSERT_EQUAL_INT(1, deliver());
    TEST_ASSERT_TRUE(cs_link_armed(&link));
}

/* A fresh broadcast to the robots of mask with this robot's slot at (vx, vy) mm/s. */
static void velocity_mmps(int16_t vx, int16_t vy, uint32_t mask) {
    mavlink_cs_velocity_broadcast_t cmd;
    tls_velocity(&cmd, 7u, mask, 0.0f);
    cmd.station_time_us = now_us; /* fresh */
    cmd.velocity_mmps[2u * (ROBOT_ID - 1u)] = vx;
    cmd.velocity_mmps[2u * (ROBOT_ID - 1u) + 1u] = vy;
    send_signed(MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
}

static void velocity(float vx, float vy, uint32_t mask) {
    velocity_mmps((int16_t)lrintf(vx * 1000.0f), (int16_t)lrintf(vy * 1000.0f), mask);
}

/* Runs a few ticks; every duty must be finite and within [-1, 1]. */
static void run_ticks(unsigned n) {
    for (unsigned i = 0; i < n; i++) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_tick(&robot, &t.io));
        TEST_ASSERT_TRUE(cs_is_finite_f(duty_l) && cs_is_finite_f(duty_r));
        TEST_ASSERT_TRUE(fabsf(duty_l) <= 1.0f && fabsf(duty_r) <= 1.0f);
        now_us += 10000u;
    }
}

static void test_a_broadcast_for_other_robots_is_not_for_us_and_the_good_command_kept(void) {
    arm();
    velocity(0.2f, -0.1f, 0x7u);
    run_ticks(3);
    const float good_x = robot.cmd_xdot_mps;
    const float good_y = robot.cmd_ydot_mps;
    const uint64_t good_us = robot.cmd_us;
    const uint32_t others[] = {0u, 0x6u, 0xFFFFFFFEu, 0x80000000u}; /* every mask without bit 0 (robot 1) */
    for (size_t i = 0; i < sizeof others / sizeof others[0]; i++) {
        now_us += 10000u;
        velocity_mmps(INT16_MAX, INT16_MIN, others[i]);
        TEST_ASSERT_EQUAL_UINT32(i + 1u, link.counters.not_for_us);
    }
    TEST_ASSERT_EQUAL_UINT32(0u, link.counters.commands_invalid);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, good_x, robot.cmd_xdot_mps);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, good_y, robot.cmd_ydot_mps);
    TEST_ASSERT_TRUE(robot.cmd_us == good_us); /* the watchdog was not fed by the commands for others */
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.commands_accepted);
    run_ticks(3);
}

static void test_the_largest_velocities_are_limited_to_cmd_max_in_their_direction(void) {
    /* The fixed point reaches 32.767 m/s per axis, far above any CMD_MAX_MPS: the limit keeps the direction. */
    arm();
    const float limit = cs_param(&robot.params, CS_PARAM_CMD_MAX_MPS);
    const int16_t cases[][2] = {{INT16_MAX, 0}, {INT16_MIN, INT16_MAX}, {20000, -20000}, {0, INT16_MIN}};
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        velocity_mmps(cases[i][0], cases[i][1], 0x7u);
        const float speed = sqrtf(robot.cmd_xdot_mps * robot.cmd_xdot_mps + robot.cmd_ydot_mps * robot.cmd_ydot_mps);
        TEST_ASSERT_FLOAT_WITHIN(1e-5f, limit, speed);
        const float angle_in = atan2f((float)cases[i][1], (float)cases[i][0]);
        TEST_ASSERT_FLOAT_WITHIN(1e-5f, angle_in, atan2f(robot.cmd_ydot_mps, robot.cmd_xdot_mps));
    }
    run_ticks(3);
}

static void test_lowering_cmd_max_limits_the_command_in_force(void) {
    /* Regression (fuzz_dispatch): a command accepted at 1 m/s stayed above a CMD_MAX_MPS lowered afterwards. */
    arm();
    velocity(3.0f, -4.0f, 0x1u);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_param_set(&robot, CS_PARAM_CMD_MAX_MPS, 0.25f));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.15f, robot.cmd_xdot_mps);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, -0.2f, robot.cmd_ydot_mps);
    run_ticks(3);
}

static uint64_t obstacle_time_us = 100u;

/* Sends one complete list of one obstacle (a fresh station time each call). */
static void one_obstacle(const mavlink_cs_obstacle_t *fields) {
    mavlink_cs_obstacle_t ob = *fields;
    ob.station_time_us = obstacle_time_us++;
    ob.index = 0u;
    ob.count = 1u;
    send_signed(MAVLINK_MSG_ID_CS_OBSTACLE, &ob, sizeof ob);
}

static void good_obstacle(mavlink_cs_obstacle_t *ob) {
    memset(ob, 0, sizeof(*ob));
    ob->x_m = 3.0f;
    ob->y_m = 4.0f;
    ob->influence_radius_m = 1.5f;
    ob->collision_radius_m = 0.6f;
    ob->nu = 1.0f;
    ob->xi = 1.0f;
}

static void test_obstacle_with_bad_numbers_in_any_field_is_refused_counted_and_the_old_list_kept(void) {
    mavlink_cs_obstacle_t ob;
    good_obstacle(&ob);
    one_obstacle(&ob);
    TEST_ASSERT_EQUAL_size_t(1u, robot.obstacle_count);
    cs_obstacle_t kept = robot.obstacles[0];
    uint32_t invalid = 0u;
    for (size_t field = 0; field < 6u; field++) {
        /* NaN and infinities, negative, and out-of-range values (tiny stretch: the fuzzers' regression, whose
           square underflows to 0 so that d^2 became 0/0 = NaN and the avoidance velocity NaN). */
        const float values[] = {NAN, INFINITY, -INFINITY, -1.0f, 1e-30f, 2e6f};
        for (size_t v = 0; v < sizeof values / sizeof values[0]; v++) {
            good_obstacle(&ob);
            float *target[] = {&ob.x_m, &ob.y_m, &ob.influence_radius_m, &ob.collision_radius_m, &ob.nu, &ob.xi};
            *target[field] = values[v];
            const bool acceptable = (field <= 1u && (values[v] == -1.0f || values[v] == 1e-30f)) ||
                                    (field == 3u && values[v] == 1e-30f);
            one_obstacle(&ob);
            if (acceptable) { /* a centre at -1 m or a tiny collision radius is a valid obstacle */
                TEST_ASSERT_EQUAL_UINT32(invalid, link.counters.commands_invalid);
                one_obstacle(&(mavlink_cs_obstacle_t){.x_m = kept.x_m, .y_m = kept.y_m,
                                                       .influence_radius_m = kept.detect_radius_m,
                                                       .collision_radius_m = kept.avoid_radius_m, .nu = kept.nu,
                                                       .xi = kept.xi});
            } else {
                TEST_ASSERT_EQUAL_UINT32_MESSAGE(++invalid, link.counters.commands_invalid, "bad obstacle taken");
            }
            TEST_ASSERT_EQUAL_size_t(1u, robot.obstacle_count);
            TEST_ASSERT_EQUAL_MEMORY(&kept, &robot.obstacles[0], sizeof kept);
        }
    }
    good_obstacle(&ob);
    ob.collision_radius_m = 2.0f; /* r above R */
    one_obstacle(&ob);
    TEST_ASSERT_EQUAL_UINT32(++invalid, link.counters.commands_invalid);
    TEST_ASSERT_EQUAL_MEMORY(&kept, &robot.obstacles[0], sizeof kept);
    run_ticks(3);
}

static void test_obstacle_with_bad_index_or_oversize_count_is_refused_and_counted(void) {
    mavlink_cs_obstacle_t ob;
    good_obstacle(&ob);
    one_obstacle(&ob);
    const struct {
        uint8_t index, count;
    } bad[] = {{1u, 1u}, {8u, 8u}, {0u, 9u}, {200u, 255u}, {255u, 3u}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        ob.station_time_us = obstacle_time_us++;
        ob.index = bad[i].index;
        ob.count = bad[i].count;
        send_signed(MAVLINK_MSG_ID_CS_OBSTACLE, &ob, sizeof ob);
        TEST_ASSERT_EQUAL_UINT32((uint32_t)(i + 1u), link.counters.commands_invalid);
        TEST_ASSERT_EQUAL_size_t(1u, robot.obstacle_count);
    }
}

static void param_set(const char *name, float value, uint8_t type, uint8_t target) {
    mavlink_param_set_t ps;
    memset(&ps, 0, sizeof ps);
    ps.target_system = target;
    ps.target_component = 1u;
    strncpy(ps.param_id, name, sizeof ps.param_id);
    ps.param_value = value;
    ps.param_type = type;
    send_signed(MAVLINK_MSG_ID_PARAM_SET, &ps, sizeof ps);
}

static void test_param_set_with_nan_inf_or_out_of_range_value_is_refused_for_every_parameter(void) {
    const cs_params_t before = robot.params;
    uint32_t rejected = 0u;
    for (size_t i = 0; i < CS_PARAM_COUNT; i++) {
        const cs_param_def_t *def = cs_params_def(i);
        const float span = def->max - def->min;
        const float values[] = {NAN, INFINITY, -INFINITY, def->max + 0.5f * span + 1.0f,
                                def->min - 0.5f * span - 1.0f, 3e38f, -3e38f};
        for (size_t v = 0; v < sizeof values / sizeof values[0]; v++) {
            param_set(def->name, values[v], MAV_PARAM_TYPE_REAL32, ROBOT_ID);
            TEST_ASSERT_EQUAL_UINT32_MESSAGE(++rejected, link.counters.params_rejected, def->name);
        }
    }
    TEST_ASSERT_EQUAL_MEMORY(&before, &robot.params, sizeof before);
    /* The answers report the unchanged values. */
    while (cs_link_service(&link, &robot, now_us, 0u) > 0) {
    }
    mavlink_message_t msg;
    tls_last(&t, MAVLINK_MSG_ID_PARAM_VALUE, &msg);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, cs_params_def(CS_PARAM_COUNT - 1u)->default_value,
                             mavlink_msg_param_value_get_param_value(&msg));
}

static void test_param_set_with_bad_name_type_or_target_changes_nothing(void) {
    const cs_params_t before = robot.params;
    const float new_kp = cs_params_def(CS_PARAM_WHL_KP)->default_value * 0.5f;
    param_set("NO_SUCH_PARAM", 1.0f, MAV_PARAM_TYPE_REAL32, ROBOT_ID);
    param_set("WHL_KP", new_kp, MAV_PARAM_TYPE_INT32, ROBOT_ID);
    param_set("whl_kp", new_kp, MAV_PARAM_TYPE_REAL32, ROBOT_ID);
    param_set("\xff\xfe\x80WHL_KP_garbage!", new_kp, MAV_PARAM_TYPE_REAL32, ROBOT_ID); /* 16 bytes, no NUL */
    TEST_ASSERT_EQUAL_UINT32(4u, link.counters.params_rejected);
    param_set("WHL_KP", new_kp, MAV_PARAM_TYPE_REAL32, 3u); /* another robot's */
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.not_for_us);
    TEST_ASSERT_EQUAL_MEMORY(&before, &robot.params, sizeof before);
}

static void test_command_long_with_nan_or_out_of_range_params_is_denied_and_changes_nothing(void) {
    const float bad[] = {NAN, INFINITY, -INFINITY, 2.0f, -1.0f, 0.5f};
    mavlink_command_long_t c;
    uint32_t invalid = 0u;
    for (int armed = 0; armed < 2; armed++) {
        for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
            command_long(&c, MAV_CMD_COMPONENT_ARM_DISARM, bad[i], 0.0f);
            send_signed(MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
            command_long(&c, MAV_CMD_COMPONENT_ARM_DISARM, armed ? 0.0f : 1.0f, bad[i]); /* bad force value */
            send_signed(MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
            command_long(&c, MAV_CMD_DO_PAUSE_CONTINUE, bad[i], 0.0f);
            send_signed(MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
            invalid += 3u;
            TEST_ASSERT_EQUAL_UINT32(invalid, link.counters.commands_invalid);
            TEST_ASSERT_EQUAL(armed != 0, cs_link_armed(&link));
            (void)cs_link_service(&link, &robot, now_us, 0u); /* sends the acks, read below */
            mavlink_message_t msg;
            tls_last(&t, MAVLINK_MSG_ID_COMMAND_ACK, &msg);
            TEST_ASSERT_EQUAL_UINT8(MAV_RESULT_DENIED, mavlink_msg_command_ack_get_result(&msg));
        }
        if (!armed) {
            arm();
            velocity(0.2f, 0.0f, 0x1u);
        }
    }
    TEST_ASSERT_TRUE(robot.have_cmd); /* the refused stop and disarm commands left the command in force */
    command_long(&c, 0xFFFFu, NAN, INFINITY); /* unknown command */
    send_signed(MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
    command_long(&c, MAV_CMD_COMPONENT_ARM_DISARM, 0.0f, 0.0f);
    c.target_system = 3u; /* a disarm for another robot */
    send_signed(MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
    TEST_ASSERT_TRUE(cs_link_armed(&link) && robot.have_cmd);
    TEST_ASSERT_EQUAL_UINT32(1u, link.counters.not_for_us);
    /* Every command for this robot was answered: 2 x 6 x 3 refused, the arm, the unknown one. */
    (void)cs_link_service(&link, &robot, now_us, 0u);
    TEST_ASSERT_EQUAL_size_t(2u * 6u * 3u + 2u, tls_count(&t, MAVLINK_MSG_ID_COMMAND_ACK));
    run_ticks(3);
}

static void test_unsigned_and_wrongly_signed_messages_of_every_kind_change_nothing(void) {
    arm();
    velocity(0.1f, 0.1f, 0x1u);
    mavlink_cs_obstacle_t ob;
    good_obstacle(&ob);
    one_obstacle(&ob);
    const cs_robot_t before = robot;
    cs_mav_tx_t *rogues[] = {&t.plain, &t.wrong_signer};
    for (size_t r = 0; r < 2u; r++) {
        mavlink_cs_velocity_broadcast_t cmd;
        tls_velocity(&cmd, 9u, 0x1u, 0.5f);
        tls_pack(&t, rogues[r], MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
        TEST_ASSERT_EQUAL_INT(0, deliver());
        good_obstacle(&ob);
        ob.station_time_us = obstacle_time_us++;
        ob.count = 0u; /* would clear the list */
        tls_pack(&t, rogues[r], MAVLINK_MSG_ID_CS_OBSTACLE, &ob, sizeof ob);
        TEST_ASSERT_EQUAL_INT(0, deliver());
        mavlink_param_set_t ps;
        memset(&ps, 0, sizeof ps);
        ps.target_system = ROBOT_ID;
        strncpy(ps.param_id, "CMD_MAX_MPS", sizeof ps.param_id);
        ps.param_value = cs_params_def(CS_PARAM_CMD_MAX_MPS)->max;
        ps.param_type = MAV_PARAM_TYPE_REAL32;
        tls_pack(&t, rogues[r], MAVLINK_MSG_ID_PARAM_SET, &ps, sizeof ps);
        TEST_ASSERT_EQUAL_INT(0, deliver());
        mavlink_command_long_t c;
        command_long(&c, MAV_CMD_COMPONENT_ARM_DISARM, 0.0f, 0.0f);
        tls_pack(&t, rogues[r], MAVLINK_MSG_ID_COMMAND_LONG, &c, sizeof c);
        TEST_ASSERT_EQUAL_INT(0, deliver());
    }
    TEST_ASSERT_EQUAL_MEMORY(&before, &robot, sizeof before);
    TEST_ASSERT_TRUE(cs_link_armed(&link));
    TEST_ASSERT_EQUAL_UINT32(4u, link.rx.counters.unsigned_rejected);
    TEST_ASSERT_EQUAL_UINT32(4u, link.rx.counters.bad_signature);
}

static void test_avoidance_of_an_obstacle_at_the_range_limits_stays_finite(void) {
    /* The extreme obstacles that cs_obstacle_check still accepts, robot anywhere near: the output is finite. */
    cs_avoidance_config_t cfg = robot.avoid_cfg;
    const cs_obstacle_t extremes[] = {
        {0.0f, 0.0f, CS_AVOIDANCE_MIN_STRETCH, CS_AVOIDANCE_MIN_STRETCH, CS_AVOIDANCE_MAX_RADIUS_M, 1e-30f},
        {CS_AVOIDANCE_MAX_COORD_M, -CS_AVOIDANCE_MAX_COORD_M, CS_AVOIDANCE_MAX_STRETCH, CS_AVOIDANCE_MIN_STRETCH,
         CS_AVOIDANCE_MAX_RADIUS_M, CS_AVOIDANCE_MAX_RADIUS_M * 0.999f},
    };
    const float positions[][2] = {{0.0f, 0.0f}, {1e-20f, -1e-20f}, {3e38f, -3e38f}, {1e6f, -1e6f}, {0.5f, 0.5f}};
    for (size_t o = 0; o < sizeof extremes / sizeof extremes[0]; o++) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_obstacle_check(&cfg, &extremes[o]));
        for (size_t p = 0; p < sizeof positions / sizeof positions[0]; p++) {
            cs_avoidance_out_t out;
            TEST_ASSERT_TRUE(cs_avoidance_compute(&cfg, positions[p][0], positions[p][1], &extremes[o], 1u, &out) >= 0);
            TEST_ASSERT_TRUE(cs_is_finite_f(out.vx_mps) && cs_is_finite_f(out.vy_mps));
        }
    }
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_a_broadcast_for_other_robots_is_not_for_us_and_the_good_command_kept);
    RUN_TEST(test_the_largest_velocities_are_limited_to_cmd_max_in_their_direction);
    RUN_TEST(test_lowering_cmd_max_limits_the_command_in_force);
    RUN_TEST(test_obstacle_with_bad_numbers_in_any_field_is_refused_counted_and_the_old_list_kept);
    RUN_TEST(test_obstacle_with_bad_index_or_oversize_count_is_refused_and_counted);
    RUN_TEST(test_param_set_with_nan_inf_or_out_of_range_value_is_refused_for_every_parameter);
    RUN_TEST(test_param_set_with_bad_name_type_or_target_changes_nothing);
    RUN_TEST(test_command_long_with_nan_or_out_of_range_params_is_denied_and_changes_nothing);
    RUN_TEST(test_unsigned_and_wrongly_signed_messages_of_every_kind_change_nothing);
    RUN_TEST(test_avoidance_of_an_obstacle_at_the_range_limits_stays_finite);
    return UNITY_END();
}
