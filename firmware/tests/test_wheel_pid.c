/* Unity tests of wheel_pid, in closed loop against a simulated motor (first-order lag, 0.08 s, 12 rad/s at duty 1). */
#include <math.h>

#include "unity.h"
#include "wheel_pid.h"

#define DT_S 0.01f
#define COUNTS_PER_REV 19150.0f
#define MOTOR_TAU_S 0.08f
#define MOTOR_MAX_RADPS 12.0f

typedef struct {
    float speed_radps;
    float load_radps;     /* Steady-state speed lost to a load (a disturbance the integrator must reject). */
    float count_frac;     /* Fractional counts not yet on the encoder. */
    int32_t counts;
} motor_sim_t;

static void motor_step(motor_sim_t *m, float duty, float dt_s) {
    const int substeps = 10;
    float h = dt_s / (float)substeps;
    for (int i = 0; i < substeps; i++) {
        float target = cs_clamp_f(duty, -1.0f, 1.0f) * MOTOR_MAX_RADPS - m->load_radps;
        m->speed_radps += (target - m->speed_radps) * h / MOTOR_TAU_S;
        m->count_frac += m->speed_radps * h * COUNTS_PER_REV / CS_TWO_PI_F;
        int32_t whole = (int32_t)m->count_frac;
        m->count_frac -= (float)whole;
        m->counts = (int32_t)((uint32_t)m->counts + (uint32_t)whole); /* wraps like a hardware counter */
    }
}

static cs_wheel_pid_config_t default_cfg(void) {
    cs_wheel_pid_config_t c = {.kp = 0.05f, .ki = 0.6f, .kd = 0.0f, .max_speed_radps = MOTOR_MAX_RADPS,
                               .counts_per_rev = COUNTS_PER_REV, .filter_tau_s = 0.02f, .integrator_limit = 0.5f};
    return c;
}

/* Runs the loop for seconds; returns the mean plant speed over the last quarter. */
static float run_loop(cs_wheel_pid_t *pid, motor_sim_t *m, float ref_radps, float seconds) {
    int steps = (int)(seconds / DT_S + 0.5f);
    float sum = 0.0f;
    int n = 0;
    for (int k = 0; k < steps; k++) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_measure(pid, m->counts, DT_S, NULL));
        float duty = 0.0f;
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_update(pid, ref_radps, DT_S, &duty));
        TEST_ASSERT_TRUE(duty >= -1.0f && duty <= 1.0f);
        motor_step(m, duty, DT_S);
        if (k >= steps * 3 / 4) {
            sum += m->speed_radps;
            n++;
        }
    }
    return sum / (float)n;
}

void setUp(void) {}
void tearDown(void) {}

static void test_encoder_delta_is_signed_and_survives_int32_wrap(void) {
    TEST_ASSERT_EQUAL_INT32(10, cs_encoder_delta(INT32_MIN + 5, INT32_MAX - 4));
    TEST_ASSERT_EQUAL_INT32(-10, cs_encoder_delta(INT32_MAX - 4, INT32_MIN + 5));
    TEST_ASSERT_EQUAL_INT32(-3, cs_encoder_delta(-1, 2));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, cs_encoder_delta(INT32_MAX, 0));
    TEST_ASSERT_EQUAL_INT32(INT32_MIN, cs_encoder_delta(INT32_MIN, 0));
}

static void test_measured_speed_matches_steady_rotation_across_counter_wrap(void) {
    cs_wheel_pid_t pid;
    cs_wheel_pid_config_t cfg = default_cfg();
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_init(&pid, &cfg));
    /* 5 rad/s = 152.4 counts per 10 ms; start 20 counts below the wrap, so the wrap happens in the first period. */
    float counts_per_step = 5.0f * COUNTS_PER_REV / CS_TWO_PI_F * DT_S;
    int32_t counts = INT32_MAX - 20;
    float acc = 0.0f;
    float speed = 0.0f;
    for (int k = 0; k < 100; k++) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_measure(&pid, counts, DT_S, &speed));
        acc += counts_per_step;
        int32_t whole = (int32_t)acc;
        acc -= (float)whole;
        counts = (int32_t)((uint32_t)counts + (uint32_t)whole);
    }
    TEST_ASSERT_FLOAT_WITHIN(0.05f, 5.0f, speed);
}

static void test_step_reference_is_tracked_within_one_second(void) {
    cs_wheel_pid_t pid;
    cs_wheel_pid_config_t cfg = default_cfg();
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_init(&pid, &cfg));
    motor_sim_t m = {.counts = INT32_MAX - 1000};
    float mean = run_loop(&pid, &m, 6.0f, 1.0f);
    TEST_ASSERT_FLOAT_WITHIN(0.1f, 6.0f, mean);
    mean = run_loop(&pid, &m, -4.0f, 1.0f);
    TEST_ASSERT_FLOAT_WITHIN(0.1f, -4.0f, mean);
}

static void test_integrator_removes_steady_error_under_load_and_p_alone_does_not(void) {
    cs_wheel_pid_t pid;
    cs_wheel_pid_config_t cfg = default_cfg();
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_init(&pid, &cfg));
    motor_sim_t m = {.load_radps = 2.0f};
    float with_i = run_loop(&pid, &m, 5.0f, 3.0f);
    TEST_ASSERT_FLOAT_WITHIN(0.05f, 5.0f, with_i);

    cfg.ki = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_init(&pid, &cfg));
    motor_sim_t m2 = {.load_radps = 2.0f};
    float p_only = run_loop(&pid, &m2, 5.0f, 3.0f);
    TEST_ASSERT_TRUE(5.0f - p_only > 0.5f);
}

static void test_saturated_output_stops_integrator_and_recovers_without_windup(void) {
    cs_wheel_pid_t pid;
    cs_wheel_pid_config_t cfg = default_cfg();
    cfg.integrator_limit = 1.0f;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_init(&pid, &cfg));
    /* The load makes 11 rad/s unreachable (at most 12 - 4 = 8 rad/s): the output saturates at 1. */
    motor_sim_t m = {.load_radps = 4.0f};
    (void)run_loop(&pid, &m, 11.0f, 1.0f); /* the mean speed: not checked here */
    TEST_ASSERT_EQUAL_FLOAT(1.0f, pid.duty);
    TEST_ASSERT_TRUE(pid.saturated);
    float integ_after_1s = pid.integrator;
    (void)run_loop(&pid, &m, 11.0f, 2.0f); /* the mean speed: not checked here */
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, integ_after_1s, pid.integrator);
    /* Integrator stopped as soon as the output saturated: it is far below its limit. */
    TEST_ASSERT_TRUE(pid.integrator < 0.5f);
    /* A reachable reference is then met quickly, with no long wound-up overshoot. */
    float mean = run_loop(&pid, &m, 5.0f, 1.0f);
    TEST_ASSERT_FLOAT_WITHIN(0.1f, 5.0f, mean);
    TEST_ASSERT_TRUE(m.speed_radps < 5.5f);
}

static void test_derivative_acts_on_measurement_so_reference_step_gives_no_kick(void) {
    cs_wheel_pid_t pid;
    cs_wheel_pid_config_t cfg = default_cfg();
    cfg.kp = 0.0f;
    cfg.ki = 0.0f;
    cfg.kd = 0.01f;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_init(&pid, &cfg));
    float duty = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_update(&pid, 0.0f, DT_S, &duty));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_update(&pid, 6.0f, DT_S, &duty));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.5f, duty); /* feed-forward only */
    /* A rising measured speed does brake the output. */
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_measure(&pid, 0, DT_S, NULL));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_measure(&pid, 300, DT_S, NULL));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_update(&pid, 6.0f, DT_S, &duty));
    TEST_ASSERT_TRUE(duty < 0.5f - 0.01f);
}

static void test_bad_dt_or_reference_is_refused_and_changes_nothing(void) {
    cs_wheel_pid_t pid;
    cs_wheel_pid_config_t cfg = default_cfg();
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_init(&pid, &cfg));
    float duty = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_wheel_pid_update(&pid, 3.0f, DT_S, &duty));
    cs_wheel_pid_t before = pid;
    float nan_f = NAN;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_update(&pid, 3.0f, 0.0f, &duty));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_update(&pid, 3.0f, -0.01f, &duty));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_update(&pid, 3.0f, 2.0f, &duty));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_update(&pid, 3.0f, nan_f, &duty));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_update(&pid, nan_f, DT_S, &duty));
    TEST_ASSERT_EQUAL_FLOAT(before.duty, duty);
    TEST_ASSERT_EQUAL_FLOAT(before.integrator, pid.integrator);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_update(NULL, 3.0f, DT_S, &duty));
}

static void test_config_with_negative_gain_or_zero_scale_is_rejected(void) {
    cs_wheel_pid_t pid;
    cs_wheel_pid_config_t cfg = default_cfg();
    cfg.kp = -1.0f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_init(&pid, &cfg));
    cfg = default_cfg();
    cfg.max_speed_radps = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_init(&pid, &cfg));
    cfg = default_cfg();
    cfg.integrator_limit = 1.5f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_init(&pid, &cfg));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_wheel_pid_init(&pid, NULL));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_encoder_delta_is_signed_and_survives_int32_wrap);
    RUN_TEST(test_measured_speed_matches_steady_rotation_across_counter_wrap);
    RUN_TEST(test_step_reference_is_tracked_within_one_second);
    RUN_TEST(test_integrator_removes_steady_error_under_load_and_p_alone_does_not);
    RUN_TEST(test_saturated_output_stops_integrator_and_recovers_without_windup);
    RUN_TEST(test_derivative_acts_on_measurement_so_reference_step_gives_no_kick);
    RUN_TEST(test_bad_dt_or_reference_is_refused_and_changes_nothing);
    RUN_TEST(test_config_with_negative_gain_or_zero_scale_is_rejected);
    return UNITY_END();
}
