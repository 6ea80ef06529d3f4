/* Unity tests of avoidance (eq. 27-30): sign, support, saturation, emergency, sums and ellipse shapes. */
#include <math.h>

#include "avoidance.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static cs_avoidance_config_t cfg_default(void) {
    cs_avoidance_config_t c = {.gain_m2ps = 0.05f, .gradient_limit_per_m = 16.0f, .default_detect_radius_m = 1.2f,
                               .default_avoid_radius_m = 0.6f};
    return c;
}

static cs_obstacle_t circle_at(float x_m, float y_m) {
    cs_obstacle_t o = {.x_m = x_m, .y_m = y_m, .nu = 1.0f, .xi = 1.0f, .detect_radius_m = 0.0f,
                       .avoid_radius_m = 0.0f};
    return o;
}

/* V of eq. 28, written independently of the module, for finite differences. */
static float potential(const cs_obstacle_t *o, float big_r, float small_r, float x, float y) {
    float ex = (x - o->x_m) / o->nu;
    float ey = (y - o->y_m) / o->xi;
    float d2 = ex * ex + ey * ey;
    float f = (d2 - big_r * big_r) / (d2 - small_r * small_r);
    float m = f < 0.0f ? f : 0.0f;
    return m * m;
}

static void test_no_output_at_or_outside_detection_radius(void) {
    cs_avoidance_config_t c = cfg_default();
    cs_obstacle_t o = circle_at(1.0f, 2.0f);
    cs_avoidance_out_t out;
    TEST_ASSERT_EQUAL_INT(0, cs_avoidance_compute(&c, 1.0f + 1.2f, 2.0f, &o, 1, &out));
    TEST_ASSERT_FALSE(out.active);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, out.vx_mps);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, out.vy_mps);
    TEST_ASSERT_EQUAL_INT(0, cs_avoidance_compute(&c, 5.0f, -3.0f, &o, 1, &out));
    TEST_ASSERT_EQUAL_INT(0, cs_avoidance_compute(&c, 5.0f, -3.0f, NULL, 0, &out));
}

static void test_repulsion_pushes_the_robot_away_from_the_obstacle(void) {
    cs_avoidance_config_t c = cfg_default();
    cs_obstacle_t o = circle_at(0.5f, -0.5f);
    const float dirs[4][2] = {{1.0f, 0.0f}, {0.0f, -1.0f}, {-0.6f, 0.8f}, {-0.8f, -0.6f}};
    for (int i = 0; i < 4; i++) {
        cs_avoidance_out_t out;
        float rx = 0.5f + 1.0f * dirs[i][0];
        float ry = -0.5f + 1.0f * dirs[i][1];
        TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, rx, ry, &o, 1, &out));
        TEST_ASSERT_TRUE(out.active);
        TEST_ASSERT_FALSE(out.inside_r);
        float speed = sqrtf(out.vx_mps * out.vx_mps + out.vy_mps * out.vy_mps);
        TEST_ASSERT_TRUE(speed > 0.1f);
        /* Parallel to the outward direction and pointing along it. */
        TEST_ASSERT_FLOAT_WITHIN(1e-4f, dirs[i][0], out.vx_mps / speed);
        TEST_ASSERT_FLOAT_WITHIN(1e-4f, dirs[i][1], out.vy_mps / speed);
        /* The gradient itself points toward the obstacle. */
        TEST_ASSERT_TRUE(out.grad_x_per_m * dirs[i][0] + out.grad_y_per_m * dirs[i][1] < 0.0f);
    }
}

static void test_gradient_matches_finite_difference_of_the_potential(void) {
    cs_avoidance_config_t c = cfg_default();
    c.gradient_limit_per_m = 1000.0f;
    cs_obstacle_t o = circle_at(0.0f, 0.0f);
    o.nu = 1.3f;
    o.xi = 0.8f;
    const float pts[3][2] = {{1.1f, 0.2f}, {-0.4f, 0.7f}, {0.6f, -0.55f}};
    const float h = 1e-3f;
    for (int i = 0; i < 3; i++) {
        cs_avoidance_out_t out;
        float x = pts[i][0], y = pts[i][1];
        TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, x, y, &o, 1, &out));
        float gx = (potential(&o, 1.2f, 0.6f, x + h, y) - potential(&o, 1.2f, 0.6f, x - h, y)) / (2.0f * h);
        float gy = (potential(&o, 1.2f, 0.6f, x, y + h) - potential(&o, 1.2f, 0.6f, x, y - h)) / (2.0f * h);
        float tol = 0.02f * (fabsf(gx) + fabsf(gy)) + 1e-3f;
        TEST_ASSERT_FLOAT_WITHIN(tol, gx, out.grad_x_per_m);
        TEST_ASSERT_FLOAT_WITHIN(tol, gy, out.grad_y_per_m);
        TEST_ASSERT_FLOAT_WITHIN(1e-5f, -0.05f * out.grad_x_per_m, out.vx_mps);
    }
}

static void test_gradient_is_saturated_near_the_avoidance_radius(void) {
    cs_avoidance_config_t c = cfg_default();
    cs_obstacle_t o = circle_at(0.0f, 0.0f);
    cs_avoidance_out_t out;
    TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, 0.0f, 0.61f, &o, 1, &out));
    TEST_ASSERT_FALSE(out.inside_r);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 0.0f, out.grad_x_per_m);
    TEST_ASSERT_FLOAT_WITHIN(1e-3f, -16.0f, out.grad_y_per_m);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 0.8f, out.vy_mps);
}

static void test_inside_avoidance_radius_is_an_emergency_with_full_repulsion(void) {
    cs_avoidance_config_t c = cfg_default();
    cs_obstacle_t o = circle_at(2.0f, 1.0f);
    cs_avoidance_out_t out;
    TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, 2.0f - 0.3f, 1.0f - 0.4f, &o, 1, &out));
    TEST_ASSERT_TRUE(out.inside_r);
    TEST_ASSERT_TRUE(out.active);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, -0.6f * 0.8f, out.vx_mps);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, -0.8f * 0.8f, out.vy_mps);
    /* Exactly at the centre the direction is a fixed choice, still full magnitude. */
    TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, 2.0f, 1.0f, &o, 1, &out));
    TEST_ASSERT_TRUE(out.inside_r);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 0.8f, sqrtf(out.vx_mps * out.vx_mps + out.vy_mps * out.vy_mps));
}

static void test_several_obstacles_are_summed(void) {
    cs_avoidance_config_t c = cfg_default();
    cs_obstacle_t obs[3] = {circle_at(1.0f, 0.0f), circle_at(0.0f, 1.05f), circle_at(9.0f, 9.0f)};
    cs_avoidance_out_t a, b, both;
    TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, 0.0f, 0.0f, &obs[0], 1, &a));
    TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, 0.0f, 0.0f, &obs[1], 1, &b));
    TEST_ASSERT_EQUAL_INT(2, cs_avoidance_compute(&c, 0.0f, 0.0f, obs, 3, &both));
    TEST_ASSERT_EQUAL_UINT8(2, both.active_count);
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, a.vx_mps + b.vx_mps, both.vx_mps);
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, a.vy_mps + b.vy_mps, both.vy_mps);
    TEST_ASSERT_TRUE(both.vx_mps < 0.0f && both.vy_mps < 0.0f);
    /* Two equal obstacles on opposite sides cancel. */
    cs_obstacle_t pair[2] = {circle_at(-0.9f, 0.0f), circle_at(0.9f, 0.0f)};
    TEST_ASSERT_EQUAL_INT(2, cs_avoidance_compute(&c, 0.0f, 0.0f, pair, 2, &both));
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, 0.0f, both.vx_mps);
}

static void test_sum_of_many_close_obstacles_stays_within_saturation(void) {
    cs_avoidance_config_t c = cfg_default();
    cs_obstacle_t obs[CS_AVOIDANCE_MAX_OBSTACLES];
    for (unsigned i = 0; i < CS_AVOIDANCE_MAX_OBSTACLES; i++) {
        obs[i] = circle_at(0.65f, 0.01f * (float)i);
    }
    cs_avoidance_out_t out;
    TEST_ASSERT_EQUAL_INT(8, cs_avoidance_compute(&c, 0.0f, 0.0f, obs, CS_AVOIDANCE_MAX_OBSTACLES, &out));
    float g = sqrtf(out.grad_x_per_m * out.grad_x_per_m + out.grad_y_per_m * out.grad_y_per_m);
    TEST_ASSERT_FLOAT_WITHIN(1e-3f, 16.0f, g);
    TEST_ASSERT_TRUE(out.vx_mps < 0.0f);
}

static void test_ellipse_stretch_sets_the_detection_shape(void) {
    cs_avoidance_config_t c = cfg_default();
    cs_obstacle_t o = circle_at(0.0f, 0.0f);
    o.nu = 2.0f; /* detection reaches 2.4 m along x, 1.2 m along y */
    o.detect_radius_m = 1.2f;
    o.avoid_radius_m = 0.6f;
    cs_avoidance_out_t out;
    TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, 2.0f, 0.0f, &o, 1, &out));
    TEST_ASSERT_TRUE(out.vx_mps > 0.0f);
    TEST_ASSERT_EQUAL_INT(0, cs_avoidance_compute(&c, 0.0f, 2.0f, &o, 1, &out));
    TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, 0.0f, 1.0f, &o, 1, &out));
    TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, 1.0f, 0.0f, &o, 1, &out));
    TEST_ASSERT_TRUE(out.inside_r); /* 1 m along x is d = 0.5 < r */
    /* Off-axis, the push follows the ellipse normal (x/nu^2, y/xi^2), not the radial line. */
    TEST_ASSERT_EQUAL_INT(1, cs_avoidance_compute(&c, 1.6f, 0.6f, &o, 1, &out));
    TEST_ASSERT_FLOAT_WITHIN(1e-3f, (1.6f / 4.0f) / 0.6f, out.vx_mps / out.vy_mps);
}

static void test_bad_obstacles_or_config_are_refused_with_zero_output(void) {
    cs_avoidance_config_t c = cfg_default();
    cs_obstacle_t obs[CS_AVOIDANCE_MAX_OBSTACLES + 1];
    for (unsigned i = 0; i <= CS_AVOIDANCE_MAX_OBSTACLES; i++) {
        obs[i] = circle_at(0.5f, 0.0f);
    }
    cs_avoidance_out_t out;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_avoidance_compute(&c, 0.0f, 0.0f, obs, 9, &out));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, out.vx_mps);
    obs[1].detect_radius_m = 0.5f; /* R below the default r */
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_avoidance_compute(&c, 0.0f, 0.0f, obs, 2, &out));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_obstacle_check(&c, &obs[1]));
    obs[1] = circle_at(0.5f, 0.0f);
    obs[1].xi = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_obstacle_check(&c, &obs[1]));
    obs[1] = circle_at(NAN, 0.0f);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_obstacle_check(&c, &obs[1]));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_avoidance_compute(&c, 0.0f, 0.0f, NULL, 1, &out));
    c.default_detect_radius_m = 0.6f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_avoidance_config_check(&c));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_no_output_at_or_outside_detection_radius);
    RUN_TEST(test_repulsion_pushes_the_robot_away_from_the_obstacle);
    RUN_TEST(test_gradient_matches_finite_difference_of_the_potential);
    RUN_TEST(test_gradient_is_saturated_near_the_avoidance_radius);
    RUN_TEST(test_inside_avoidance_radius_is_an_emergency_with_full_repulsion);
    RUN_TEST(test_several_obstacles_are_summed);
    RUN_TEST(test_sum_of_many_close_obstacles_stays_within_saturation);
    RUN_TEST(test_ellipse_stretch_sets_the_detection_shape);
    RUN_TEST(test_bad_obstacles_or_config_are_refused_with_zero_output);
    return UNITY_END();
}
