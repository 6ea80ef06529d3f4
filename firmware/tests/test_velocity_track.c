/* Unity tests of velocity_track: geometry of the heading loop, limits, and a closed loop on a unicycle. */
#include <math.h>

#include "unity.h"
#include "velocity_track.h"

void setUp(void) {}
void tearDown(void) {}

static cs_velocity_track_config_t cfg_default(void) {
    cs_velocity_track_config_t c = {.wheel_radius_m = 0.0975f, .track_width_m = 0.33f,
                                    .max_wheel_speed_radps = 12.0f, .v_max_mps = 0.8f, .omega_max_radps = 3.0f,
                                    .heading_gain_per_s = 3.0f, .hold_speed_mps = 0.02f};
    return c;
}

static void test_command_along_heading_gives_pure_forward_speed(void) {
    cs_velocity_track_config_t c = cfg_default();
    cs_velocity_track_out_t o;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_velocity_track(&c, 0.0f, 0.5f, 0.0f, &o));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.5f, o.v_mps);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.0f, o.omega_radps);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 0.5f / 0.0975f, o.left_radps);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 0.5f / 0.0975f, o.right_radps);
    TEST_ASSERT_FALSE(o.limited);
}

static void test_command_to_the_left_turns_counter_clockwise_in_place(void) {
    cs_velocity_track_config_t c = cfg_default();
    cs_velocity_track_out_t o;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_velocity_track(&c, 0.0f, 0.0f, 0.5f, &o));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.0f, o.v_mps);
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, 3.0f, o.omega_radps); /* 3 * pi/2 limited to 3 */
    TEST_ASSERT_TRUE(o.right_radps > 0.0f && o.left_radps < 0.0f);
    TEST_ASSERT_TRUE(o.limited);
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, CS_PI_F / 2.0f, o.heading_error_rad);
}

static void test_command_behind_robot_backs_along_it_while_turning(void) {
    cs_velocity_track_config_t c = cfg_default();
    cs_velocity_track_out_t o;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_velocity_track(&c, 0.0f, -0.4f, 0.1f, &o));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, -0.4f, o.v_mps);
    TEST_ASSERT_TRUE(o.omega_radps > 0.0f);
}

static void test_heading_error_wraps_across_pi(void) {
    cs_velocity_track_config_t c = cfg_default();
    cs_velocity_track_out_t o;
    /* Heading 3.0 rad, command direction -3.0 rad: the short way is +0.283 rad, not -6 rad. */
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_velocity_track(&c, 3.0f, 0.5f * cosf(-3.0f), 0.5f * sinf(-3.0f), &o));
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, CS_TWO_PI_F - 6.0f, o.heading_error_rad);
    TEST_ASSERT_FLOAT_WITHIN(1e-3f, 3.0f * (CS_TWO_PI_F - 6.0f), o.omega_radps);
}

static void test_tiny_command_holds_heading(void) {
    cs_velocity_track_config_t c = cfg_default();
    cs_velocity_track_out_t o;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_velocity_track(&c, 1.0f, -0.005f, 0.003f, &o));
    TEST_ASSERT_TRUE(o.holding);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, o.omega_radps);
    TEST_ASSERT_TRUE(fabsf(o.v_mps) < 0.02f);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_velocity_track(&c, 1.0f, 0.0f, 0.0f, &o));
    TEST_ASSERT_TRUE(o.holding);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, o.v_mps);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, o.omega_radps);
}

static void test_wheel_saturation_scales_both_wheels_keeping_curvature(void) {
    cs_velocity_track_config_t c = cfg_default();
    c.v_max_mps = 2.0f;
    c.omega_max_radps = 10.0f;
    cs_velocity_track_out_t o;
    /* Heading error 0.3 rad: omega = 0.9 rad/s, v = 1.5 cos 0.3 = 1.433 m/s: the outer wheel exceeds 12 rad/s. */
    float v0 = 1.5f * cosf(0.3f);
    float w0 = 3.0f * 0.3f;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_velocity_track(&c, 0.0f, 1.5f * cosf(0.3f), 1.5f * sinf(0.3f), &o));
    TEST_ASSERT_TRUE(o.limited);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 12.0f, fabsf(o.right_radps));
    TEST_ASSERT_TRUE(fabsf(o.left_radps) <= 12.0f);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, w0 / v0, o.omega_radps / o.v_mps);
    float v = 0.0f;
    float w = 0.0f;
    cs_diff_drive_body(c.wheel_radius_m, c.track_width_m, o.left_radps, o.right_radps, &v, &w);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, o.v_mps, v);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, o.omega_radps, w);
}

static void test_non_finite_command_or_bad_config_stops_and_is_refused(void) {
    cs_velocity_track_config_t c = cfg_default();
    cs_velocity_track_out_t o;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_velocity_track(&c, 0.0f, NAN, 0.1f, &o));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, o.left_radps);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, o.right_radps);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_velocity_track(&c, INFINITY, 0.1f, 0.1f, &o));
    c.track_width_m = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_velocity_track(&c, 0.0f, 0.1f, 0.1f, &o));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_velocity_track(NULL, 0.0f, 0.1f, 0.1f, &o));
}

static void test_unicycle_in_closed_loop_turns_onto_and_follows_commanded_velocity(void) {
    cs_velocity_track_config_t c = cfg_default();
    float x = 0.0f, y = 0.0f, th = -2.5f;
    const float dt = 0.01f;
    const float cx = 0.3f, cy = 0.3f;
    cs_velocity_track_out_t o;
    for (int k = 0; k < 300; k++) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_velocity_track(&c, th, cx, cy, &o));
        float v = 0.0f, w = 0.0f;
        cs_diff_drive_body(c.wheel_radius_m, c.track_width_m, o.left_radps, o.right_radps, &v, &w);
        x += v * cosf(th) * dt;
        y += v * sinf(th) * dt;
        th = cs_wrap_pi_rad(th + w * dt);
    }
    TEST_ASSERT_FLOAT_WITHIN(0.01f, CS_PI_F / 4.0f, th);
    TEST_ASSERT_FLOAT_WITHIN(0.01f, sqrtf(cx * cx + cy * cy), o.v_mps);
    /* Having turned, the robot moves along the command: the remaining 1 s adds 0.3 m in x and y. */
    float x1 = x, y1 = y;
    for (int k = 0; k < 100; k++) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_velocity_track(&c, th, cx, cy, &o));
        x += o.v_mps * cosf(th) * dt;
        y += o.v_mps * sinf(th) * dt;
        th = cs_wrap_pi_rad(th + o.omega_radps * dt);
    }
    TEST_ASSERT_FLOAT_WITHIN(0.005f, 0.3f, x - x1);
    TEST_ASSERT_FLOAT_WITHIN(0.005f, 0.3f, y - y1);
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_command_along_heading_gives_pure_forward_speed);
    RUN_TEST(test_command_to_the_left_turns_counter_clockwise_in_place);
    RUN_TEST(test_command_behind_robot_backs_along_it_while_turning);
    RUN_TEST(test_heading_error_wraps_across_pi);
    RUN_TEST(test_tiny_command_holds_heading);
    RUN_TEST(test_wheel_saturation_scales_both_wheels_keeping_curvature);
    RUN_TEST(test_non_finite_command_or_bad_config_stops_and_is_refused);
    RUN_TEST(test_unicycle_in_closed_loop_turns_onto_and_follows_commanded_velocity);
    return UNITY_END();
}
