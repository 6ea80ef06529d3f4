/* Unity tests of the robot composition in closed loop with a simulated differential-drive HAL: motors with a
   first-order lag, int32 encoders that wrap, a gyro, a compass and 10 Hz UWB fixes with noise. */
#include <math.h>

#include "robot.h"
#include "test_noise.h"
#include "unity.h"

#define TICK_US CS_CONTROL_PERIOD_US

typedef struct {
    uint64_t time_us;
    float x_m, y_m, th_rad;
    float wl_radps, wr_radps;
    float duty_l, duty_r;
    int motors_calls;
    float frac_l, frac_r;
    int32_t counts_l, counts_r;
    bool encoders_fail;
    bool uwb_on;
    test_noise_t noise;
} sim_t;

static uint64_t sim_time_us(void *user) {
    return ((sim_t *)user)->time_us;
}

static void sim_motors_set(void *user, float left_duty, float right_duty) {
    sim_t *s = user;
    s->duty_l = cs_clamp_f(left_duty, -1.0f, 1.0f);
    s->duty_r = cs_clamp_f(right_duty, -1.0f, 1.0f);
    s->motors_calls++;
}

static int sim_encoders_read(void *user, int32_t *left, int32_t *right) {
    sim_t *s = user;
    if (s->encoders_fail) {
        return CS_ERR_STATE;
    }
    *left = s->counts_l;
    *right = s->counts_r;
    return CS_OK;
}

static int sim_gyro_read(void *user, float *rate) {
    sim_t *s = user;
    *rate = CS_WHEEL_RADIUS_M * (s->wr_radps - s->wl_radps) / CS_TRACK_WIDTH_M + test_noise_gauss(&s->noise, 0.01f);
    return CS_OK;
}

static int sim_compass_read(void *user, float *heading) {
    sim_t *s = user;
    *heading = cs_wrap_pi_rad(s->th_rad + test_noise_gauss(&s->noise, 0.03f));
    return CS_OK;
}

static int sim_uwb_read(void *user, float *x, float *y) {
    sim_t *s = user;
    if (!s->uwb_on || (s->time_us / TICK_US) % 10u != 0u) {
        return 0;
    }
    *x = s->x_m + test_noise_gauss(&s->noise, 0.05f);
    *y = s->y_m + test_noise_gauss(&s->noise, 0.05f);
    return 1;
}

static void add_counts(float *frac, int32_t *counts, float angle_rad) {
    *frac += angle_rad * CS_ENCODER_COUNTS_PER_WHEEL_REV / CS_TWO_PI_F;
    int32_t whole = (int32_t)*frac;
    *frac -= (float)whole;
    *counts = (int32_t)((uint32_t)*counts + (uint32_t)whole);
}

/* Advances the world by one tick (10 substeps). */
static void sim_step(sim_t *s) {
    const float h = 0.001f;
    for (int i = 0; i < 10; i++) {
        s->wl_radps += (s->duty_l * CS_MAX_WHEEL_SPEED_RADPS - s->wl_radps) * h / 0.08f;
        s->wr_radps += (s->duty_r * CS_MAX_WHEEL_SPEED_RADPS - s->wr_radps) * h / 0.08f;
        float v = 0.5f * CS_WHEEL_RADIUS_M * (s->wl_radps + s->wr_radps);
        float w = CS_WHEEL_RADIUS_M * (s->wr_radps - s->wl_radps) / CS_TRACK_WIDTH_M;
        float mid = s->th_rad + 0.5f * w * h;
        s->x_m += v * cosf(mid) * h;
        s->y_m += v * sinf(mid) * h;
        s->th_rad = cs_wrap_pi_rad(s->th_rad + w * h);
        add_counts(&s->frac_l, &s->counts_l, s->wl_radps * h);
        add_counts(&s->frac_r, &s->counts_r, s->wr_radps * h);
    }
    s->time_us += TICK_US;
}

static cs_hal_t sim_hal(sim_t *s) {
    cs_hal_t h = {.user = s, .time_us = sim_time_us, .motors_set = sim_motors_set,
                  .encoders_read = sim_encoders_read, .gyro_read = sim_gyro_read,
                  .compass_read = sim_compass_read, .uwb_read = sim_uwb_read};
    return h;
}

static void sim_start(sim_t *s, float x, float y, float th) {
    sim_t zero = {0};
    *s = zero;
    s->time_us = 1000000u;
    s->x_m = x;
    s->y_m = y;
    s->th_rad = th;
    s->counts_l = INT32_MAX - 3000; /* both encoders wrap in the first second of driving */
    s->counts_r = INT32_MAX - 3000;
    s->uwb_on = true;
    s->noise.state = 2024u;
}

/* One tick of robot and world, with a fresh command when send is true. */
static void run_tick(cs_robot_t *r, sim_t *s, const cs_hal_t *hal, bool send, float cx, float cy) {
    if (send) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_set_command(r, cx, cy, s->time_us));
    }
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_tick(r, hal));
    sim_step(s);
}

static float sim_speed(const sim_t *s) {
    return 0.5f * CS_WHEEL_RADIUS_M * (s->wl_radps + s->wr_radps);
}

static void start_robot(cs_robot_t *r, sim_t *s, cs_hal_t *hal, float x, float y, float th) {
    sim_start(s, x, y, th);
    *hal = sim_hal(s);
    cs_robot_config_t cfg;
    cs_robot_config_default(&cfg);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_init(r, &cfg));
    /* Half a second at rest: the estimator locks on to UWB and compass (it starts at (0,0,0), uncertain). */
    for (int k = 0; k < 50; k++) {
        run_tick(r, s, hal, false, 0.0f, 0.0f);
    }
}

void setUp(void) {}
void tearDown(void) {}

static void test_no_command_yet_means_failsafe_with_motors_at_zero(void) {
    cs_robot_t r;
    sim_t s;
    cs_hal_t hal;
    start_robot(&r, &s, &hal, 0.5f, -0.5f, 1.0f);
    cs_robot_status_t st;
    cs_robot_status(&r, &st);
    TEST_ASSERT_TRUE((st.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, s.duty_l);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, s.duty_r);
    TEST_ASSERT_EQUAL_INT(50, s.motors_calls);
    /* ...and the estimator has found the robot. */
    TEST_ASSERT_FALSE((st.flags & CS_ROBOT_FLAG_EST_DEGRADED) != 0u);
    TEST_ASSERT_FLOAT_WITHIN(0.05f, 0.5f, st.x_m);
    TEST_ASSERT_FLOAT_WITHIN(0.05f, -0.5f, st.y_m);
    TEST_ASSERT_FLOAT_WITHIN(0.05f, 1.0f, st.heading_rad);
}

static void test_commanded_global_velocity_is_tracked(void) {
    cs_robot_t r;
    sim_t s;
    cs_hal_t hal;
    start_robot(&r, &s, &hal, 0.0f, 0.0f, 2.5f);
    const float cx = 0.3f, cy = -0.2f;
    for (int k = 0; k < 300; k++) {
        run_tick(&r, &s, &hal, true, cx, cy);
    }
    float x0 = s.x_m, y0 = s.y_m;
    for (int k = 0; k < 200; k++) {
        run_tick(&r, &s, &hal, true, cx, cy);
    }
    /* Over the last 2 s the robot moved at the commanded global velocity. */
    TEST_ASSERT_FLOAT_WITHIN(0.03f, cx, (s.x_m - x0) / 2.0f);
    TEST_ASSERT_FLOAT_WITHIN(0.03f, cy, (s.y_m - y0) / 2.0f);
    cs_robot_status_t st;
    cs_robot_status(&r, &st);
    TEST_ASSERT_EQUAL_UINT32(0u, st.flags);
    TEST_ASSERT_FLOAT_WITHIN(0.1f, s.x_m, st.x_m);
    TEST_ASSERT_FLOAT_WITHIN(0.1f, s.y_m, st.y_m);
    TEST_ASSERT_FLOAT_WITHIN(0.05f, sqrtf(cx * cx + cy * cy), st.v_mps);
}

static void test_watchdog_stops_the_robot_and_commands_bring_it_back(void) {
    cs_robot_t r;
    sim_t s;
    cs_hal_t hal;
    start_robot(&r, &s, &hal, 0.0f, 0.0f, 0.0f);
    for (int k = 0; k < 200; k++) {
        run_tick(&r, &s, &hal, true, 0.4f, 0.0f);
    }
    TEST_ASSERT_FLOAT_WITHIN(0.05f, 0.4f, sim_speed(&s));
    /* Commands stop. The last one was stamped one tick before this one. */
    cs_robot_status_t st;
    for (int k = 0; k < 49; k++) {
        run_tick(&r, &s, &hal, false, 0.0f, 0.0f);
    }
    cs_robot_status(&r, &st);
    TEST_ASSERT_FALSE((st.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u); /* 490 ms: still driving */
    TEST_ASSERT_TRUE(s.duty_l > 0.1f);
    run_tick(&r, &s, &hal, false, 0.0f, 0.0f);
    cs_robot_status(&r, &st);
    TEST_ASSERT_TRUE((st.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u); /* 500 ms */
    TEST_ASSERT_EQUAL_FLOAT(0.0f, s.duty_l);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, s.duty_r);
    for (int k = 0; k < 100; k++) {
        run_tick(&r, &s, &hal, false, 0.0f, 0.0f);
    }
    TEST_ASSERT_FLOAT_WITHIN(0.005f, 0.0f, sim_speed(&s));
    for (int k = 0; k < 100; k++) {
        run_tick(&r, &s, &hal, true, 0.4f, 0.0f);
    }
    cs_robot_status(&r, &st);
    TEST_ASSERT_FALSE((st.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u);
    TEST_ASSERT_FLOAT_WITHIN(0.05f, 0.4f, sim_speed(&s));
}

static void test_watchdog_timeout_follows_its_parameter(void) {
    cs_robot_t r;
    sim_t s;
    cs_hal_t hal;
    start_robot(&r, &s, &hal, 0.0f, 0.0f, 0.0f);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_param_set(&r, CS_PARAM_WD_TIMEOUT, 0.2f));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_robot_param_set(&r, CS_PARAM_WD_TIMEOUT, 0.0f));
    TEST_ASSERT_EQUAL_FLOAT(0.2f, cs_param(cs_robot_params(&r), CS_PARAM_WD_TIMEOUT));
    run_tick(&r, &s, &hal, true, 0.3f, 0.0f);
    for (int k = 0; k < 19; k++) {
        run_tick(&r, &s, &hal, false, 0.0f, 0.0f);
    }
    TEST_ASSERT_FALSE((r.status.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u);
    run_tick(&r, &s, &hal, false, 0.0f, 0.0f);
    TEST_ASSERT_TRUE((r.status.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u);
}

static void test_non_finite_command_is_refused_and_does_not_feed_the_watchdog(void) {
    cs_robot_t r;
    sim_t s;
    cs_hal_t hal;
    start_robot(&r, &s, &hal, 0.0f, 0.0f, 0.0f);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_robot_set_command(&r, NAN, 0.1f, s.time_us));
    run_tick(&r, &s, &hal, false, 0.0f, 0.0f);
    TEST_ASSERT_TRUE((r.status.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u);
    /* A command beyond CMD_MAX_MPS keeps its direction at the limit. */
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_set_command(&r, 3.0f, 4.0f, s.time_us));
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, 0.6f, r.cmd_xdot_mps);
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, 0.8f, r.cmd_ydot_mps);
}

static void test_obstacle_in_the_path_is_avoided_and_passed(void) {
    cs_robot_t r;
    sim_t s;
    cs_hal_t hal;
    start_robot(&r, &s, &hal, -3.0f, 0.3f, 0.0f);
    cs_obstacle_t target = {.x_m = 0.0f, .y_m = 0.0f, .nu = 1.0f, .xi = 1.0f};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_set_obstacles(&r, &target, 1, s.time_us));
    float min_d = 100.0f;
    bool seen_active = false;
    for (int k = 0; k < 2000 && s.x_m < 2.0f; k++) {
        run_tick(&r, &s, &hal, true, 0.4f, 0.0f);
        float d = sqrtf(s.x_m * s.x_m + s.y_m * s.y_m);
        min_d = d < min_d ? d : min_d;
        seen_active = seen_active || (r.status.flags & CS_ROBOT_FLAG_AVOID_ACTIVE) != 0u;
        TEST_ASSERT_FALSE((r.status.flags & CS_ROBOT_FLAG_INSIDE_R) != 0u);
    }
    TEST_ASSERT_TRUE(seen_active);
    TEST_ASSERT_TRUE(min_d > 0.6f);  /* never inside r */
    TEST_ASSERT_TRUE(s.x_m >= 2.0f); /* got past it */
    cs_robot_status_t st;
    cs_robot_status(&r, &st);
    TEST_ASSERT_EQUAL_UINT8(1, st.obstacle_count);
}

static void test_inside_r_emergency_drives_away_ignoring_the_command(void) {
    cs_robot_t r;
    sim_t s;
    cs_hal_t hal;
    start_robot(&r, &s, &hal, 0.4f, 0.0f, 0.0f);
    cs_obstacle_t target = {.x_m = 0.0f, .y_m = 0.0f, .nu = 1.0f, .xi = 1.0f};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_set_obstacles(&r, &target, 1, s.time_us));
    run_tick(&r, &s, &hal, true, -0.5f, 0.0f); /* the station asks to drive into the target */
    TEST_ASSERT_TRUE((r.status.flags & CS_ROBOT_FLAG_INSIDE_R) != 0u);
    for (int k = 0; k < 100; k++) {
        run_tick(&r, &s, &hal, true, -0.5f, 0.0f);
    }
    TEST_ASSERT_TRUE(s.x_m > 0.6f);
}

static void test_bad_obstacle_list_is_refused_and_the_old_one_kept(void) {
    cs_robot_t r;
    cs_robot_config_t cfg;
    cs_robot_config_default(&cfg);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_init(&r, &cfg));
    cs_obstacle_t list[CS_AVOIDANCE_MAX_OBSTACLES + 1];
    for (unsigned i = 0; i <= CS_AVOIDANCE_MAX_OBSTACLES; i++) {
        cs_obstacle_t o = {.x_m = (float)i, .y_m = 0.0f, .nu = 1.0f, .xi = 1.0f};
        list[i] = o;
    }
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_set_obstacles(&r, list, 2, 0u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_robot_set_obstacles(&r, list, CS_AVOIDANCE_MAX_OBSTACLES + 1, 0u));
    list[0].nu = -1.0f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_robot_set_obstacles(&r, list, 1, 0u));
    TEST_ASSERT_EQUAL_UINT32(2u, (uint32_t)r.obstacle_count);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, r.obstacles[0].x_m);
    /* A new default r that would swallow a stored obstacle's explicit R is refused. */
    list[0].nu = 1.0f;
    list[0].detect_radius_m = 0.9f;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_set_obstacles(&r, list, 1, 0u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_REJECTED, cs_robot_param_set(&r, CS_PARAM_AV_R_AVOID, 1.0f));
    TEST_ASSERT_EQUAL_FLOAT(0.6f, cs_param(cs_robot_params(&r), CS_PARAM_AV_R_AVOID));
}

static void test_encoder_failure_zeroes_motors_and_flags_a_fault(void) {
    cs_robot_t r;
    sim_t s;
    cs_hal_t hal;
    start_robot(&r, &s, &hal, 0.0f, 0.0f, 0.0f);
    for (int k = 0; k < 50; k++) {
        run_tick(&r, &s, &hal, true, 0.3f, 0.0f);
    }
    TEST_ASSERT_TRUE(s.duty_l > 0.1f);
    s.encoders_fail = true;
    run_tick(&r, &s, &hal, true, 0.3f, 0.0f);
    TEST_ASSERT_TRUE((r.status.flags & CS_ROBOT_FLAG_SENSOR_FAULT) != 0u);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, s.duty_l);
    s.encoders_fail = false;
    for (int k = 0; k < 50; k++) {
        run_tick(&r, &s, &hal, true, 0.3f, 0.0f);
    }
    TEST_ASSERT_EQUAL_UINT32(0u, r.status.flags);
}

static void test_uwb_dropout_raises_degraded_and_recovers(void) {
    cs_robot_t r;
    sim_t s;
    cs_hal_t hal;
    start_robot(&r, &s, &hal, 1.0f, 1.0f, 0.0f);
    s.uwb_on = false;
    for (int k = 0; k < 250; k++) {
        run_tick(&r, &s, &hal, true, 0.2f, 0.1f);
    }
    TEST_ASSERT_TRUE((r.status.flags & CS_ROBOT_FLAG_EST_DEGRADED) != 0u);
    TEST_ASSERT_FALSE((r.status.flags & CS_ROBOT_FLAG_FAILSAFE) != 0u); /* still driving on dead reckoning */
    TEST_ASSERT_FLOAT_WITHIN(0.1f, s.x_m, r.status.x_m);
    s.uwb_on = true;
    for (int k = 0; k < 50; k++) {
        run_tick(&r, &s, &hal, true, 0.2f, 0.1f);
    }
    TEST_ASSERT_FALSE((r.status.flags & CS_ROBOT_FLAG_EST_DEGRADED) != 0u);
}

static void test_missing_hal_function_or_bad_config_is_refused(void) {
    cs_robot_t r;
    cs_robot_config_t cfg;
    cs_robot_config_default(&cfg);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_robot_init(&r, &cfg));
    sim_t s;
    sim_start(&s, 0.0f, 0.0f, 0.0f);
    cs_hal_t hal = sim_hal(&s);
    hal.uwb_read = NULL;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_robot_tick(&r, &hal));
    TEST_ASSERT_EQUAL_INT(0, s.motors_calls);
    cfg.control_rate_hz = 0u;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_robot_init(&r, &cfg));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_no_command_yet_means_failsafe_with_motors_at_zero);
    RUN_TEST(test_commanded_global_velocity_is_tracked);
    RUN_TEST(test_watchdog_stops_the_robot_and_commands_bring_it_back);
    RUN_TEST(test_watchdog_timeout_follows_its_parameter);
    RUN_TEST(test_non_finite_command_is_refused_and_does_not_feed_the_watchdog);
    RUN_TEST(test_obstacle_in_the_path_is_avoided_and_passed);
    RUN_TEST(test_inside_r_emergency_drives_away_ignoring_the_command);
    RUN_TEST(test_bad_obstacle_list_is_refused_and_the_old_one_kept);
    RUN_TEST(test_encoder_failure_zeroes_motors_and_flags_a_fault);
    RUN_TEST(test_uwb_dropout_raises_degraded_and_recovers);
    RUN_TEST(test_missing_hal_function_or_bad_config_is_refused);
    return UNITY_END();
}
