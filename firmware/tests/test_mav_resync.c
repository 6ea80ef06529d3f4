/// mav_codec framing under hostile bytes: fake and impossible headers are dropped at once or searched again, a
/// truncated packet (or signature) never takes the next genuine packet with it, every drop is counted by reason,
/// a start byte and a plausible header by chance in the signature block of a frame whose CRC matched is no CRC error,
/// and the receive floor of a session opening refuses older packets.
#include <string.h>

#include "mav_codec.h"
#include "unity.h"

static const uint8_t KEY[CS_MAV_KEY_LEN] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16,
                                            17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32};
static uint8_t stream[4u * CS_MAV_MAX_PACKET_LEN];
static size_t stream_len;
static cs_mav_rx_t rx;
static cs_mav_parser_t parser;
static mavlink_message_t msg;
static cs_mav_tx_t tx;
static uint64_t ts_10us;
static uint64_t accepted_times[16];
static size_t accepted_count;

void setUp(void) {
    const cs_mav_rx_cfg_t cfg = {KEY, NULL, 0u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &cfg));
    cs_mav_parser_reset(&parser);
    const cs_mav_tx_cfg_t tcfg = {2u, 1u, 0u, 0u, KEY};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&tx, &tcfg));
    stream_len = 0u;
    ts_10us = 1000u;
    accepted_count = 0u;
}
void tearDown(void) {}

/* Appends a signed CS_HIL_ACTUATORS whose sim_time_us is `mark` (no 0xFD byte in it: marks below 253). */
static size_t append_packet(uint64_t mark) {
    mavlink_cs_hil_actuators_t a;
    memset(&a, 0, sizeof a);
    a.sim_time_us = mark;
    a.status = 16u;
    ts_10us += 100u;
    const int n = cs_mav_tx_pack(&tx, MAVLINK_MSG_ID_CS_HIL_ACTUATORS, &a, sizeof a, ts_10us, stream + stream_len,
                                 sizeof stream - stream_len);
    TEST_ASSERT_TRUE(n > 0);
    stream_len += (size_t)n;
    return (size_t)n;
}

static void append_bytes(const uint8_t *bytes, size_t n) {
    memcpy(stream + stream_len, bytes, n);
    stream_len += n;
}

/* A MAVLink 2 header: start byte, length, incompat flags, compat flags, seq, sysid, compid, 24-bit msgid. */
static void append_header(uint8_t len, uint8_t iflags, uint32_t msgid) {
    const uint8_t h[10] = {0xFDu, len, iflags, 0u, 0u, 9u, 9u, (uint8_t)msgid, (uint8_t)(msgid >> 8),
                           (uint8_t)(msgid >> 16)};
    append_bytes(h, sizeof h);
}

/* Feeds the stream in chunks of `chunk` bytes, then drains; records the sim_time_us of every accepted packet. */
static void feed(size_t chunk) {
    size_t off = 0u;
    for (size_t guard = 0u; guard < 4096u; guard++) {
        const size_t n = stream_len - off < chunk ? stream_len - off : chunk;
        size_t used = 0u;
        const int r = cs_mav_rx_bytes(&rx, &parser, stream + off, n, &used, &msg);
        off += used;
        if (r == 1) {
            mavlink_cs_hil_actuators_t a;
            mavlink_msg_cs_hil_actuators_decode(&msg, &a);
            TEST_ASSERT_TRUE(accepted_count < 16u);
            accepted_times[accepted_count++] = a.sim_time_us;
        } else if (off >= stream_len) {
            break;
        }
    }
    TEST_ASSERT_EQUAL_size_t(stream_len, off);
}

static void assert_accepted(size_t count, uint64_t first_mark) {
    TEST_ASSERT_EQUAL_size_t(count, accepted_count);
    for (size_t i = 0; i < count; i++) {
        TEST_ASSERT_TRUE(accepted_times[i] == first_mark + i);
    }
}

static void test_fake_255_byte_header_of_a_known_id_is_searched_again_so_no_genuine_packet_is_lost(void) {
    /* ENCAPSULATED_DATA (131) may be 255 bytes long: the header is plausible until its CRC fails. */
    const size_t chunks[] = {1u, 7u, 64u, sizeof stream};
    for (size_t c = 0; c < sizeof chunks / sizeof chunks[0]; c++) {
        setUp();
        append_header(255u, 0u, MAVLINK_MSG_ID_ENCAPSULATED_DATA);
        uint64_t packets = 0u;
        while (stream_len < CS_MAV_MAX_PACKET_LEN + 20u) { /* past the end of the fake frame */
            append_packet(10u + packets++);
        }
        feed(chunks[c]);
        assert_accepted((size_t)packets, 10u);
        TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.crc_errors);
    }
}

static void test_impossible_headers_are_dropped_at_once_and_counted_by_reason(void) {
    append_header(255u, 0u, MAVLINK_MSG_ID_CS_HIL_ACTUATORS); /* longer than the message can be */
    append_packet(20u);
    append_header(0u, 0u, MAVLINK_MSG_ID_CS_HIL_ACTUATORS); /* length 0: MAVLink 2 keeps at least one byte */
    append_packet(21u);
    append_header(30u, 0x02u, MAVLINK_MSG_ID_CS_HIL_ACTUATORS); /* an incompatibility flag nobody defined */
    append_packet(22u);
    append_header(30u, 0u, 0x00ABCDEFu); /* no such message in the dialect */
    append_packet(23u);
    feed(1u);
    assert_accepted(4u, 20u);
    TEST_ASSERT_EQUAL_UINT32(2u, rx.counters.bad_length);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.bad_flags);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.unknown_msgid);
    TEST_ASSERT_EQUAL_UINT32(0u, rx.counters.crc_errors);
}

static void test_a_header_dropped_at_once_lets_the_packet_behind_it_through_without_waiting(void) {
    append_header(255u, 0u, MAVLINK_MSG_ID_CS_HIL_ACTUATORS);
    const size_t n = append_packet(30u);
    size_t used = 0u;
    TEST_ASSERT_EQUAL_INT(1, cs_mav_rx_bytes(&rx, &parser, stream, stream_len, &used, &msg));
    TEST_ASSERT_EQUAL_size_t(10u + n, used); /* the packet's own last byte completed it */
}

static void test_truncated_packet_never_takes_the_next_genuine_packet_with_it(void) {
    const size_t n = append_packet(40u);
    stream_len -= n / 2u; /* the first packet lost its second half */
    append_packet(41u);
    append_packet(42u);
    feed(5u);
    assert_accepted(2u, 41u);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.crc_errors);
}

static void test_truncated_signature_never_takes_the_next_genuine_packet_with_it(void) {
    append_packet(50u);
    stream_len -= 5u; /* the last 5 signature bytes lost: the CRC still matches, the signature cannot */
    append_packet(51u);
    append_packet(52u);
    feed(3u);
    assert_accepted(2u, 51u);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.bad_signature);
    TEST_ASSERT_EQUAL_UINT32(0u, rx.counters.crc_errors);
}

/* Overwrites the signature block (link id, timestamp, signature) of the signed packet that ends the stream with a
   start byte and a header that passes every header check, 20 payload bytes long: the frame it claims runs 19 bytes
   into whatever comes next, and its CRC fails. */
static void plant_header_in_last_signature(void) {
    const uint8_t planted[MAVLINK_SIGNATURE_BLOCK_LEN] = {0xFDu, 20u, 0u, 0u, 0u, 9u, 9u, (uint8_t)MAVLINK_MSG_ID_SYS_STATUS,
                                                          0u, 0u, 0x5Au, 0xA5u, 0x3Cu};
    TEST_ASSERT_TRUE(mavlink_get_msg_entry(MAVLINK_MSG_ID_SYS_STATUS)->max_msg_len >= 20u);
    memcpy(stream + stream_len - MAVLINK_SIGNATURE_BLOCK_LEN, planted, sizeof planted);
}

static void test_a_header_by_chance_in_an_ignored_senders_signature_is_no_crc_error(void) {
    /* A robot hears the other robots' packets and ignores them after their CRC (link.c); their signature blocks are
       searched again in case bytes were lost there, and on a clean link they hold random bytes, a header now and
       then. */
    const size_t chunks[] = {1u, 7u, 64u, sizeof stream};
    for (size_t c = 0; c < sizeof chunks / sizeof chunks[0]; c++) {
        setUp();
        const cs_mav_rx_cfg_t cfg = {KEY, NULL, 0u, 0u, 1u, 32u}; /* the robots' ids ignored */
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &cfg));
        cs_mav_tx_t robot = tx; /* system id 2: ignored */
        const cs_mav_tx_cfg_t station = {255u, 190u, 0u, 0u, KEY};
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&tx, &station));
        append_packet(90u);
        cs_mav_tx_t station_tx = tx;
        tx = robot;
        append_packet(1u); /* the ignored packet */
        plant_header_in_last_signature();
        tx = station_tx;
        append_packet(91u);
        append_packet(92u);
        feed(chunks[c]);
        assert_accepted(3u, 90u);
        TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.ignored_sysid);
        TEST_ASSERT_EQUAL_UINT32(0u, rx.counters.crc_errors);
        TEST_ASSERT_EQUAL_UINT32(0u, rx.counters.junk_bytes);
    }
}

static void test_a_header_by_chance_in_a_bad_signature_is_no_crc_error_but_a_damaged_packet_after_it_is(void) {
    append_packet(100u);
    plant_header_in_last_signature(); /* the CRC still matches, the signature cannot */
    append_packet(101u);
    append_packet(102u);
    feed(5u);
    assert_accepted(2u, 101u);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.bad_signature);
    TEST_ASSERT_EQUAL_UINT32(0u, rx.counters.crc_errors);
    setUp();
    append_packet(100u);
    plant_header_in_last_signature();
    const size_t damaged = stream_len;
    append_packet(101u);
    stream[damaged + 10u] ^= 0x01u; /* a bit of its payload flipped (the mark's low byte) */
    append_packet(102u);
    feed(5u);
    assert_accepted(1u, 102u);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.crc_errors); /* it starts where the signature block ended */
}

static void test_the_same_header_outside_a_frame_is_a_crc_error(void) {
    append_packet(110u);
    plant_header_in_last_signature();
    const size_t block = stream_len - MAVLINK_SIGNATURE_BLOCK_LEN;
    uint8_t planted[MAVLINK_SIGNATURE_BLOCK_LEN];
    memcpy(planted, stream + block, sizeof planted);
    stream_len = 0u;
    append_bytes(planted, sizeof planted); /* alone, not inside a frame that passed its CRC */
    append_packet(111u);
    append_packet(112u);
    feed(5u);
    assert_accepted(2u, 111u);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.crc_errors);
}

static void test_bytes_outside_frames_are_counted_as_junk_and_skipped(void) {
    const uint8_t junk[] = {0x00u, 0x55u, 0xFEu, 0x09u, 0x00u};
    append_bytes(junk, sizeof junk);
    append_packet(60u);
    feed(2u);
    assert_accepted(1u, 60u);
    TEST_ASSERT_EQUAL_UINT32(5u, rx.counters.junk_bytes);
}

static void test_floor_refuses_older_packets_and_keeps_the_opening_a_replay(void) {
    append_packet(70u); /* link id 0, ts 1100 */
    const size_t first_len = stream_len;
    append_packet(71u); /* ts 1200: the opening */
    uint8_t opening[CS_MAV_MAX_PACKET_LEN];
    const size_t opening_len = stream_len - first_len;
    memcpy(opening, stream + first_len, opening_len);
    feed(sizeof stream);
    assert_accepted(2u, 70u);
    TEST_ASSERT_TRUE(cs_mav_signature_timestamp(&msg) == 1200u);
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_set_floor(&rx, 1200u, &msg));
    TEST_ASSERT_EQUAL_size_t(1u, rx.stream_count);
    accepted_count = 0u;
    stream_len = 0u;
    append_bytes(opening, opening_len); /* a copy of the opening: still a replay of its stream */
    feed(sizeof stream);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.replayed);
    const cs_mav_tx_cfg_t other = {2u, 1u, 7u, 0u, KEY};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&tx, &other));
    stream_len = 0u;
    ts_10us = 1000u;
    append_packet(72u); /* a new stream (link id 7) at ts 1100: below the floor */
    feed(sizeof stream);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.too_old);
    stream_len = 0u;
    ts_10us = 1300u;
    append_packet(73u); /* at ts 1400, above the floor: accepted */
    feed(sizeof stream);
    assert_accepted(1u, 73u);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_mav_rx_set_floor(NULL, 1u, NULL));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_mav_rx_set_floor(&rx, CS_MAV_TIMESTAMP_MAX + 1u, NULL));
    TEST_ASSERT_TRUE(cs_mav_signature_timestamp(NULL) == 0u);
}

static void test_random_bytes_never_yield_a_packet_and_parsing_recovers(void) {
    uint32_t x = 12345u;
    for (size_t i = 0; i < 3u * CS_MAV_MAX_PACKET_LEN; i++) {
        x = x * 1103515245u + 12345u;
        stream[i] = (uint8_t)(x >> 16);
        if (i % 37u == 0u) {
            stream[i] = 0xFDu; /* many start bytes */
        }
    }
    stream_len = 3u * CS_MAV_MAX_PACKET_LEN;
    feed(11u);
    TEST_ASSERT_EQUAL_size_t(0u, accepted_count);
    stream_len = 0u;
    for (uint64_t k = 0; k < 6u; k++) { /* more than a frame's worth: whatever the noise left open fails */
        append_packet(80u + k);
    }
    feed(sizeof stream);
    assert_accepted(6u, 80u); /* ... and the genuine packets inside it are found again */
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_fake_255_byte_header_of_a_known_id_is_searched_again_so_no_genuine_packet_is_lost);
    RUN_TEST(test_impossible_headers_are_dropped_at_once_and_counted_by_reason);
    RUN_TEST(test_a_header_dropped_at_once_lets_the_packet_behind_it_through_without_waiting);
    RUN_TEST(test_truncated_packet_never_takes_the_next_genuine_packet_with_it);
    RUN_TEST(test_truncated_signature_never_takes_the_next_genuine_packet_with_it);
    RUN_TEST(test_a_header_by_chance_in_an_ignored_senders_signature_is_no_crc_error);
    RUN_TEST(test_a_header_by_chance_in_a_bad_signature_is_no_crc_error_but_a_damaged_packet_after_it_is);
    RUN_TEST(test_the_same_header_outside_a_frame_is_a_crc_error);
    RUN_TEST(test_bytes_outside_frames_are_counted_as_junk_and_skipped);
    RUN_TEST(test_floor_refuses_older_packets_and_keeps_the_opening_a_replay);
    RUN_TEST(test_random_bytes_never_yield_a_packet_and_parsing_recovers);
    return UNITY_END();
}
