/// canfd_stream: identifier layout, CAN FD lengths, segmentation limits and reassembly after loss.
#include <string.h>

#include "canfd_stream.h"
#include "unity.h"

static cs_canfd_frame_t frames[CS_CANFD_FRAMES_PER_PACKET];
static uint8_t bytes[300];
static cs_canfd_rx_t rx;

void setUp(void) {
    for (size_t i = 0; i < sizeof(bytes); i++) {
        bytes[i] = (uint8_t)(i * 7u + 1u);
    }
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_rx_init(&rx));
}
void tearDown(void) {}

static void test_identifier_fields_sit_where_the_readme_says(void) {
    const uint32_t id = cs_canfd_make_id(5u, true, 64u, 0xABu, 0xCDu);
    TEST_ASSERT_EQUAL_HEX32(CS_CAN_EFF_FLAG | (5u << 26) | (1u << 24) | (1u << 23) | (64u << 16) | 0xABCDu, id);
}

static void test_fd_lengths_round_up_to_valid_values(void) {
    const uint8_t expect[65] = {0,  1,  2,  3,  4,  5,  6,  7,  8,  12, 12, 12, 12, 16, 16, 16, 16,
                                20, 20, 20, 20, 24, 24, 24, 24, 32, 32, 32, 32, 32, 32, 32, 32, 48,
                                48, 48, 48, 48, 48, 48, 48, 48, 48, 48, 48, 48, 48, 48, 48, 64, 64,
                                64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64, 64};
    for (size_t n = 0; n <= 64u; n++) {
        TEST_ASSERT_EQUAL_UINT8(expect[n], cs_canfd_dlc_len(n));
    }
}

static void test_segments_carry_counts_start_bit_sequence_and_zero_padding(void) {
    cs_canfd_tx_t tx;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&tx, 3u));
    TEST_ASSERT_EQUAL_INT(0, cs_canfd_tx_segment(&tx, 2u, bytes, 0u, frames, 5u));
    TEST_ASSERT_EQUAL_INT(3, cs_canfd_tx_segment(&tx, 2u, bytes, 130u, frames, 5u));
    TEST_ASSERT_EQUAL_HEX32(cs_canfd_make_id(2u, true, 64u, 3u, 0u), frames[0].can_id);
    TEST_ASSERT_EQUAL_HEX32(cs_canfd_make_id(2u, false, 64u, 3u, 1u), frames[1].can_id);
    TEST_ASSERT_EQUAL_HEX32(cs_canfd_make_id(2u, false, 2u, 3u, 2u), frames[2].can_id);
    TEST_ASSERT_EQUAL_UINT8(2u, frames[2].len);
    TEST_ASSERT_EQUAL_UINT8(CS_CANFD_FDF | CS_CANFD_BRS, frames[0].flags);
    TEST_ASSERT_EQUAL_HEX8_ARRAY(bytes + 128, frames[2].data, 2u);
    TEST_ASSERT_EQUAL_INT(1, cs_canfd_tx_segment(&tx, 2u, bytes, 9u, frames, 5u));
    TEST_ASSERT_EQUAL_UINT8(12u, frames[0].len);
    TEST_ASSERT_EQUAL_HEX8(0u, frames[0].data[9]);
    TEST_ASSERT_EQUAL_UINT8(4u, tx.next_seq);
}

static void test_segment_without_room_or_with_bad_priority_writes_nothing(void) {
    cs_canfd_tx_t tx;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&tx, 3u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_CAPACITY, cs_canfd_tx_segment(&tx, 2u, bytes, 300u, frames, 4u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_canfd_tx_segment(&tx, 8u, bytes, 10u, frames, 4u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_canfd_tx_segment(NULL, 1u, bytes, 10u, frames, 4u));
    TEST_ASSERT_EQUAL_UINT8(0u, tx.next_seq);
}

static void test_reassembly_passes_bytes_in_order_and_restarts_after_a_lost_frame(void) {
    cs_canfd_tx_t tx;
    cs_canfd_chunk_t chunk;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&tx, 9u));
    TEST_ASSERT_EQUAL_INT(3, cs_canfd_tx_segment(&tx, 4u, bytes, 150u, frames, 5u));
    TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&rx, &frames[0], &chunk));
    TEST_ASSERT_TRUE(chunk.restart);
    TEST_ASSERT_EQUAL_size_t(64u, chunk.length);
    TEST_ASSERT_EQUAL_HEX8_ARRAY(bytes, chunk.data, 64u);
    /* frames[1] is lost: frames[2] is dropped (no start bit), nothing reaches the parser. */
    TEST_ASSERT_EQUAL_INT(0, cs_canfd_rx_accept(&rx, &frames[2], &chunk));
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.lost);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.unsynced);
    /* The next packet's first frame restarts the source. */
    TEST_ASSERT_EQUAL_INT(1, cs_canfd_tx_segment(&tx, 4u, bytes, 10u, frames, 5u));
    TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&rx, &frames[0], &chunk));
    TEST_ASSERT_TRUE(chunk.restart);
    TEST_ASSERT_EQUAL_UINT8(9u, chunk.node_id);
    TEST_ASSERT_EQUAL_size_t(10u, chunk.length);
}

static void test_sequence_wraps_without_counting_a_loss(void) {
    cs_canfd_tx_t tx;
    cs_canfd_chunk_t chunk;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&tx, 1u));
    tx.next_seq = 254u;
    for (int round = 0; round < 2; round++) {
        TEST_ASSERT_EQUAL_INT(2, cs_canfd_tx_segment(&tx, 4u, bytes, 100u, frames, 5u));
        TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&rx, &frames[0], &chunk));
        TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&rx, &frames[1], &chunk));
        TEST_ASSERT_FALSE(chunk.restart);
    }
    TEST_ASSERT_EQUAL_UINT32(0u, rx.counters.lost);
}

static void accept_start_from(uint8_t node, int expected) {
    cs_canfd_chunk_t chunk;
    cs_canfd_frame_t f;
    memset(&f, 0, sizeof(f));
    f.len = 8u;
    f.can_id = cs_canfd_make_id(4u, true, 8u, node, 0u);
    TEST_ASSERT_EQUAL_INT(expected, cs_canfd_rx_accept(&rx, &f, &chunk));
}

static void test_full_table_gives_the_least_recently_heard_untrusted_entry_to_a_new_source(void) {
    for (uint8_t node = 10; node < 10u + CS_CANFD_MAX_SOURCES; node++) {
        accept_start_from(node, 1);
    }
    accept_start_from(10u, 1); /* node 10 heard again: node 11 is now the least recently heard */
    accept_start_from(99u, 1);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.evicted);
    TEST_ASSERT_EQUAL_UINT32(0u, rx.counters.sources_full);
    bool has_10 = false;
    bool has_11 = false;
    for (size_t i = 0; i < CS_CANFD_MAX_SOURCES; i++) {
        has_10 = has_10 || rx.sources[i].node_id == 10u;
        has_11 = has_11 || rx.sources[i].node_id == 11u;
    }
    TEST_ASSERT_TRUE(has_10);
    TEST_ASSERT_FALSE(has_11);
}

static void test_trusted_sources_keep_their_entries_against_any_number_of_made_up_ids(void) {
    cs_canfd_chunk_t chunk;
    cs_canfd_frame_t f;
    memset(&f, 0, sizeof(f));
    f.len = 8u;
    f.can_id = cs_canfd_make_id(2u, true, 8u, 255u, 0u); /* the station */
    TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&rx, &f, &chunk));
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_rx_trust(&rx, chunk.source_index));
    for (uint32_t rogue = 0; rogue < 200u; rogue++) { /* a flood of made-up node ids */
        accept_start_from((uint8_t)(rogue % 200u), 1);
    }
    f.can_id = cs_canfd_make_id(2u, true, 8u, 255u, 1u);
    TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&rx, &f, &chunk));
    TEST_ASSERT_FALSE(chunk.restart); /* same entry, still in sequence */
    for (size_t i = 0; i < CS_CANFD_MAX_SOURCES; i++) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_rx_trust(&rx, i));
    }
    accept_start_from(201u, 0);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.sources_full);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_canfd_rx_trust(&rx, CS_CANFD_MAX_SOURCES));
}

static void test_limited_table_keeps_source_indices_below_its_capacity(void) {
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_rx_limit(&rx, 2u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_canfd_rx_limit(&rx, 0u));
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_canfd_rx_limit(&rx, CS_CANFD_MAX_SOURCES + 1u));
    cs_canfd_chunk_t chunk;
    cs_canfd_frame_t f;
    memset(&f, 0, sizeof(f));
    f.len = 8u;
    for (uint8_t node = 1; node <= 5u; node++) {
        f.can_id = cs_canfd_make_id(4u, true, 8u, node, 0u);
        TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&rx, &f, &chunk));
        TEST_ASSERT_TRUE(chunk.source_index < 2u);
    }
    TEST_ASSERT_EQUAL_UINT32(3u, rx.counters.evicted);
}

static void test_foreign_malformed_and_excess_sources_are_counted_and_ignored(void) {
    cs_canfd_chunk_t chunk;
    cs_canfd_frame_t f;
    memset(&f, 0, sizeof(f));
    f.can_id = 0x123u;  // 11-bit id
    f.len = 8u;
    TEST_ASSERT_EQUAL_INT(0, cs_canfd_rx_accept(&rx, &f, &chunk));
    f.can_id = CS_CAN_EFF_FLAG | (2u << 24);  // another protocol
    TEST_ASSERT_EQUAL_INT(0, cs_canfd_rx_accept(&rx, &f, &chunk));
    TEST_ASSERT_EQUAL_UINT32(2u, rx.counters.foreign);
    f.can_id = cs_canfd_make_id(1u, true, 12u, 1u, 0u);  // count above len 8
    TEST_ASSERT_EQUAL_INT(0, cs_canfd_rx_accept(&rx, &f, &chunk));
    f.can_id = cs_canfd_make_id(1u, true, 0u, 1u, 0u);
    TEST_ASSERT_EQUAL_INT(0, cs_canfd_rx_accept(&rx, &f, &chunk));
    TEST_ASSERT_EQUAL_UINT32(2u, rx.counters.malformed);
    for (uint8_t node = 0; node < CS_CANFD_MAX_SOURCES; node++) {
        f.can_id = cs_canfd_make_id(1u, true, 8u, node, 0u);
        TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&rx, &f, &chunk));
        TEST_ASSERT_EQUAL_size_t(node, chunk.source_index);
    }
    for (size_t i = 0; i < CS_CANFD_MAX_SOURCES; i++) {
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_rx_trust(&rx, i));
    }
    f.can_id = cs_canfd_make_id(1u, true, 8u, 200u, 0u);
    TEST_ASSERT_EQUAL_INT(0, cs_canfd_rx_accept(&rx, &f, &chunk));
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.sources_full);
    f.can_id = cs_canfd_make_id(1u, false, 8u, 201u, 0u); /* a new source's non-start frame waits for a start */
    TEST_ASSERT_EQUAL_INT(0, cs_canfd_rx_accept(&rx, &f, &chunk));
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.unsynced);
    TEST_ASSERT_EQUAL_INT(CS_ERR_ARGUMENT, cs_canfd_rx_accept(&rx, NULL, &chunk));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_identifier_fields_sit_where_the_readme_says);
    RUN_TEST(test_fd_lengths_round_up_to_valid_values);
    RUN_TEST(test_segments_carry_counts_start_bit_sequence_and_zero_padding);
    RUN_TEST(test_segment_without_room_or_with_bad_priority_writes_nothing);
    RUN_TEST(test_reassembly_passes_bytes_in_order_and_restarts_after_a_lost_frame);
    RUN_TEST(test_sequence_wraps_without_counting_a_loss);
    RUN_TEST(test_foreign_malformed_and_excess_sources_are_counted_and_ignored);
    RUN_TEST(test_full_table_gives_the_least_recently_heard_untrusted_entry_to_a_new_source);
    RUN_TEST(test_trusted_sources_keep_their_entries_against_any_number_of_made_up_ids);
    RUN_TEST(test_limited_table_keeps_source_indices_below_its_capacity);
    return UNITY_END();
}
