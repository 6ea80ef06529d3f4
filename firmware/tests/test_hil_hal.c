/* Unity tests of the HIL-fed HAL: no readings before the first sensor message, values and time from it, each UWB
   fix handed out once, refused messages change nothing, motor duties clamped and recorded. */
#include <math.h>

#include "hil_hal.h"
#include "unity.h"

static cs_hil_hal_t hh;
static cs_hal_t hal;

void setUp(void) {
    cs_hil_hal_init(&hh);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_hil_hal_fill(&hh, &hal));
}
void tearDown(void) {}

static cs_hil_sensors_t sample(uint64_t time_us, bool uwb) {
    cs_hil_sensors_t s = {time_us, -12, 3400, 0.25f, -1.5f, 2.0f, -3.0f, uwb};
    return s;
}

static void test_sensor_reads_fail_until_the_first_message(void) {
    int32_t l = 0;
    int32_t r = 0;
    float f = 0.0f;
    float g = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_STATE, hal.encoders_read(hal.user, &l, &r));
    TEST_ASSERT_EQUAL_INT(CS_ERR_STATE, hal.gyro_read(hal.user, &f));
    TEST_ASSERT_EQUAL_INT(CS_ERR_STATE, hal.compass_read(hal.user, &f));
    TEST_ASSERT_EQUAL_INT(CS_ERR_STATE, hal.uwb_read(hal.user, &f, &g));
    TEST_ASSERT_EQUAL_UINT64(0u, hal.time_us(hal.user));
    TEST_ASSERT_NULL(hal.radio_write);
    TEST_ASSERT_NULL(hal.can_read);
}

static void test_readings_and_time_come_from_the_last_message(void) {
    cs_hil_sensors_t s = sample(20000u, false);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_hil_hal_set_sensors(&hh, &s));
    int32_t l = 0;
    int32_t r = 0;
    float f = 0.0f;
    TEST_ASSERT_EQUAL_UINT64(20000u, hal.time_us(hal.user));
    TEST_ASSERT_EQUAL_INT(CS_OK, hal.encoders_read(hal.user, &l, &r));
    TEST_ASSERT_EQUAL_INT32(-12, l);
    TEST_ASSERT_EQUAL_INT32(3400, r);
    TEST_ASSERT_EQUAL_INT(CS_OK, hal.gyro_read(hal.user, &f));
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 0.25f, f);
    TEST_ASSERT_EQUAL_INT(CS_OK, hal.compass_read(hal.user, &f));
    TEST_ASSERT_FLOAT_WITHIN(0.0f, -1.5f, f);
}

static void test_each_uwb_fix_is_read_once(void) {
    cs_hil_sensors_t s = sample(10000u, true);
    float x = 0.0f;
    float y = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_hil_hal_set_sensors(&hh, &s));
    TEST_ASSERT_EQUAL_INT(1, hal.uwb_read(hal.user, &x, &y));
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 2.0f, x);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, -3.0f, y);
    TEST_ASSERT_EQUAL_INT(0, hal.uwb_read(hal.user, &x, &y));
    s = sample(20000u, false);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_hil_hal_set_sensors(&hh, &s));
    TEST_ASSERT_EQUAL_INT(0, hal.uwb_read(hal.user, &x, &y));
}

static void test_non_finite_or_backward_messages_are_refused_and_change_nothing(void) {
    cs_hil_sensors_t s = sample(30000u, false);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_hil_hal_set_sensors(&hh, &s));
    cs_hil_sensors_t bad = sample(40000u, false);
    bad.gyro_z_radps = NAN;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_hil_hal_set_sensors(&hh, &bad));
    bad = sample(40000u, true);
    bad.uwb_x_m = INFINITY;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_hil_hal_set_sensors(&hh, &bad));
    bad = sample(20000u, false);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_hil_hal_set_sensors(&hh, &bad));
    TEST_ASSERT_EQUAL_UINT32(3u, hh.rejected);
    TEST_ASSERT_EQUAL_UINT64(30000u, hal.time_us(hal.user));
    float f = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_OK, hal.gyro_read(hal.user, &f));
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 0.25f, f);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_hil_hal_set_sensors(&hh, NULL));
}

static void test_motor_duties_are_clamped_and_nan_becomes_zero(void) {
    hal.motors_set(hal.user, 1.7f, -0.25f);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 1.0f, hh.left_duty);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, -0.25f, hh.right_duty);
    hal.motors_set(hal.user, NAN, -3.0f);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, 0.0f, hh.left_duty);
    TEST_ASSERT_FLOAT_WITHIN(0.0f, -1.0f, hh.right_duty);
    TEST_ASSERT_EQUAL_UINT32(2u, hh.motor_sets);
}

static void test_wall_clock_time_never_goes_backwards(void) {
    cs_hil_hal_set_time(&hh, 5000u);
    cs_hil_hal_set_time(&hh, 4000u);
    TEST_ASSERT_EQUAL_UINT64(5000u, hal.time_us(hal.user));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_hil_hal_fill(NULL, &hal));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_sensor_reads_fail_until_the_first_message);
    RUN_TEST(test_readings_and_time_come_from_the_last_message);
    RUN_TEST(test_each_uwb_fix_is_read_once);
    RUN_TEST(test_non_finite_or_backward_messages_are_refused_and_change_nothing);
    RUN_TEST(test_motor_duties_are_clamped_and_nan_becomes_zero);
    RUN_TEST(test_wall_clock_time_never_goes_backwards);
    return UNITY_END();
}
