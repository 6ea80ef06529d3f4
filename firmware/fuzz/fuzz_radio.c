/// libFuzzer harness: the radio byte input of the firmware (mav_codec receive: MAVLink 2 framing and CRC, the
/// signature check and the replay table), under ASan and UBSan.
///
/// The input is a list of operations; the low 2 bits of each operation byte choose it:
///   0 raw:    n (1 byte), then n bytes fed as received radio bytes (garbage, truncated or damaged packets);
///   1 packet: a packet description (fuzz_read_packet) packed with the codec's own sender, signed with the key
///             when bit 2 of the operation byte is clear, unsigned when it is set; both parsers are reset first
///             (a gap in the stream) so that the outcome is predictable;
///   2 replay: feeds the last packed packet again (a replay when it was signed);
///   3 gap:    resets both parsers (a pause in the byte stream), or (bit 2 set) the resynchronisation test: n
///             bytes of garbage, then a packet as in 1, then CS_MAV_MAX_PACKET_LEN zero bytes, without a reset.
/// Every byte goes to two receivers with their own parsers: one with signing (the vectors' key, HEARTBEAT the only
/// unsigned id), one with signing off. Invariants checked after every byte and packet:
///   - every accepted packet of the signing receiver is correctly signed (mavgen's own check) and new for its
///     stream (an independent model of the replay rule), or an unsigned HEARTBEAT;
///   - a well-formed signed packet is accepted exactly when the replay model says so, an unsigned one exactly when
///     it is a HEARTBEAT; the open receiver accepts every well-formed packet;
///   - after garbage, a well-formed packet followed by a frame's length of zeros gives the open receiver a packet
///     (the framing resynchronises: no fake or truncated header takes it; only a frame of the garbage with a good
///     CRC overlapping it, a 16-bit collision the fuzzer might craft, could come out instead);
///   - a parser never holds more than CS_MAV_MAX_PACKET_LEN bytes.
/// (The two receivers may frame differently after a bad signature: the signing one searches the signature block
/// again, the open one takes the packet.)
#include "fuzz_common.h"

typedef struct {
    cs_mav_rx_t rx_signed;
    cs_mav_parser_t parser_signed;
    cs_mav_rx_t rx_open;
    cs_mav_parser_t parser_open;
    fuzz_replay_model_t model;
    mavlink_message_t msg;
    uint8_t last_packet[CS_MAV_MAX_PACKET_LEN];
    size_t last_len;
} radio_state_t;

/// Feeds one byte to both receivers and checks what they accepted and counted.
static void feed_byte(radio_state_t *s, uint8_t byte) {
    int r = cs_mav_rx_byte(&s->rx_signed, &s->parser_signed, byte, &s->msg);
    FUZZ_CHECK(r == 0 || r == 1);
    if (r == 1) {
        fuzz_check_accepted(&s->model, &s->msg);
    }
    r = cs_mav_rx_byte(&s->rx_open, &s->parser_open, byte, &s->msg);
    FUZZ_CHECK(r == 0 || r == 1);
    if (r == 1) {
        FUZZ_CHECK(s->msg.len <= MAVLINK_MAX_PAYLOAD_LEN);
    }
    FUZZ_CHECK(s->parser_signed.have <= CS_MAV_MAX_PACKET_LEN && s->parser_open.have <= CS_MAV_MAX_PACKET_LEN);
}

static void feed(radio_state_t *s, const uint8_t *bytes, size_t length) {
    for (size_t i = 0; i < length; i++) {
        feed_byte(s, bytes[i]);
    }
}

/// Garbage, then a well-formed packet, then zeros: the open receiver must find the packet (see the invariants).
static void resync_op(radio_state_t *s, fuzz_in_t *in) {
    uint8_t garbage[255];
    const size_t n = fuzz_bytes(in, garbage, fuzz_u8(in));
    feed(s, garbage, n);
    fuzz_packet_t p;
    fuzz_read_packet(in, true, &p);
    s->last_len = fuzz_pack(&p, s->last_packet);
    const uint32_t accepted = s->rx_open.counters.accepted;
    feed(s, s->last_packet, s->last_len);
    static const uint8_t zeros[CS_MAV_MAX_PACKET_LEN] = {0};
    feed(s, zeros, sizeof zeros);
    /* Drain what the parser holds: the packet may come from a search after the zeros closed a fake frame. */
    size_t used = 0u;
    for (size_t guard = 0; guard <= CS_MAV_MAX_PACKET_LEN / 12u + 1u; guard++) {
        if (cs_mav_rx_bytes(&s->rx_open, &s->parser_open, NULL, 0u, &used, &s->msg) != 1) {
            break;
        }
    }
    /* The open receiver takes every frame with a good CRC: the packet, or a frame of the garbage that overlapped
       it (which a 16-bit CRC collision could make). Either way at least one packet came out. */
    FUZZ_CHECK(s->rx_open.counters.accepted - accepted >= 1u);
}

static void gap(radio_state_t *s) {
    cs_mav_parser_reset(&s->parser_signed);
    cs_mav_parser_reset(&s->parser_open);
}

static void packet_op(radio_state_t *s, fuzz_in_t *in, bool sign) {
    fuzz_packet_t p;
    fuzz_read_packet(in, sign, &p);
    const uint32_t msgid = cs_vectors[p.vector_index].msgid;
    const bool expect = sign ? fuzz_replay_would_accept(&s->model, p.sysid, p.compid, p.link_id, p.timestamp_10us)
                             : msgid == MAVLINK_MSG_ID_HEARTBEAT;
    s->last_len = fuzz_pack(&p, s->last_packet);
    gap(s);
    const uint32_t before_signed = s->rx_signed.counters.accepted;
    const uint32_t before_open = s->rx_open.counters.accepted;
    feed(s, s->last_packet, s->last_len);
    FUZZ_CHECK(s->rx_open.counters.accepted == before_open + 1u);
    FUZZ_CHECK(s->rx_signed.counters.accepted == before_signed + (expect ? 1u : 0u));
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    radio_state_t s;
    memset(&s, 0, sizeof(s));
    fuzz_rx_init_signed(&s.rx_signed);
    const cs_mav_rx_cfg_t open_cfg = {NULL, NULL, 0u, 0u, 0u, 0u};
    FUZZ_CHECK(cs_mav_rx_init(&s.rx_open, &open_cfg) == CS_OK);
    fuzz_replay_model_init(&s.model);
    gap(&s);

    fuzz_in_t in;
    fuzz_in_init(&in, data, size);
    uint8_t raw[255];
    while (!in.done) {
        const uint8_t op = fuzz_u8(&in);
        switch (op & 0x3u) {
        case 0u: {
            const size_t n = fuzz_bytes(&in, raw, fuzz_u8(&in));
            feed(&s, raw, n);
            break;
        }
        case 1u:
            packet_op(&s, &in, (op & 0x4u) == 0u);
            break;
        case 2u:
            feed(&s, s.last_packet, s.last_len);
            break;
        default:
            if ((op & 0x4u) != 0u) {
                resync_op(&s, &in);
            } else {
                gap(&s);
            }
            break;
        }
    }
    /* The bulk interface must agree with the byte one: consumed never exceeds the length. */
    size_t consumed = 0u;
    const int r = cs_mav_rx_bytes(&s.rx_signed, &s.parser_signed, data, size, &consumed, &s.msg);
    FUZZ_CHECK(r == 0 || r == 1);
    FUZZ_CHECK(consumed <= size);
    if (r == 1) {
        fuzz_check_accepted(&s.model, &s.msg);
    }
    return 0;
}
