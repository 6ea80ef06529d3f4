/* Unity tests of firmware/core/cs_common.h: angle wrap, clamp, finiteness. Run on the host and on the Cortex-M4. */
#include <float.h>
#include <math.h>

#include "cs_common.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static void angle_inside_range_is_returned_unchanged(void) {
    TEST_ASSERT_EQUAL_FLOAT(0.0f, cs_wrap_pi_rad(0.0f));
    TEST_ASSERT_EQUAL_FLOAT(1.0f, cs_wrap_pi_rad(1.0f));
    TEST_ASSERT_EQUAL_FLOAT(-3.0f, cs_wrap_pi_rad(-3.0f));
}

static void pi_stays_pi_and_minus_pi_becomes_pi(void) {
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, CS_PI_F, cs_wrap_pi_rad(CS_PI_F));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, CS_PI_F, cs_wrap_pi_rad(-CS_PI_F));
}

static void angle_beyond_pi_wraps_by_whole_turns(void) {
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, -CS_PI_F + 0.5f, cs_wrap_pi_rad(CS_PI_F + 0.5f));
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, CS_PI_F - 0.5f, cs_wrap_pi_rad(-CS_PI_F - 0.5f));
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 0.25f, cs_wrap_pi_rad(0.25f + 10.0f * CS_TWO_PI_F));
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, -0.25f, cs_wrap_pi_rad(-0.25f - 7.0f * CS_TWO_PI_F));
}

static void wrapped_angle_lies_in_half_open_range_across_a_sweep(void) {
    for (int step = -2000; step <= 2000; step++) {
        float angle_rad = (float)step * 0.0173f;
        float wrapped_rad = cs_wrap_pi_rad(angle_rad);
        TEST_ASSERT_TRUE(wrapped_rad > -CS_PI_F);
        TEST_ASSERT_TRUE(wrapped_rad <= CS_PI_F);
        /* Same direction: the sine and cosine agree with the input's. */
        TEST_ASSERT_FLOAT_WITHIN(2e-4f, sinf(angle_rad), sinf(wrapped_rad));
        TEST_ASSERT_FLOAT_WITHIN(2e-4f, cosf(angle_rad), cosf(wrapped_rad));
    }
}

static void large_but_bounded_angle_wraps_into_range(void) {
    float wrapped_rad = cs_wrap_pi_rad(1.0e6f);
    TEST_ASSERT_TRUE(wrapped_rad > -CS_PI_F);
    TEST_ASSERT_TRUE(wrapped_rad <= CS_PI_F);
}

static void non_finite_or_huge_angle_is_returned_unchanged(void) {
    TEST_ASSERT_FLOAT_IS_NAN(cs_wrap_pi_rad(NAN));
    TEST_ASSERT_FLOAT_IS_INF(cs_wrap_pi_rad(INFINITY));
    TEST_ASSERT_FLOAT_IS_NEG_INF(cs_wrap_pi_rad(-INFINITY));
    TEST_ASSERT_EQUAL_FLOAT(3.0e9f, cs_wrap_pi_rad(3.0e9f));
    TEST_ASSERT_EQUAL_FLOAT(-3.0e9f, cs_wrap_pi_rad(-3.0e9f));
}

static void clamp_limits_to_bounds_and_passes_inside_values(void) {
    TEST_ASSERT_EQUAL_FLOAT(-1.0f, cs_clamp_f(-5.0f, -1.0f, 1.0f));
    TEST_ASSERT_EQUAL_FLOAT(1.0f, cs_clamp_f(5.0f, -1.0f, 1.0f));
    TEST_ASSERT_EQUAL_FLOAT(0.25f, cs_clamp_f(0.25f, -1.0f, 1.0f));
    TEST_ASSERT_EQUAL_FLOAT(-1.0f, cs_clamp_f(-1.0f, -1.0f, 1.0f));
    TEST_ASSERT_EQUAL_FLOAT(2.0f, cs_clamp_f(7.0f, 2.0f, 2.0f));
}

static void clamp_of_infinity_gives_the_bound(void) {
    TEST_ASSERT_EQUAL_FLOAT(1.0f, cs_clamp_f(INFINITY, -1.0f, 1.0f));
    TEST_ASSERT_EQUAL_FLOAT(-1.0f, cs_clamp_f(-INFINITY, -1.0f, 1.0f));
}

static void finite_values_are_finite_including_extremes(void) {
    TEST_ASSERT_TRUE(cs_is_finite_f(0.0f));
    TEST_ASSERT_TRUE(cs_is_finite_f(-1.5f));
    TEST_ASSERT_TRUE(cs_is_finite_f(FLT_MAX));
    TEST_ASSERT_TRUE(cs_is_finite_f(-FLT_MAX));
    TEST_ASSERT_TRUE(cs_is_finite_f(FLT_MIN));
}

static void nan_and_infinities_are_not_finite(void) {
    TEST_ASSERT_FALSE(cs_is_finite_f(NAN));
    TEST_ASSERT_FALSE(cs_is_finite_f(INFINITY));
    TEST_ASSERT_FALSE(cs_is_finite_f(-INFINITY));
}

static void decimal_whole_numbers_parse_up_to_the_limit(void) {
    uint64_t v = 7u;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_parse_u64_dec("0", 10u, &v));
    TEST_ASSERT_TRUE(v == 0u);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_parse_u64_dec("281474976710655", 0xFFFFFFFFFFFFull, &v));
    TEST_ASSERT_TRUE(v == 0xFFFFFFFFFFFFull);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_parse_u64_dec("18446744073709551615", UINT64_MAX, &v));
    TEST_ASSERT_TRUE(v == UINT64_MAX);
}

static void bad_or_too_large_numbers_are_refused_and_leave_the_output(void) {
    uint64_t v = 7u;
    const char *bad[] = {"", "-1", "+1", " 1", "1 ", "1.5", "0x10", "281474976710656", "18446744073709551616",
                         "000000000000000000001"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_parse_u64_dec(bad[i], 0xFFFFFFFFFFFFull, &v));
        TEST_ASSERT_TRUE(v == 7u);
    }
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_parse_u64_dec(NULL, 10u, &v));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_parse_u64_dec("1", 10u, NULL));
}

static void a_limit_below_nine_refuses_larger_single_digits(void) {
    uint64_t v = 7u;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_parse_u64_dec("4", 4u, &v));
    TEST_ASSERT_TRUE(v == 4u);
    const char *bad[] = {"5", "9", "10", "40"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_parse_u64_dec(bad[i], 4u, &v));
        TEST_ASSERT_TRUE(v == 4u);
    }
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_parse_u64_dec("1", 0u, &v));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(angle_inside_range_is_returned_unchanged);
    RUN_TEST(pi_stays_pi_and_minus_pi_becomes_pi);
    RUN_TEST(angle_beyond_pi_wraps_by_whole_turns);
    RUN_TEST(wrapped_angle_lies_in_half_open_range_across_a_sweep);
    RUN_TEST(large_but_bounded_angle_wraps_into_range);
    RUN_TEST(non_finite_or_huge_angle_is_returned_unchanged);
    RUN_TEST(clamp_limits_to_bounds_and_passes_inside_values);
    RUN_TEST(clamp_of_infinity_gives_the_bound);
    RUN_TEST(finite_values_are_finite_including_extremes);
    RUN_TEST(nan_and_infinities_are_not_finite);
    RUN_TEST(decimal_whole_numbers_parse_up_to_the_limit);
    RUN_TEST(bad_or_too_large_numbers_are_refused_and_leave_the_output);
    RUN_TEST(a_limit_below_nine_refuses_larger_single_digits);
    return UNITY_END();
}
