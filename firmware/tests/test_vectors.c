/// Shared test vectors (protocol/vectors/*.json via build/generated/c/cs_vectors.h): the C encoders, decoders,
/// signing and CAN FD segmentation must reproduce the bytes pymavlink produced, and reject damaged input.
#include <string.h>

#include "canfd_stream.h"
#include "cs_vectors.h"
#include "mav_codec.h"
#include "unity.h"

static uint8_t out_buf[CS_MAV_MAX_PACKET_LEN];

void setUp(void) {}
void tearDown(void) {}

static void rx_signed_init(cs_mav_rx_t *rx, cs_mav_parser_t *parser, const cs_vector_t *v) {
    const cs_mav_rx_cfg_t cfg = {v->key, NULL, 0u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(rx, &cfg));
    cs_mav_parser_reset(parser);
}

/// Feeds length bytes; returns the number of accepted packets, the last one in *msg.
static int feed(cs_mav_rx_t *rx, cs_mav_parser_t *parser, const uint8_t *bytes, size_t length, mavlink_message_t *msg) {
    int accepted = 0;
    for (size_t i = 0; i < length; i++) {
        const int r = cs_mav_rx_byte(rx, parser, bytes[i], msg);
        TEST_ASSERT_TRUE(r >= 0);
        accepted += r;
    }
    return accepted;
}

static void test_generated_encoders_give_the_unsigned_vector_bytes(void) {
    for (size_t i = 0; i < CS_VECTOR_COUNT; i++) {
        const cs_vector_t *v = &cs_vectors[i];
        mavlink_status_t status;
        mavlink_message_t msg;
        memset(&status, 0, sizeof(status));
        status.current_tx_seq = v->seq;
        const uint16_t n = v->encode(v->sysid, v->compid, &status, &msg);
        TEST_ASSERT_EQUAL_UINT_MESSAGE(v->unsigned_len, n, v->message);
        TEST_ASSERT_EQUAL_UINT(v->unsigned_len, mavlink_msg_to_send_buffer(out_buf, &msg));
        TEST_ASSERT_EQUAL_HEX8_ARRAY_MESSAGE(v->unsigned_bytes, out_buf, v->unsigned_len, v->message);
    }
}

static void test_codec_packs_unsigned_and_signed_vector_bytes(void) {
    for (size_t i = 0; i < CS_VECTOR_COUNT; i++) {
        const cs_vector_t *v = &cs_vectors[i];
        cs_mav_tx_t tx;
        cs_mav_tx_cfg_t cfg = {v->sysid, v->compid, v->link_id, v->seq, NULL};
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&tx, &cfg));
        int n = cs_mav_tx_pack(&tx, v->msgid, v->fields, v->fields_len, v->timestamp_10us, out_buf, sizeof(out_buf));
        TEST_ASSERT_EQUAL_INT_MESSAGE((int)v->unsigned_len, n, v->message);
        TEST_ASSERT_EQUAL_HEX8_ARRAY_MESSAGE(v->unsigned_bytes, out_buf, v->unsigned_len, v->message);

        cfg.key = v->key;
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&tx, &cfg));
        n = cs_mav_tx_pack(&tx, v->msgid, v->fields, v->fields_len, v->timestamp_10us, out_buf, sizeof(out_buf));
        TEST_ASSERT_EQUAL_INT_MESSAGE((int)v->signed_len, n, v->message);
        TEST_ASSERT_EQUAL_HEX8_ARRAY_MESSAGE(v->signed_bytes, out_buf, v->signed_len, v->message);
    }
}

static void test_signed_vectors_decode_to_their_field_values(void) {
    for (size_t i = 0; i < CS_VECTOR_COUNT; i++) {
        const cs_vector_t *v = &cs_vectors[i];
        cs_mav_rx_t rx;
        cs_mav_parser_t parser;
        mavlink_message_t msg;
        rx_signed_init(&rx, &parser, v);
        TEST_ASSERT_EQUAL_INT_MESSAGE(1, feed(&rx, &parser, v->signed_bytes, v->signed_len, &msg), v->message);
        TEST_ASSERT_EQUAL_UINT32(v->msgid, msg.msgid);
        TEST_ASSERT_EQUAL_UINT8(v->sysid, msg.sysid);
        TEST_ASSERT_EQUAL_UINT8(v->compid, msg.compid);
        TEST_ASSERT_EQUAL_UINT8(v->seq, msg.seq);
        TEST_ASSERT_TRUE_MESSAGE(v->decode_matches(&msg), v->message);
        TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.accepted);
    }
}

static void test_unsigned_vectors_are_refused_when_signing_is_required(void) {
    for (size_t i = 0; i < CS_VECTOR_COUNT; i++) {
        const cs_vector_t *v = &cs_vectors[i];
        cs_mav_rx_t rx;
        cs_mav_parser_t parser;
        mavlink_message_t msg;
        rx_signed_init(&rx, &parser, v);
        TEST_ASSERT_EQUAL_INT(0, feed(&rx, &parser, v->unsigned_bytes, v->unsigned_len, &msg));
        TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.unsigned_rejected);
        /* Allowed by policy for this id: accepted and decoded. */
        const cs_mav_rx_cfg_t cfg = {v->key, &v->msgid, 1u, 0u, 0u, 0u};
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &cfg));
        TEST_ASSERT_EQUAL_INT(1, feed(&rx, &parser, v->unsigned_bytes, v->unsigned_len, &msg));
        TEST_ASSERT_TRUE_MESSAGE(v->decode_matches(&msg), v->message);
    }
}

static void test_signed_vectors_become_the_vector_can_frames_and_back(void) {
    for (size_t i = 0; i < CS_VECTOR_COUNT; i++) {
        const cs_vector_t *v = &cs_vectors[i];
        cs_canfd_tx_t tx;
        cs_canfd_frame_t frames[CS_CANFD_FRAMES_PER_PACKET];
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_tx_init(&tx, v->can_node_id));
        tx.next_seq = v->can_first_seq;
        const int n = cs_canfd_tx_segment(&tx, v->can_priority, v->signed_bytes, v->signed_len, frames,
                                          CS_CANFD_FRAMES_PER_PACKET);
        TEST_ASSERT_EQUAL_INT_MESSAGE((int)v->frame_count, n, v->message);
        for (size_t f = 0; f < v->frame_count; f++) {
            TEST_ASSERT_EQUAL_HEX32(v->frames[f].can_id, frames[f].can_id);
            TEST_ASSERT_EQUAL_UINT8(v->frames[f].len, frames[f].len);
            TEST_ASSERT_EQUAL_UINT8(v->frames[f].flags, frames[f].flags);
            TEST_ASSERT_EQUAL_HEX8_ARRAY(v->frames[f].data, frames[f].data, v->frames[f].len);
        }
        cs_canfd_rx_t can_rx;
        cs_mav_rx_t rx;
        cs_mav_parser_t parser;
        mavlink_message_t msg;
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_canfd_rx_init(&can_rx));
        rx_signed_init(&rx, &parser, v);
        int accepted = 0;
        for (size_t f = 0; f < v->frame_count; f++) {
            cs_canfd_chunk_t chunk;
            TEST_ASSERT_EQUAL_INT(1, cs_canfd_rx_accept(&can_rx, &v->frames[f], &chunk));
            TEST_ASSERT_EQUAL_UINT8(v->can_node_id, chunk.node_id);
            TEST_ASSERT_EQUAL(f == 0u, chunk.restart);
            if (chunk.restart) {
                cs_mav_parser_reset(&parser);
            }
            accepted += feed(&rx, &parser, chunk.data, chunk.length, &msg);
        }
        TEST_ASSERT_EQUAL_INT_MESSAGE(1, accepted, v->message);
        TEST_ASSERT_TRUE(v->decode_matches(&msg));
    }
}

static void test_flipped_bits_give_crc_or_signature_errors_never_a_message(void) {
    for (size_t i = 0; i < CS_VECTOR_COUNT; i++) {
        const cs_vector_t *v = &cs_vectors[i];
        uint8_t damaged[CS_MAV_MAX_PACKET_LEN];
        cs_mav_rx_t rx;
        cs_mav_parser_t parser;
        mavlink_message_t msg;
        /* A payload bit: the CRC fails. */
        memcpy(damaged, v->signed_bytes, v->signed_len);
        damaged[10] ^= 0x01u;
        rx_signed_init(&rx, &parser, v);
        TEST_ASSERT_EQUAL_INT(0, feed(&rx, &parser, damaged, v->signed_len, &msg));
        TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.crc_errors);
        /* A signature bit (CRC intact): the signature fails. */
        memcpy(damaged, v->signed_bytes, v->signed_len);
        damaged[v->signed_len - 1u] ^= 0x80u;
        TEST_ASSERT_EQUAL_INT(0, feed(&rx, &parser, damaged, v->signed_len, &msg));
        TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.bad_signature);
        /* A timestamp bit: covered by the signature too. */
        memcpy(damaged, v->signed_bytes, v->signed_len);
        damaged[v->signed_len - 8u] ^= 0x01u;
        TEST_ASSERT_EQUAL_INT(0, feed(&rx, &parser, damaged, v->signed_len, &msg));
        TEST_ASSERT_EQUAL_UINT32(2u, rx.counters.bad_signature);
        /* A wrong key. */
        cs_mav_rx_cfg_t cfg = {v->key, NULL, 0u, 0u, 0u, 0u};
        uint8_t other_key[CS_MAV_KEY_LEN];
        memcpy(other_key, v->key, sizeof(other_key));
        other_key[0] ^= 0xFFu;
        cfg.key = other_key;
        TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&rx, &cfg));
        TEST_ASSERT_EQUAL_INT(0, feed(&rx, &parser, v->signed_bytes, v->signed_len, &msg));
        TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.bad_signature);
        TEST_ASSERT_EQUAL_UINT32(0u, rx.counters.accepted);
    }
}

static void test_replayed_vector_is_rejected_and_counted(void) {
    const cs_vector_t *v = &cs_vectors[0];
    cs_mav_rx_t rx;
    cs_mav_parser_t parser;
    mavlink_message_t msg;
    rx_signed_init(&rx, &parser, v);
    TEST_ASSERT_EQUAL_INT(1, feed(&rx, &parser, v->signed_bytes, v->signed_len, &msg));
    TEST_ASSERT_EQUAL_INT(0, feed(&rx, &parser, v->signed_bytes, v->signed_len, &msg));
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.replayed);
    TEST_ASSERT_EQUAL_UINT32(1u, rx.counters.accepted);
}

static void test_truncated_and_garbage_input_yield_nothing_then_parsing_recovers(void) {
    const cs_vector_t *v = &cs_vectors[1];
    cs_mav_rx_t rx;
    cs_mav_parser_t parser;
    mavlink_message_t msg;
    rx_signed_init(&rx, &parser, v);
    for (size_t cut = 0; cut < v->signed_len; cut++) {
        cs_mav_parser_reset(&parser);
        TEST_ASSERT_EQUAL_INT(0, feed(&rx, &parser, v->signed_bytes, cut, &msg));
    }
    uint32_t lcg = 12345u;
    for (size_t i = 0; i < 20000u; i++) {
        lcg = lcg * 1664525u + 1013904223u;
        TEST_ASSERT_EQUAL_INT(0, cs_mav_rx_byte(&rx, &parser, (uint8_t)(lcg >> 24), &msg));
    }
    /* At most one maximal packet later the parser is idle again; zeros are not start bytes. */
    for (size_t i = 0; i < CS_MAV_MAX_PACKET_LEN; i++) {
        TEST_ASSERT_EQUAL_INT(0, cs_mav_rx_byte(&rx, &parser, 0u, &msg));
    }
    TEST_ASSERT_EQUAL_INT(1, feed(&rx, &parser, v->signed_bytes, v->signed_len, &msg));
    TEST_ASSERT_TRUE(v->decode_matches(&msg));
}

int main(void) {
    UNITY_BEGIN();
    RUN_TEST(test_generated_encoders_give_the_unsigned_vector_bytes);
    RUN_TEST(test_codec_packs_unsigned_and_signed_vector_bytes);
    RUN_TEST(test_signed_vectors_decode_to_their_field_values);
    RUN_TEST(test_unsigned_vectors_are_refused_when_signing_is_required);
    RUN_TEST(test_signed_vectors_become_the_vector_can_frames_and_back);
    RUN_TEST(test_flipped_bits_give_crc_or_signature_errors_never_a_message);
    RUN_TEST(test_replayed_vector_is_rejected_and_counted);
    RUN_TEST(test_truncated_and_garbage_input_yield_nothing_then_parsing_recovers);
    return UNITY_END();
}
