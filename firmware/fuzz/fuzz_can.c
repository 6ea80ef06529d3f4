/// libFuzzer harness: the CAN FD frame input of the firmware (canfd_stream reassembly per source, feeding one
/// MAVLink parser per source into one signing receiver), under ASan and UBSan.
///
/// The input is a list of operations; the low 2 bits of each operation byte choose it:
///   0 raw frame:  can_id (4 bytes, little-endian), length code (1 byte: its value mod 16 indexes the CAN FD lengths
///                 0..8, 12, 16, 20, 24, 32, 48, 64), flags (1 byte), then the data bytes;
///   1 id frame:   like raw, but the identifier is built from fields (priority, start, count 0..127, node id, seq)
///                 so that the fuzzer reaches the reassembly without guessing identifier bits;
///   2 packet:     a packet description (fuzz_read_packet, signed with the key when bit 2 of the operation byte is
///                 clear), then node id, first sequence number and a drop mask (bit k drops frame k); the packet is
///                 cut into frames by the codec's own sender (cs_canfd_tx_segment) and the kept frames are fed;
///   3 replay:     feeds the frames of the last packet again, all of them.
/// Invariants: every chunk names a valid source entry and 1..64 bytes inside its frame; every frame is counted once
/// (foreign, malformed, unsynced, sources full, or delivered); every accepted packet is correctly signed and new
/// for its stream (fuzz_check_accepted), or an unsigned HEARTBEAT.
#include "canfd_stream.h"
#include "fuzz_common.h"

typedef struct {
    cs_canfd_rx_t can;
    cs_mav_parser_t parsers[CS_CANFD_MAX_SOURCES];
    cs_mav_rx_t rx;
    fuzz_replay_model_t model;
    mavlink_message_t msg;
    uint32_t frames_fed;
    uint32_t chunks;
    cs_canfd_frame_t last_frames[CS_CANFD_FRAMES_PER_PACKET];
    size_t last_count;
} can_state_t;

static const uint8_t fd_lengths[16] = {0u, 1u, 2u, 3u, 4u, 5u, 6u, 7u, 8u, 12u, 16u, 20u, 24u, 32u, 48u, 64u};

static void feed_frame(can_state_t *s, const cs_canfd_frame_t *frame) {
    cs_canfd_chunk_t chunk;
    s->frames_fed++;
    const int r = cs_canfd_rx_accept(&s->can, frame, &chunk);
    FUZZ_CHECK(r == 0 || r == 1);
    if (r == 1) {
        s->chunks++;
        FUZZ_CHECK(chunk.source_index < CS_CANFD_MAX_SOURCES);
        FUZZ_CHECK(chunk.length >= 1u && chunk.length <= CS_CANFD_MAX_DATA && chunk.length <= frame->len);
        FUZZ_CHECK(chunk.data == frame->data);
        FUZZ_CHECK(s->can.sources[chunk.source_index].in_use && s->can.sources[chunk.source_index].node_id ==
                                                                    chunk.node_id);
        cs_mav_parser_t *parser = &s->parsers[chunk.source_index];
        if (chunk.restart) {
            cs_mav_parser_reset(parser);
        }
        size_t offset = 0u;
        /* Each call consumes input or takes a packet the parser held after a resynchronisation (a packet is at
           least 12 bytes, so the parser holds at most CS_MAV_MAX_PACKET_LEN / 12 of them). */
        int got = 1;
        for (size_t guard = 0; guard <= CS_CANFD_MAX_DATA + CS_MAV_MAX_PACKET_LEN / 12u + 1u && got == 1; guard++) {
            size_t consumed = 0u;
            got = cs_mav_rx_bytes(&s->rx, parser, chunk.data + offset, chunk.length - offset, &consumed, &s->msg);
            FUZZ_CHECK(got == 0 || got == 1);
            FUZZ_CHECK(consumed <= chunk.length - offset);
            FUZZ_CHECK(got == 1 || consumed == chunk.length - offset); /* a 0 means everything was used */
            if (got == 1) {
                fuzz_check_accepted(&s->model, &s->msg);
            }
            offset += consumed;
            FUZZ_CHECK(parser->have <= CS_MAV_MAX_PACKET_LEN);
        }
        FUZZ_CHECK(got == 0 && offset == chunk.length);
    }
    const cs_canfd_rx_counters_t *c = &s->can.counters;
    FUZZ_CHECK(c->foreign + c->frames == s->frames_fed);
    FUZZ_CHECK(c->malformed + c->unsynced + c->sources_full + s->chunks == c->frames);
}

static void read_frame(fuzz_in_t *in, bool build_id, cs_canfd_frame_t *frame) {
    memset(frame, 0, sizeof(*frame));
    if (build_id) {
        const uint8_t prio = fuzz_u8(in);
        const uint8_t count = fuzz_u8(in);
        const uint8_t node = fuzz_u8(in);
        const uint8_t seq = fuzz_u8(in);
        frame->can_id = cs_canfd_make_id(prio & 0x7u, (prio & 0x80u) != 0u, count, node, seq);
    } else {
        frame->can_id = (uint32_t)fuzz_uint(in, 4u);
    }
    frame->len = fd_lengths[fuzz_u8(in) & 0x0Fu];
    frame->flags = fuzz_u8(in);
    (void)fuzz_bytes(in, frame->data, frame->len); /* short at the end of the input: the rest stays zero */
}

static void packet_op(can_state_t *s, fuzz_in_t *in, bool sign) {
    fuzz_packet_t p;
    fuzz_read_packet(in, sign, &p);
    const uint8_t node = fuzz_u8(in);
    const uint8_t first_seq = fuzz_u8(in);
    const uint8_t drop_mask = fuzz_u8(in);
    uint8_t bytes[CS_MAV_MAX_PACKET_LEN];
    const size_t n = fuzz_pack(&p, bytes);
    cs_canfd_tx_t tx;
    FUZZ_CHECK(cs_canfd_tx_init(&tx, node) == CS_OK);
    tx.next_seq = first_seq;
    const int count = cs_canfd_tx_segment(&tx, CS_CANFD_PRIO_COMMAND, bytes, n, s->last_frames,
                                          CS_CANFD_FRAMES_PER_PACKET);
    FUZZ_CHECK(count >= 1 && count <= (int)CS_CANFD_FRAMES_PER_PACKET);
    s->last_count = (size_t)count;
    for (size_t i = 0; i < s->last_count; i++) {
        if ((drop_mask & (1u << i)) == 0u) {
            feed_frame(s, &s->last_frames[i]);
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    can_state_t s;
    memset(&s, 0, sizeof(s));
    FUZZ_CHECK(cs_canfd_rx_init(&s.can) == CS_OK);
    for (size_t i = 0; i < CS_CANFD_MAX_SOURCES; i++) {
        cs_mav_parser_reset(&s.parsers[i]);
    }
    fuzz_rx_init_signed(&s.rx);
    fuzz_replay_model_init(&s.model);

    fuzz_in_t in;
    fuzz_in_init(&in, data, size);
    cs_canfd_frame_t frame;
    while (!in.done) {
        const uint8_t op = fuzz_u8(&in);
        switch (op & 0x3u) {
        case 0u:
        case 1u:
            read_frame(&in, (op & 0x3u) == 1u, &frame);
            feed_frame(&s, &frame);
            break;
        case 2u:
            packet_op(&s, &in, (op & 0x4u) == 0u);
            break;
        default:
            for (size_t i = 0; i < s.last_count; i++) {
                feed_frame(&s, &s.last_frames[i]);
            }
            break;
        }
    }
    return 0;
}
