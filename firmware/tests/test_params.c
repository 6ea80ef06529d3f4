/* Unity tests of the parameter table: names, defaults, range checks, lookups by name and index. */
#include <math.h>
#include <string.h>

#include "params.h"
#include "unity.h"

void setUp(void) {}
void tearDown(void) {}

static void test_every_name_fits_mavlink_and_is_unique_and_every_default_is_in_range(void) {
    for (size_t i = 0; i < CS_PARAM_COUNT; i++) {
        const cs_param_def_t *d = cs_params_def(i);
        TEST_ASSERT_NOT_NULL(d);
        size_t len = strlen(d->name);
        TEST_ASSERT_TRUE(len > 0 && len <= CS_PARAM_NAME_MAX);
        TEST_ASSERT_TRUE(d->min <= d->default_value && d->default_value <= d->max);
        TEST_ASSERT_EQUAL_INT((int)i, cs_params_find(d->name));
    }
    TEST_ASSERT_NULL(cs_params_def(CS_PARAM_COUNT));
}

static void test_init_gives_defaults_and_get_by_name_finds_them(void) {
    cs_params_t p;
    cs_params_init(&p);
    float v = 0.0f;
    int idx = cs_params_find("WD_TIMEOUT");
    TEST_ASSERT_EQUAL_INT(CS_PARAM_WD_TIMEOUT, idx);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_params_get(&p, (size_t)idx, &v));
    TEST_ASSERT_EQUAL_FLOAT(0.5f, v);
    TEST_ASSERT_EQUAL_FLOAT(0.5f, cs_param(&p, CS_PARAM_WD_TIMEOUT));
}

static void test_name_lookup_reads_a_16_char_field_without_terminator(void) {
    /* A MAVLink param_id field: 16 chars, NUL-padded when shorter, followed here by junk. */
    char field[20];
    memset(field, 'Z', sizeof field);
    memcpy(field, "EST_GATE_UWB", 12);
    field[12] = '\0';
    TEST_ASSERT_EQUAL_INT(CS_PARAM_EST_GATE_UWB, cs_params_find(field));
    TEST_ASSERT_EQUAL_INT(CS_ERR_NOT_FOUND, cs_params_find("EST_GATE"));
    TEST_ASSERT_EQUAL_INT(CS_ERR_NOT_FOUND, cs_params_find("NO_SUCH_PARAM"));
    TEST_ASSERT_EQUAL_INT(CS_ERR_NOT_FOUND, cs_params_find(NULL));
    memset(field, 'Q', sizeof field); /* 16 chars and no NUL at all: compared within 16, not found, no overread */
    TEST_ASSERT_EQUAL_INT(CS_ERR_NOT_FOUND, cs_params_find(field));
}

static void test_set_in_range_changes_the_value(void) {
    cs_params_t p;
    cs_params_init(&p);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_params_set(&p, CS_PARAM_WHL_KP, 0.2f));
    TEST_ASSERT_EQUAL_FLOAT(0.2f, cs_param(&p, CS_PARAM_WHL_KP));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_params_set(&p, CS_PARAM_WHL_KP, 1.0f)); /* max is inclusive */
}

static void test_set_out_of_range_or_not_finite_is_refused_and_changes_nothing(void) {
    cs_params_t p;
    cs_params_init(&p);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_params_set(&p, CS_PARAM_WD_TIMEOUT, 0.0f));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_params_set(&p, CS_PARAM_WD_TIMEOUT, 11.0f));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_params_set(&p, CS_PARAM_WD_TIMEOUT, NAN));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_params_set(&p, CS_PARAM_WD_TIMEOUT, INFINITY));
    TEST_ASSERT_EQUAL_FLOAT(0.5f, cs_param(&p, CS_PARAM_WD_TIMEOUT));
    TEST_ASSERT_EQUAL_INT(CS_ERR_NOT_FOUND, cs_params_set(&p, CS_PARAM_COUNT, 1.0f));
    float v = 0.0f;
    TEST_ASSERT_EQUAL_INT(CS_ERR_NOT_FOUND, cs_params_get(&p, CS_PARAM_COUNT, &v));
}

static void test_avoid_radius_must_stay_below_detect_radius(void) {
    cs_params_t p;
    cs_params_init(&p);
    TEST_ASSERT_EQUAL_INT(CS_ERR_REJECTED, cs_params_set(&p, CS_PARAM_AV_R_AVOID, 1.2f));
    TEST_ASSERT_EQUAL_INT(CS_ERR_REJECTED, cs_params_set(&p, CS_PARAM_AV_R_DETECT, 0.5f));
    TEST_ASSERT_EQUAL_FLOAT(0.6f, cs_param(&p, CS_PARAM_AV_R_AVOID));
    TEST_ASSERT_EQUAL_FLOAT(1.2f, cs_param(&p, CS_PARAM_AV_R_DETECT));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_params_set(&p, CS_PARAM_AV_R_DETECT, 2.0f));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_params_set(&p, CS_PARAM_AV_R_AVOID, 1.2f));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_every_name_fits_mavlink_and_is_unique_and_every_default_is_in_range);
    RUN_TEST(test_init_gives_defaults_and_get_by_name_finds_them);
    RUN_TEST(test_name_lookup_reads_a_16_char_field_without_terminator);
    RUN_TEST(test_set_in_range_changes_the_value);
    RUN_TEST(test_set_out_of_range_or_not_finite_is_refused_and_changes_nothing);
    RUN_TEST(test_avoid_radius_must_stay_below_detect_radius);
    return UNITY_END();
}
