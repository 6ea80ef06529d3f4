/* Unity tests of the scheduler: dividers, dt from the rate, refusals. */
#include "scheduler.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static void test_one_second_of_ticks_runs_each_rate_its_number_of_times(void) {
    cs_scheduler_t s;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_init(&s, CS_SCHEDULER_BASE_HZ));
    int control = cs_scheduler_add(&s, "control", CS_RATE_CONTROL_HZ);
    int telemetry = cs_scheduler_add(&s, "telemetry", CS_RATE_TELEMETRY_HZ);
    int heartbeat = cs_scheduler_add(&s, "heartbeat", CS_RATE_HEARTBEAT_HZ);
    TEST_ASSERT_EQUAL_INT(0, control);
    TEST_ASSERT_EQUAL_INT(1, telemetry);
    TEST_ASSERT_EQUAL_INT(2, heartbeat);
    int n_control = 0, n_telemetry = 0, n_heartbeat = 0;
    int last_telemetry_tick = -1;
    for (int k = 0; k < 100; k++) {
        cs_scheduler_tick(&s);
        n_control += cs_scheduler_due(&s, control) ? 1 : 0;
        n_heartbeat += cs_scheduler_due(&s, heartbeat) ? 1 : 0;
        if (cs_scheduler_due(&s, telemetry)) {
            if (last_telemetry_tick >= 0) {
                TEST_ASSERT_EQUAL_INT(5, k - last_telemetry_tick);
            }
            last_telemetry_tick = k;
            n_telemetry++;
        }
        if (k == 0) {
            TEST_ASSERT_TRUE(cs_scheduler_due(&s, heartbeat)); /* everything runs on the first tick */
        }
    }
    TEST_ASSERT_EQUAL_INT(100, n_control);
    TEST_ASSERT_EQUAL_INT(20, n_telemetry);
    TEST_ASSERT_EQUAL_INT(1, n_heartbeat);
    TEST_ASSERT_EQUAL_UINT32(20, s.rates[telemetry].runs);
}

static void test_dt_comes_from_the_rate(void) {
    cs_scheduler_t s;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_init(&s, 100u));
    int control = cs_scheduler_add(&s, "control", 100u);
    int telemetry = cs_scheduler_add(&s, "telemetry", 20u);
    TEST_ASSERT_FLOAT_WITHIN(1e-7f, 0.01f, cs_scheduler_dt_s(&s, control));
    TEST_ASSERT_FLOAT_WITHIN(1e-7f, 0.05f, cs_scheduler_dt_s(&s, telemetry));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, cs_scheduler_dt_s(&s, 7));
    TEST_ASSERT_FALSE(cs_scheduler_due(&s, -1));
}

static void test_rates_are_found_by_name(void) {
    cs_scheduler_t s;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_init(&s, 100u));
    TEST_ASSERT_EQUAL_INT(0, cs_scheduler_add(&s, "control", 100u));
    TEST_ASSERT_EQUAL_INT(1, cs_scheduler_add(&s, "heartbeat", 1u));
    TEST_ASSERT_EQUAL_INT(1, cs_scheduler_find(&s, "heartbeat"));
    TEST_ASSERT_EQUAL_INT(CS_ERR_NOT_FOUND, cs_scheduler_find(&s, "telemetry"));
}

static void test_rate_that_does_not_divide_the_base_or_repeats_a_name_is_refused(void) {
    cs_scheduler_t s;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_init(&s, 100u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_add(&s, "odd", 30u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_add(&s, "fast", 200u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_add(&s, "zero", 0u));
    TEST_ASSERT_EQUAL_INT(0, cs_scheduler_add(&s, "a", 50u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_STATE, cs_scheduler_add(&s, "a", 10u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_init(&s, 0u));
}

static void test_table_full_is_refused(void) {
    cs_scheduler_t s;
    static const char *const names[] = {"r0", "r1", "r2", "r3", "r4", "r5", "r6", "r7", "r8"};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_init(&s, 100u));
    for (unsigned i = 0; i < CS_SCHEDULER_MAX_RATES; i++) {
        TEST_ASSERT_EQUAL_INT((int)i, cs_scheduler_add(&s, names[i], 10u));
    }
    TEST_ASSERT_EQUAL_INT(CS_ERR_CAPACITY, cs_scheduler_add(&s, names[8], 10u));
}

static void test_a_new_divider_takes_effect_after_the_present_period(void) {
    cs_scheduler_t s;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_init(&s, 100u));
    int telemetry = cs_scheduler_add(&s, "telemetry", 20u);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_set_divider(&s, telemetry, 10u));
    int due = 0;
    for (int k = 0; k < 100; k++) {
        cs_scheduler_tick(&s);
        due += cs_scheduler_due(&s, telemetry) ? 1 : 0;
    }
    TEST_ASSERT_EQUAL_INT(10, due);
    TEST_ASSERT_FLOAT_WITHIN(1e-7f, 0.1f, cs_scheduler_dt_s(&s, telemetry));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_set_divider(&s, telemetry, 0u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_set_divider(&s, telemetry, 101u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_set_divider(&s, 5, 10u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_set_divider(NULL, telemetry, 10u));
}

/* The first tick on which each of ten slots' 10 Hz rate is due, and that it keeps its rate afterwards. */
static void test_staggered_slots_send_in_distinct_ticks_at_the_same_rate(void) {
    uint32_t first_due[10];
    for (uint32_t slot = 0; slot < 10u; slot++) {
        cs_scheduler_t s;
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_init(&s, 100u));
        const int id = cs_scheduler_add(&s, "telemetry", 10u);
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_stagger(&s, id, slot));
        first_due[slot] = 1000u;
        uint32_t runs = 0;
        for (uint32_t tick = 0; tick < 100u; tick++) {
            cs_scheduler_tick(&s);
            if (cs_scheduler_due(&s, id)) {
                first_due[slot] = first_due[slot] < tick ? first_due[slot] : tick;
                runs++;
            }
        }
        TEST_ASSERT_EQUAL_UINT32(10u, runs);
        TEST_ASSERT_EQUAL_UINT32((slot * CS_SCHEDULER_STAGGER_TICKS) % 10u, first_due[slot]);
        for (uint32_t other = 0; other < slot; other++) {
            TEST_ASSERT_NOT_EQUAL(first_due[other], first_due[slot]);
        }
    }
    cs_scheduler_t s;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_scheduler_init(&s, 100u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_stagger(&s, 0, 1u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_scheduler_stagger(NULL, 0, 1u));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_one_second_of_ticks_runs_each_rate_its_number_of_times);
    RUN_TEST(test_dt_comes_from_the_rate);
    RUN_TEST(test_rates_are_found_by_name);
    RUN_TEST(test_rate_that_does_not_divide_the_base_or_repeats_a_name_is_refused);
    RUN_TEST(test_table_full_is_refused);
    RUN_TEST(test_a_new_divider_takes_effect_after_the_present_period);
    RUN_TEST(test_staggered_slots_send_in_distinct_ticks_at_the_same_rate);
    return UNITY_END();
}
