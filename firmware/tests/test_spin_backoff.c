/* Unity tests of the spin backoff: one contended spin is noise, two in a row pause spinning, pauses double while
   the contention lasts and reset after an uncontended spin. */
#include "spin_backoff.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

/* Waits that sleep at once from now until the next wait that may spin (bounded by limit). */
static uint32_t sleeping_waits(cs_spin_backoff_t *b, uint32_t limit) {
    uint32_t n = 0u;
    while (n < limit && !cs_spin_backoff_may_spin(b)) {
        n++;
    }
    return n;
}

static void test_spinning_is_allowed_until_contention_is_reported(void) {
    cs_spin_backoff_t b;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_spin_backoff_init(&b));
    for (int i = 0; i < 1000; i++) {
        TEST_ASSERT_TRUE(cs_spin_backoff_may_spin(&b));
        cs_spin_backoff_report(&b, false);
    }
}

static void test_one_contended_spin_alone_is_noise(void) {
    cs_spin_backoff_t b;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_spin_backoff_init(&b));
    for (int i = 0; i < 10; i++) {
        TEST_ASSERT_TRUE(cs_spin_backoff_may_spin(&b));
        cs_spin_backoff_report(&b, i % 2 == 0); /* contended, then not, alternately: never two in a row */
    }
    TEST_ASSERT_TRUE(cs_spin_backoff_may_spin(&b));
}

static void test_two_in_a_row_pause_and_pauses_double_up_to_the_maximum(void) {
    cs_spin_backoff_t b;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_spin_backoff_init(&b));
    TEST_ASSERT_TRUE(cs_spin_backoff_may_spin(&b));
    cs_spin_backoff_report(&b, true);
    TEST_ASSERT_TRUE(cs_spin_backoff_may_spin(&b));
    cs_spin_backoff_report(&b, true);
    TEST_ASSERT_EQUAL_UINT32(CS_SPIN_BACKOFF_MIN_WAITS, sleeping_waits(&b, 100000u));
    uint32_t expected = 2u * CS_SPIN_BACKOFF_MIN_WAITS;
    for (int round = 0; round < 10; round++) { /* contended again at once after every pause */
        cs_spin_backoff_report(&b, true);
        TEST_ASSERT_EQUAL_UINT32(expected, sleeping_waits(&b, 100000u));
        expected = expected < CS_SPIN_BACKOFF_MAX_WAITS ? 2u * expected : CS_SPIN_BACKOFF_MAX_WAITS;
    }
    TEST_ASSERT_EQUAL_UINT32(CS_SPIN_BACKOFF_MAX_WAITS, expected);
}

static void test_an_uncontended_spin_resets_the_pause(void) {
    cs_spin_backoff_t b;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_spin_backoff_init(&b));
    cs_spin_backoff_report(&b, true);
    cs_spin_backoff_report(&b, true);
    (void)sleeping_waits(&b, 100000u); /* sleeps out the pause; its length is another test's */
    cs_spin_backoff_report(&b, true);
    TEST_ASSERT_EQUAL_UINT32(2u * CS_SPIN_BACKOFF_MIN_WAITS, sleeping_waits(&b, 100000u));
    cs_spin_backoff_report(&b, false);
    cs_spin_backoff_report(&b, true); /* one alone again: no pause */
    TEST_ASSERT_TRUE(cs_spin_backoff_may_spin(&b));
    cs_spin_backoff_report(&b, true);
    TEST_ASSERT_EQUAL_UINT32(CS_SPIN_BACKOFF_MIN_WAITS, sleeping_waits(&b, 100000u));
}

static void test_null_is_refused_and_never_spins(void) {
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_spin_backoff_init(NULL));
    TEST_ASSERT_FALSE(cs_spin_backoff_may_spin(NULL));
    cs_spin_backoff_report(NULL, true);
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_spinning_is_allowed_until_contention_is_reported);
    RUN_TEST(test_one_contended_spin_alone_is_noise);
    RUN_TEST(test_two_in_a_row_pause_and_pauses_double_up_to_the_maximum);
    RUN_TEST(test_an_uncontended_spin_resets_the_pause);
    RUN_TEST(test_null_is_refused_and_never_spins);
    return UNITY_END();
}
