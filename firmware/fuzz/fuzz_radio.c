/// libFuzzer harness: the radio byte input of the firmware (mav_codec receive: MAVLink 2 framing and CRC, the
/// signature check and the replay table), under ASan and UBSan.
///
/// The input is a list of operations; the low 2 bits of each operation byte choose it:
///   0 raw:    n (1 byte), then n bytes fed as received radio bytes (garbage, truncated or damaged packets);
///   1 packet: a packet description (fuzz_read_packet) packed with the codec's own sender, signed with the key
///             when bit 2 of the operation byte is clear, unsigned when it is set; both parsers are reset first
///             (a gap in the stream) so that the outcome is predictable;
///   2 replay: feeds the last packed packet again (a replay when it was signed);
///   3 gap:    resets both parsers (a pause in the byte stream).
/// Every byte goes to two receivers with their own parsers: one with signing (the vectors' key, HEARTBEAT the only
/// unsigned id), one with signing off. Invariants checked after every byte and packet:
///   - every accepted packet of the signing receiver is correctly signed (mavgen's own check) and new for its
///     stream (an independent model of the replay rule), or an unsigned HEARTBEAT;
///   - a well-formed signed packet is accepted exactly when the replay model says so, an unsigned one exactly when
///     it is a HEARTBEAT; the open receiver accepts every well-formed packet;
///   - both receivers complete the same packets and count each exactly once (accepted or one rejection reason),
///     and they see the same CRC errors.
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
    FUZZ_CHECK(fuzz_rx_completed(&s->rx_signed) == s->rx_open.counters.accepted + s->rx_open.counters.crc_errors);
    FUZZ_CHECK(s->rx_signed.counters.crc_errors == s->rx_open.counters.crc_errors);
    FUZZ_CHECK(s->rx_signed.counters.accepted <= s->rx_open.counters.accepted);
}

static void feed(radio_state_t *s, const uint8_t *bytes, size_t length) {
    for (size_t i = 0; i < length; i++) {
        feed_byte(s, bytes[i]);
    }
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
    const cs_mav_rx_cfg_t open_cfg = {NULL, NULL, 0u, 0u};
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
            gap(&s);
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
