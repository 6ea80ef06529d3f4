/* Unity tests of cs_app_step, the one lockstep step every port runs, on a fake in-memory port: the order of a step
   (sensors, radio, CAN, tick between its hooks, answer), draining to the totals and never beyond, a port timeout
   that leaves the step pending and a later call that resumes it, the read bound, a malformed CAN datagram, a port
   that breaks its contract, a HIL link that brings garbage, a partial message or closes, a failed answer, and the
   CPU load a port reports. */
#include <string.h>

#include "app.h"
/* What the robot writes in these tests (a few steps' telemetry) fits in less than the default: room for the fake. */
#define TLS_RADIO_CAP 768u
#define TLS_CAN_CAP 12u
#include "test_link_support.h"
#include "unity.h"

#define STEP_US CS_CONTROL_PERIOD_US
#define FAKE_FRAMES 8u
#define ORDER_MAX 64u

/* The port's side: what the HIL link, the radio and CAN bring, what the step wrote, and the order of its calls. */
typedef struct {
    uint8_t hil[256];
    size_t hil_length, hil_offset;
    size_t hil_chunk;           /* bytes one hil_read hands over at most */
    int hil_result;             /* when not 0: what hil_read returns once the bytes are gone (0 there: none yet) */
    uint8_t radio[384];
    size_t radio_length, radio_offset;
    size_t radio_step_end;      /* radio_read must never ask beyond this offset (the step's total) */
    int radio_result_when_empty; /* 0 (none yet) or an error such as CS_ERR_TIMEOUT */
    size_t radio_extra;         /* a broken port: hands over this many bytes more than asked */
    uint32_t radio_reads;
    cs_canfd_frame_t frames[FAKE_FRAMES];
    int frame_results[FAKE_FRAMES]; /* 1, or CS_ERR_PROTOCOL for a malformed datagram */
    size_t frame_count, frame_offset;
    uint8_t answer[64];          /* a CS_HIL_ACTUATORS is at most 38 bytes */
    size_t answer_length;
    uint32_t answers;
    int write_result;           /* when not 0: what hil_write returns instead of taking the answer */
    bool report_load;
    uint32_t load_dpct;
    char order[ORDER_MAX + 1u]; /* h hil_read, r radio_read, c can_read, b tick_begin, e tick_end, w hil_write */
    size_t order_length;
} fake_port_t;

static tls_t t;
static cs_app_t app;
static fake_port_t fp;
static cs_mav_tx_t hil_tx;
static cs_canfd_tx_t station_can;
static cs_app_port_t port;
static uint32_t radio_total; /* radio bytes the HIL handed to the robot so far */
static uint32_t can_total;

static void note(char what) {
    if (fp.order_length < ORDER_MAX) {
        fp.order[fp.order_length++] = what;
    }
}

static size_t take(const uint8_t *from, size_t length, size_t *offset, uint8_t *buffer, size_t capacity) {
    const size_t n = length - *offset < capacity ? length - *offset : capacity;
    memcpy(buffer, from + *offset, n);
    *offset += n;
    return n;
}

static int fake_hil_read(void *user, uint8_t *buffer, size_t capacity) {
    fake_port_t *f = user;
    note('h');
    if (f->hil_offset >= f->hil_length) {
        return f->hil_result;
    }
    return (int)take(f->hil, f->hil_length, &f->hil_offset, buffer, capacity < f->hil_chunk ? capacity : f->hil_chunk);
}

static int fake_radio_read(void *user, uint8_t *buffer, size_t capacity) {
    fake_port_t *f = user;
    note('r');
    f->radio_reads++;
    TEST_ASSERT_TRUE_MESSAGE(f->radio_offset + capacity <= f->radio_step_end, "the step asked beyond its total");
    if (f->radio_offset >= f->radio_length) {
        return f->radio_result_when_empty;
    }
    const size_t n = take(f->radio, f->radio_length, &f->radio_offset, buffer, capacity);
    return (int)(n + f->radio_extra);
}

static int fake_can_read(void *user, cs_canfd_frame_t *frame) {
    fake_port_t *f = user;
    note('c');
    if (f->frame_offset >= f->frame_count) {
        return 0;
    }
    *frame = f->frames[f->frame_offset];
    return f->frame_results[f->frame_offset++];
}

static int fake_hil_write(void *user, const uint8_t *bytes, size_t length) {
    fake_port_t *f = user;
    note('w');
    if (f->write_result != 0) {
        return f->write_result;
    }
    TEST_ASSERT_TRUE(length <= sizeof f->answer);
    memcpy(f->answer, bytes, length);
    f->answer_length = length;
    f->answers++;
    return (int)length;
}

static void fake_tick_begin(void *user) {
    (void)user; /* the fake's order is global to the test */
    note('b');
}

static bool fake_tick_end(void *user, uint32_t *cpu_load_dpct) {
    fake_port_t *f = user;
    note('e');
    *cpu_load_dpct = f->load_dpct;
    return f->report_load;
}

void setUp(void) {
    tls_init(&t);
    cs_app_config_t cfg;
    cs_app_config_default(&cfg);
    cfg.link.key = tls_key;
    cfg.link.boot_nonce = TLS_NONCE;
    cfg.link.use_can = true;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_app_init(&app, &cfg, &t.io));
    const cs_mav_tx_cfg_t hc = {CS_SYSTEM_ID_POSITIONING, CS_COMPONENT_ID_POSITIONING, 0u, 0u, NULL};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&hil_tx, &hc));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&station_can, TLS_STATION_SYSID));
    memset(&fp, 0, sizeof fp);
    fp.hil_chunk = sizeof fp.hil;
    port = (cs_app_port_t){.user = &fp, .hil_read = fake_hil_read, .hil_write = fake_hil_write,
                           .radio_read = fake_radio_read, .can_read = fake_can_read,
                           .tick_begin = fake_tick_begin, .tick_end = fake_tick_end};
    radio_total = 0u;
    can_total = 0u;
}
void tearDown(void) {}

/* The station's last packed packet (t.packet) goes to the robot's radio in this step. */
static void radio_carries_packet(void) {
    TEST_ASSERT_TRUE(fp.radio_length + t.packet_len <= sizeof fp.radio);
    memcpy(fp.radio + fp.radio_length, t.packet, t.packet_len);
    fp.radio_length += t.packet_len;
    radio_total += (uint32_t)t.packet_len;
}

/* ... or to CAN, cut into frames by the station's own sender. */
static void can_carries_packet(void) {
    cs_canfd_frame_t frames[CS_CANFD_FRAMES_PER_PACKET];
    const int n = cs_canfd_tx_segment(&station_can, CS_CANFD_PRIO_COMMAND, t.packet, t.packet_len, frames,
                                      CS_CANFD_FRAMES_PER_PACKET);
    TEST_ASSERT_TRUE(n > 0 && fp.frame_count + (size_t)n <= FAKE_FRAMES);
    for (int i = 0; i < n; i++) {
        fp.frames[fp.frame_count] = frames[i];
        fp.frame_results[fp.frame_count++] = 1;
    }
    can_total += (uint32_t)n;
}

/* The HIL's CS_HIL_SENSORS for time_us with the present totals, appended to what the HIL link brings. */
static void hil_sends_sensors(uint64_t time_us) {
    mavlink_cs_hil_sensors_t m;
    memset(&m, 0, sizeof m);
    m.sim_time_us = time_us;
    m.radio_rx_bytes_total = radio_total;
    m.can_rx_frames_total = can_total;
    if (fp.hil_offset == fp.hil_length) { /* all taken: the link's buffer starts over */
        fp.hil_offset = 0u;
        fp.hil_length = 0u;
    }
    const int n = cs_mav_tx_pack(&hil_tx, MAVLINK_MSG_ID_CS_HIL_SENSORS, &m, sizeof m, 0u, fp.hil + fp.hil_length,
                                 sizeof fp.hil - fp.hil_length);
    TEST_ASSERT_TRUE(n > 0);
    fp.hil_length += (size_t)n;
    fp.radio_step_end = fp.radio_offset + (radio_total - app.lockstep.radio_rx_bytes);
}

static mavlink_cs_hil_actuators_t decode_answer(void) {
    cs_mav_rx_t rx;
    cs_mav_parser_t parser;
    const cs_mav_rx_cfg_t rc = {NULL, NULL, 0u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &rc));
    cs_mav_parser_reset(&parser);
    mavlink_message_t msg;
    size_t used = 0u;
    TEST_ASSERT_EQUAL_INT(1, cs_mav_rx_bytes(&rx, &parser, fp.answer, fp.answer_length, &used, &msg));
    TEST_ASSERT_EQUAL_UINT32(MAVLINK_MSG_ID_CS_HIL_ACTUATORS, msg.msgid);
    mavlink_cs_hil_actuators_t a;
    mavlink_msg_cs_hil_actuators_decode(&msg, &a);
    return a;
}

static void test_a_step_drains_radio_then_can_to_the_totals_ticks_and_answers_last(void) {
    t.station_time_us = 0u;
    tls_session_open(&t, &t.signer, 1u, TLS_NONCE, 1u); /* on the radio: arms the robot */
    radio_carries_packet();
    mavlink_cs_velocity_broadcast_t cmd;
    tls_velocity(&cmd, 7u, 0x7u, 0.3f); /* robots 1..3 */
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
    can_carries_packet(); /* on CAN: taken only because the radio's opening came first */
    hil_sends_sensors(0u);
    tls_pack(&t, &t.signer, MAVLINK_MSG_ID_CS_VELOCITY_BROADCAST, &cmd, sizeof cmd);
    const size_t next_step_bytes = t.packet_len;
    memcpy(fp.radio + fp.radio_length, t.packet, t.packet_len); /* already there, but the next step's */
    fp.radio_length += t.packet_len;

    TEST_ASSERT_EQUAL_INT(1, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_STRING_LEN("hr", fp.order, 2u);
    TEST_ASSERT_EQUAL_CHAR('b', fp.order[fp.order_length - 3u]); /* ... c for each frame, then b e w */
    TEST_ASSERT_EQUAL_CHAR('e', fp.order[fp.order_length - 2u]);
    TEST_ASSERT_EQUAL_CHAR('w', fp.order[fp.order_length - 1u]);
    TEST_ASSERT_EQUAL_size_t(fp.radio_length - next_step_bytes, fp.radio_offset); /* never beyond the total */
    TEST_ASSERT_EQUAL_size_t(fp.frame_count, fp.frame_offset);
    TEST_ASSERT_EQUAL_UINT32(radio_total, app.lockstep.radio_rx_bytes);
    TEST_ASSERT_EQUAL_UINT32(can_total, app.lockstep.can_rx_frames);
    TEST_ASSERT_TRUE(cs_link_armed(&app.link));
    TEST_ASSERT_EQUAL_UINT32(1u, app.link.counters.commands_accepted);
    TEST_ASSERT_FALSE(app.lockstep.pending);
    TEST_ASSERT_EQUAL_UINT32(1u, fp.answers);
    const mavlink_cs_hil_actuators_t a = decode_answer();
    TEST_ASSERT_EQUAL_UINT64(0u, a.sim_time_us);
    TEST_ASSERT_EQUAL_UINT32((uint32_t)t.radio_len, a.radio_tx_bytes_total); /* everything the tick wrote */
    TEST_ASSERT_EQUAL_UINT32((uint32_t)t.can_len, a.can_tx_frames_total);
    TEST_ASSERT_TRUE(t.radio_len > 0u && t.can_len > 0u);
    TEST_ASSERT_EQUAL_HEX16(CS_ROBOT_STATUS_ARMED, a.status & CS_ROBOT_STATUS_ARMED);
    TEST_ASSERT_EQUAL_size_t(1u, tls_count(&t, MAVLINK_MSG_ID_COMMAND_ACK)); /* the opening's, sent in the tick */
}

static void test_without_a_complete_sensor_message_the_step_returns_0_and_keeps_the_part(void) {
    hil_sends_sensors(STEP_US);
    const size_t whole = fp.hil_length;
    fp.hil_length = 8u; /* the HIL link has brought 8 bytes so far: not even the header */
    TEST_ASSERT_EQUAL_INT(0, cs_app_step(&app, &port));
    TEST_ASSERT_FALSE(app.lockstep.pending);
    TEST_ASSERT_EQUAL_UINT32(0u, fp.answers);
    fp.hil_length = whole;
    TEST_ASSERT_EQUAL_INT(1, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_UINT64(STEP_US, decode_answer().sim_time_us);
}

static void test_garbage_and_other_messages_on_the_hil_link_are_skipped_in_small_reads(void) {
    const uint8_t garbage[] = {0x00, 0x55, 0xFD, 0x02};
    memcpy(fp.hil, garbage, sizeof garbage);
    fp.hil_length = sizeof garbage;
    mavlink_heartbeat_t hb;
    memset(&hb, 0, sizeof hb);
    const int n = cs_mav_tx_pack(&hil_tx, MAVLINK_MSG_ID_HEARTBEAT, &hb, sizeof hb, 0u, fp.hil + fp.hil_length,
                                 sizeof fp.hil - fp.hil_length);
    TEST_ASSERT_TRUE(n > 0);
    fp.hil_length += (size_t)n;
    hil_sends_sensors(2u * STEP_US);
    fp.hil_chunk = 5u;
    int r = 0;
    for (int call = 0; call < 8 && r == 0; call++) { /* CS_APP_HIL_READS_PER_CALL reads a call */
        r = cs_app_step(&app, &port);
    }
    TEST_ASSERT_EQUAL_INT(1, r);
    TEST_ASSERT_EQUAL_UINT32(1u, app.counters.hil_other);
    TEST_ASSERT_EQUAL_UINT64(2u * STEP_US, decode_answer().sim_time_us);
}

static void test_a_port_timeout_leaves_the_step_pending_and_the_next_call_resumes_it(void) {
    t.station_time_us = 0u;
    tls_session_open(&t, &t.signer, 1u, TLS_NONCE, 1u);
    radio_carries_packet();
    hil_sends_sensors(0u);
    fp.radio_length -= 10u; /* the last 10 bytes are late */
    fp.radio_result_when_empty = CS_ERR_TIMEOUT;
    TEST_ASSERT_EQUAL_INT(CS_ERR_TIMEOUT, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_INT(CS_APP_IO_RADIO_READ, app.lockstep.failed_io);
    TEST_ASSERT_TRUE(app.lockstep.pending);
    TEST_ASSERT_EQUAL_UINT32(radio_total - 10u, app.lockstep.radio_rx_bytes);
    TEST_ASSERT_EQUAL_UINT32(0u, app.counters.ticks);
    TEST_ASSERT_EQUAL_UINT32(0u, fp.answers);
    fp.radio_length += 10u;
    fp.order_length = 0u;
    TEST_ASSERT_EQUAL_INT(1, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_CHAR('r', fp.order[0]); /* no new sensor message: the same step went on */
    TEST_ASSERT_EQUAL_INT(CS_APP_IO_NONE, app.lockstep.failed_io);
    TEST_ASSERT_TRUE(cs_link_armed(&app.link));
    TEST_ASSERT_EQUAL_UINT32(1u, app.counters.steps);
    TEST_ASSERT_EQUAL_UINT32(1u, fp.answers);
}

static void test_reads_that_never_bring_the_bytes_end_in_a_timeout_after_the_bound(void) {
    radio_total = 5u; /* the HIL claims 5 radio bytes the port never gets */
    hil_sends_sensors(0u);
    fp.radio_step_end = 5u;
    TEST_ASSERT_EQUAL_INT(CS_ERR_TIMEOUT, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_INT(CS_APP_IO_RADIO_READ, app.lockstep.failed_io);
    TEST_ASSERT_EQUAL_UINT32(CS_APP_STEP_MAX_READS, fp.radio_reads);
    TEST_ASSERT_TRUE(app.lockstep.pending);
}

static void test_a_malformed_can_datagram_counts_toward_the_total_and_the_step_goes_on(void) {
    memset(&fp.frames[0], 0, sizeof fp.frames[0]);
    fp.frame_results[0] = CS_ERR_PROTOCOL; /* a datagram of the wrong size: the bus delivered it */
    fp.frame_count = 1u;
    can_total = 1u;
    hil_sends_sensors(0u);
    TEST_ASSERT_EQUAL_INT(1, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_UINT32(1u, app.lockstep.can_rx_frames);
    TEST_ASSERT_EQUAL_UINT32(1u, app.lockstep.can_rx_malformed);
    TEST_ASSERT_EQUAL_UINT32(1u, fp.answers);
}

static void test_a_port_error_or_a_broken_contract_fails_the_step_naming_the_function(void) {
    t.station_time_us = 0u;
    tls_session_open(&t, &t.signer, 1u, TLS_NONCE, 1u);
    radio_carries_packet();
    hil_sends_sensors(0u);
    fp.radio_extra = 1u; /* hands over one byte more than asked */
    TEST_ASSERT_EQUAL_INT(CS_ERR_IO, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_INT(CS_APP_IO_RADIO_READ, app.lockstep.failed_io);

    setUp();
    fp.hil_result = CS_ERR_CLOSED; /* the HIL went away */
    TEST_ASSERT_EQUAL_INT(CS_ERR_CLOSED, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_INT(CS_APP_IO_HIL_READ, app.lockstep.failed_io);
    TEST_ASSERT_FALSE(app.lockstep.pending);

    setUp();
    hil_sends_sensors(0u);
    fp.write_result = CS_ERR_TIMEOUT; /* the answer cannot be written: the step is over all the same */
    TEST_ASSERT_EQUAL_INT(CS_ERR_TIMEOUT, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_INT(CS_APP_IO_HIL_WRITE, app.lockstep.failed_io);
    TEST_ASSERT_FALSE(app.lockstep.pending);
    TEST_ASSERT_EQUAL_UINT32(1u, app.counters.ticks);

    setUp();
    hil_sends_sensors(0u);
    fp.write_result = 3; /* takes fewer bytes than the answer has */
    TEST_ASSERT_EQUAL_INT(CS_ERR_IO, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_INT(CS_APP_IO_HIL_WRITE, app.lockstep.failed_io);
}

static void test_the_load_tick_end_reports_reaches_the_next_link_status(void) {
    fp.report_load = true;
    fp.load_dpct = 123u;
    for (uint64_t k = 0u; k <= 110u; k++) { /* CS_LINK_STATUS with the 1 Hz heartbeat: every 100th step */
        if (k == 90u) {
            t.radio_len = 0u; /* keep the last steps' output only: the first status went before any load */
        }
        hil_sends_sensors(k * STEP_US);
        TEST_ASSERT_EQUAL_INT(1, cs_app_step(&app, &port));
    }
    mavlink_message_t msg;
    tls_last(&t, MAVLINK_MSG_ID_CS_LINK_STATUS, &msg);
    TEST_ASSERT_EQUAL_UINT16(123u, mavlink_msg_cs_link_status_get_cpu_load(&msg));
}

static void test_a_port_without_can_does_not_wait_for_the_can_total_and_null_is_refused(void) {
    port.can_read = NULL;
    port.tick_begin = NULL;
    port.tick_end = NULL;
    can_total = 3u; /* a port without CAN cannot receive them */
    hil_sends_sensors(0u);
    TEST_ASSERT_EQUAL_INT(1, cs_app_step(&app, &port));
    TEST_ASSERT_EQUAL_STRING_LEN("hw", fp.order, 2u);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_app_step(NULL, &port));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_app_step(&app, NULL));
    port.hil_write = NULL;
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_app_step(&app, &port));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_a_step_drains_radio_then_can_to_the_totals_ticks_and_answers_last);
    RUN_TEST(test_without_a_complete_sensor_message_the_step_returns_0_and_keeps_the_part);
    RUN_TEST(test_garbage_and_other_messages_on_the_hil_link_are_skipped_in_small_reads);
    RUN_TEST(test_a_port_timeout_leaves_the_step_pending_and_the_next_call_resumes_it);
    RUN_TEST(test_reads_that_never_bring_the_bytes_end_in_a_timeout_after_the_bound);
    RUN_TEST(test_a_malformed_can_datagram_counts_toward_the_total_and_the_step_goes_on);
    RUN_TEST(test_a_port_error_or_a_broken_contract_fails_the_step_naming_the_function);
    RUN_TEST(test_the_load_tick_end_reports_reaches_the_next_link_status);
    RUN_TEST(test_a_port_without_can_does_not_wait_for_the_can_total_and_null_is_refused);
    return UNITY_END();
}
