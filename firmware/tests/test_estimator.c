/* Unity tests of the pose estimator against a simulated robot (true motion, biased encoders, noisy sensors). */
#include <math.h>

#include "estimator.h"
#include "test_noise.h"
#include "unity.h"

#define DT_S 0.01f

void setUp(void) {}
void tearDown(void) {}

static cs_estimator_config_t cfg_default(void) {
    cs_estimator_config_t c = {.sigma_speed_mps = 0.05f, .sigma_turn_radps = 0.02f, .sigma_uwb_m = 0.05f,
                               .sigma_compass_rad = 0.05f, .gate_uwb_chi2 = 13.8f, .gate_compass_chi2 = 10.8f,
                               .fix_timeout_s = 2.0f, .initial_sigma_m = 3.0f, .initial_sigma_rad = 3.2f};
    return c;
}

typedef struct {
    float x_m, y_m, th_rad;      /* truth */
    float speed_scale;           /* encoder speed error factor (1 = exact) */
    float gyro_bias_radps;
    bool uwb_on;
    bool compass_on;
    test_noise_t noise;
} world_t;

/* Advances truth by one step at (v, w) and feeds the estimator like the robot tick would: predict every step,
   compass every step when on, UWB at 10 Hz when on. Returns the number of accepted UWB fixes. */
static int world_step(world_t *w, cs_estimator_t *est, float v, float omega, int k) {
    float mid = w->th_rad + 0.5f * omega * DT_S;
    w->x_m += v * cosf(mid) * DT_S;
    w->y_m += v * sinf(mid) * DT_S;
    w->th_rad = cs_wrap_pi_rad(w->th_rad + omega * DT_S);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_predict(est, v * w->speed_scale, omega + w->gyro_bias_radps, DT_S));
    if (w->compass_on && k % 5 == 0) {
        (void)cs_estimator_update_compass(est, w->th_rad + test_noise_gauss(&w->noise, 0.03f)); /* may be gated */
    }
    int accepted = 0;
    if (w->uwb_on && k % 10 == 0) {
        int rc = cs_estimator_update_uwb(est, w->x_m + test_noise_gauss(&w->noise, 0.05f),
                                         w->y_m + test_noise_gauss(&w->noise, 0.05f));
        TEST_ASSERT_TRUE(rc == 0 || rc == 1);
        accepted = rc;
    }
    return accepted;
}

static float pos_error(const world_t *w, const cs_estimator_t *est) {
    float dx = est->x_m - w->x_m;
    float dy = est->y_m - w->y_m;
    return sqrtf(dx * dx + dy * dy);
}

static void test_dead_reckoning_closes_a_full_circle(void) {
    cs_estimator_config_t c = cfg_default();
    cs_estimator_t est;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_init(&est, &c, 1.0f, 2.0f, 0.0f));
    /* 0.5 m/s at 0.5 rad/s: one turn in 4 pi s, radius 1 m. */
    int steps = (int)(4.0f * CS_PI_F / DT_S + 0.5f);
    for (int k = 0; k < steps; k++) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_predict(&est, 0.5f, 0.5f, DT_S));
        if (k == steps / 2) {
            TEST_ASSERT_FLOAT_WITHIN(0.01f, 1.0f, est.x_m);
            TEST_ASSERT_FLOAT_WITHIN(0.01f, 4.0f, est.y_m);
        }
    }
    TEST_ASSERT_FLOAT_WITHIN(0.01f, 1.0f, est.x_m);
    TEST_ASSERT_FLOAT_WITHIN(0.01f, 2.0f, est.y_m);
    TEST_ASSERT_TRUE(est.degraded);
}

static void test_uwb_and_compass_pull_a_wrong_start_onto_the_truth(void) {
    cs_estimator_config_t c = cfg_default();
    cs_estimator_t est;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_init(&est, &c, 0.0f, 0.0f, 0.0f));
    world_t w = {.x_m = 1.5f, .y_m = -1.0f, .th_rad = 2.0f, .speed_scale = 1.0f, .uwb_on = true,
                 .compass_on = true, .noise = {12345u}};
    for (int k = 0; k < 300; k++) {
        (void)world_step(&w, &est, 0.3f, 0.2f, k); /* fixes accepted: not checked here */
    }
    TEST_ASSERT_TRUE(pos_error(&w, &est) < 0.05f);
    TEST_ASSERT_FLOAT_WITHIN(0.05f, 0.0f, cs_wrap_pi_rad(est.heading_rad - w.th_rad));
    TEST_ASSERT_FALSE(est.degraded);
    TEST_ASSERT_EQUAL_UINT32(30, est.uwb_accepted);
}

static void test_heading_becomes_observable_from_uwb_fixes_while_driving(void) {
    cs_estimator_config_t c = cfg_default();
    c.initial_sigma_rad = 1.0f;
    cs_estimator_t est;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_init(&est, &c, 0.0f, 0.0f, 0.6f));
    world_t w = {.speed_scale = 1.0f, .uwb_on = true, .noise = {777u}}; /* no compass, true heading 0 */
    for (int k = 0; k < 1000; k++) {
        (void)world_step(&w, &est, 0.5f, 0.0f, k); /* fixes accepted: not checked here */
    }
    TEST_ASSERT_FLOAT_WITHIN(0.1f, 0.0f, est.heading_rad);
    TEST_ASSERT_TRUE(pos_error(&w, &est) < 0.1f);
}

static void test_outlier_fix_is_rejected_and_changes_nothing(void) {
    cs_estimator_config_t c = cfg_default();
    cs_estimator_t est;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_init(&est, &c, 0.0f, 0.0f, 0.0f));
    world_t w = {.speed_scale = 1.0f, .uwb_on = true, .compass_on = true, .noise = {99u}};
    for (int k = 0; k < 200; k++) {
        (void)world_step(&w, &est, 0.2f, 0.0f, k); /* fixes accepted: not checked here */
    }
    cs_estimator_t before = est;
    TEST_ASSERT_EQUAL_INT(0, cs_estimator_update_uwb(&est, w.x_m + 1.5f, w.y_m));
    TEST_ASSERT_EQUAL_FLOAT(before.x_m, est.x_m);
    TEST_ASSERT_EQUAL_FLOAT(before.y_m, est.y_m);
    TEST_ASSERT_EQUAL_FLOAT(before.p[0][0], est.p[0][0]);
    TEST_ASSERT_EQUAL_UINT32(before.uwb_rejected + 1u, est.uwb_rejected);
    /* A compass reading 1.5 rad off is refused too. */
    TEST_ASSERT_EQUAL_INT(0, cs_estimator_update_compass(&est, w.th_rad + 1.5f));
    TEST_ASSERT_EQUAL_FLOAT(before.heading_rad, est.heading_rad);
}

static void test_uwb_dropout_is_ridden_through_then_flagged_then_recovered(void) {
    cs_estimator_config_t c = cfg_default();
    cs_estimator_t est;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_init(&est, &c, 0.0f, 0.0f, 0.0f));
    world_t w = {.speed_scale = 1.03f, .uwb_on = true, .compass_on = true, .noise = {4242u}};
    int k = 0;
    for (; k < 300; k++) {
        (void)world_step(&w, &est, 0.4f, 0.1f, k); /* fixes accepted: not checked here */
    }
    TEST_ASSERT_FALSE(est.degraded);
    /* 1.5 s without fixes: dead reckoning with 3 % encoder error stays within a few cm, not yet degraded. */
    w.uwb_on = false;
    for (int j = 0; j < 150; j++, k++) {
        (void)world_step(&w, &est, 0.4f, 0.1f, k); /* fixes accepted: not checked here */
    }
    TEST_ASSERT_FALSE(est.degraded);
    TEST_ASSERT_TRUE(pos_error(&w, &est) < 0.06f);
    for (int j = 0; j < 100; j++, k++) {
        (void)world_step(&w, &est, 0.4f, 0.1f, k); /* fixes accepted: not checked here */
    }
    TEST_ASSERT_TRUE(est.degraded);
    w.uwb_on = true;
    int accepted = 0;
    for (int j = 0; j < 100; j++, k++) {
        accepted += world_step(&w, &est, 0.4f, 0.1f, k);
    }
    TEST_ASSERT_EQUAL_INT(10, accepted);
    TEST_ASSERT_FALSE(est.degraded);
    TEST_ASSERT_TRUE(pos_error(&w, &est) < 0.06f);
}

static void test_moved_robot_is_reacquired_after_the_gate_reopens(void) {
    cs_estimator_config_t c = cfg_default();
    cs_estimator_t est;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_init(&est, &c, 0.0f, 0.0f, 0.0f));
    world_t w = {.speed_scale = 1.0f, .uwb_on = true, .compass_on = true, .noise = {31337u}};
    int k = 0;
    for (; k < 200; k++) {
        (void)world_step(&w, &est, 0.0f, 0.0f, k); /* fixes accepted: not checked here */
    }
    w.x_m += 2.0f; /* picked up and put down 2 m away: consistent fixes the gate must first refuse */
    uint32_t rejected_before = est.uwb_rejected;
    for (int j = 0; j < 100; j++, k++) {
        (void)world_step(&w, &est, 0.0f, 0.0f, k); /* fixes accepted: not checked here */
    }
    TEST_ASSERT_TRUE(est.uwb_rejected >= rejected_before + 10u);
    for (int j = 0; j < 300; j++, k++) {
        (void)world_step(&w, &est, 0.0f, 0.0f, k); /* fixes accepted: not checked here */
    }
    TEST_ASSERT_FALSE(est.degraded);
    TEST_ASSERT_TRUE(pos_error(&w, &est) < 0.05f);
}

static void test_compass_bounds_heading_drift_from_a_biased_gyro(void) {
    cs_estimator_config_t c = cfg_default();
    cs_estimator_t est;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_init(&est, &c, 0.0f, 0.0f, 0.0f));
    world_t w = {.speed_scale = 1.0f, .gyro_bias_radps = 0.02f, .compass_on = true, .noise = {5u}};
    for (int k = 0; k < 2000; k++) {
        (void)world_step(&w, &est, 0.0f, 0.3f, k); /* fixes accepted: not checked here */
    }
    /* Without the compass the heading would be 0.4 rad off after 20 s. */
    TEST_ASSERT_FLOAT_WITHIN(0.06f, 0.0f, cs_wrap_pi_rad(est.heading_rad - w.th_rad));
}

static void test_compass_innovation_wraps_across_pi(void) {
    cs_estimator_config_t c = cfg_default();
    c.initial_sigma_rad = 0.1f;
    cs_estimator_t est;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_init(&est, &c, 0.0f, 0.0f, 3.1f));
    TEST_ASSERT_EQUAL_INT(1, cs_estimator_update_compass(&est, -3.1f));
    /* The mean of 3.1 and -3.1 the short way is pi, not 0. */
    TEST_ASSERT_TRUE(fabsf(est.heading_rad) > 3.1f);
}

static void test_non_finite_inputs_are_refused_and_change_nothing(void) {
    cs_estimator_config_t c = cfg_default();
    cs_estimator_t est;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_estimator_init(&est, &c, 1.0f, 1.0f, 0.5f));
    cs_estimator_t before = est;
    float nan_f = NAN;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_estimator_update_uwb(&est, nan_f, 0.0f));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_estimator_update_compass(&est, INFINITY));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_estimator_predict(&est, nan_f, 0.0f, DT_S));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_estimator_predict(&est, 0.1f, 0.0f, 0.0f));
    TEST_ASSERT_EQUAL_FLOAT(before.x_m, est.x_m);
    TEST_ASSERT_EQUAL_FLOAT(before.heading_rad, est.heading_rad);
    TEST_ASSERT_EQUAL_FLOAT(before.p[0][0], est.p[0][0]);
    c.sigma_uwb_m = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_estimator_init(&est, &c, 0.0f, 0.0f, 0.0f));
    TEST_ASSERT_EQUAL_FLOAT(before.x_m, est.x_m);
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_dead_reckoning_closes_a_full_circle);
    RUN_TEST(test_uwb_and_compass_pull_a_wrong_start_onto_the_truth);
    RUN_TEST(test_heading_becomes_observable_from_uwb_fixes_while_driving);
    RUN_TEST(test_outlier_fix_is_rejected_and_changes_nothing);
    RUN_TEST(test_uwb_dropout_is_ridden_through_then_flagged_then_recovered);
    RUN_TEST(test_moved_robot_is_reacquired_after_the_gate_reopens);
    RUN_TEST(test_compass_bounds_heading_drift_from_a_biased_gyro);
    RUN_TEST(test_compass_innovation_wraps_across_pi);
    RUN_TEST(test_non_finite_inputs_are_refused_and_change_nothing);
    return UNITY_END();
}
