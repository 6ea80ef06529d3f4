/// clusterspace firmware: MAVLink 2 receive and send with signing (see mav_codec.h).
#include "mav_codec.h"

#include <string.h>

#define CS_MAV_SIGNATURE_LEN 6u

void cs_mav_parser_reset(cs_mav_parser_t *parser) {
    if (parser != NULL) {
        memset(parser, 0, sizeof(*parser));
    }
}

int cs_mav_rx_init(cs_mav_rx_t *rx, const cs_mav_rx_cfg_t *cfg) {
    if (rx == NULL || cfg == NULL || (cfg->unsigned_count > 0u && cfg->unsigned_msgids == NULL) ||
        cfg->unsigned_count > CS_MAV_MAX_UNSIGNED_IDS || cfg->ignore_sysid_first > cfg->ignore_sysid_last ||
        (cfg->ignore_sysid_first == 0u && cfg->ignore_sysid_last > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    memset(rx, 0, sizeof(*rx));
    rx->signing = cfg->key != NULL;
    if (rx->signing) {
        memcpy(rx->key, cfg->key, CS_MAV_KEY_LEN);
    }
    for (size_t i = 0; i < cfg->unsigned_count; i++) {
        rx->unsigned_msgids[i] = cfg->unsigned_msgids[i];
    }
    rx->unsigned_count = cfg->unsigned_count;
    rx->new_stream_window_10us = cfg->new_stream_window_10us;
    rx->ignore_sysid_first = cfg->ignore_sysid_first;
    rx->ignore_sysid_last = cfg->ignore_sysid_last;
    return CS_OK;
}

static bool unsigned_allowed(const cs_mav_rx_t *rx, uint32_t msgid) {
    bool allowed = false;
    for (size_t i = 0; i < rx->unsigned_count; i++) {
        allowed = allowed || (rx->unsigned_msgids[i] == msgid);
    }
    return allowed;
}

/// Writes the 10 header bytes of a MAVLink 2 frame as they were on the wire.
static void header_bytes(const mavlink_message_t *frame, uint8_t header[MAVLINK_NUM_HEADER_BYTES]) {
    header[0] = frame->magic;
    header[1] = frame->len;
    header[2] = frame->incompat_flags;
    header[3] = frame->compat_flags;
    header[4] = frame->seq;
    header[5] = frame->sysid;
    header[6] = frame->compid;
    header[7] = (uint8_t)(frame->msgid & 0xFFu);
    header[8] = (uint8_t)((frame->msgid >> 8) & 0xFFu);
    header[9] = (uint8_t)((frame->msgid >> 16) & 0xFFu);
}

static bool signature_matches(const cs_mav_rx_t *rx, const mavlink_message_t *frame) {
    uint8_t header[MAVLINK_NUM_HEADER_BYTES];
    uint8_t expected[CS_MAV_SIGNATURE_LEN];
    mavlink_sha256_ctx ctx;
    header_bytes(frame, header);
    mavlink_sha256_init(&ctx);
    mavlink_sha256_update(&ctx, rx->key, CS_MAV_KEY_LEN);
    mavlink_sha256_update(&ctx, header, MAVLINK_NUM_HEADER_BYTES);
    mavlink_sha256_update(&ctx, _MAV_PAYLOAD(frame), frame->len);
    mavlink_sha256_update(&ctx, frame->ck, 2u);
    mavlink_sha256_update(&ctx, frame->signature, 7u);  // link id and 48-bit timestamp
    mavlink_sha256_final_48(&ctx, expected);
    /* Constant-time compare: the time taken must not reveal how many bytes matched. */
    uint8_t diff = 0u;
    for (size_t i = 0; i < CS_MAV_SIGNATURE_LEN; i++) {
        diff = (uint8_t)(diff | (expected[i] ^ frame->signature[7u + i]));
    }
    return diff == 0u;
}

static uint64_t signature_timestamp(const mavlink_message_t *frame) {
    uint64_t ts = 0u;
    for (size_t i = 0; i < 6u; i++) {
        ts |= (uint64_t)frame->signature[1u + i] << (8u * i);
    }
    return ts;
}

/// Applies the floor, signature and replay rules to a signed frame; updates the stream table only on acceptance.
static bool accept_signed(cs_mav_rx_t *rx, const mavlink_message_t *frame) {
    if (!signature_matches(rx, frame)) {
        rx->counters.bad_signature++;
        return false;
    }
    const uint8_t link_id = frame->signature[0];
    const uint64_t ts = signature_timestamp(frame);
    if (ts < rx->floor_10us) {
        rx->counters.too_old++;
        return false;
    }
    size_t found = rx->stream_count;
    for (size_t i = 0; i < rx->stream_count; i++) {
        if (rx->streams[i].sysid == frame->sysid && rx->streams[i].compid == frame->compid &&
            rx->streams[i].link_id == link_id) {
            found = i;
        }
    }
    if (found < rx->stream_count) {
        if (ts <= rx->streams[found].last_timestamp_10us) {
            rx->counters.replayed++;
            return false;
        }
    } else {
        if (rx->stream_count >= CS_MAV_MAX_STREAMS) {
            rx->counters.streams_full++;
            return false;
        }
        if (rx->new_stream_window_10us > 0u && ts + rx->new_stream_window_10us < rx->newest_timestamp_10us) {
            rx->counters.replayed++;
            return false;
        }
        rx->streams[found].sysid = frame->sysid;
        rx->streams[found].compid = frame->compid;
        rx->streams[found].link_id = link_id;
        rx->stream_count++;
    }
    rx->streams[found].last_timestamp_10us = ts;
    if (ts > rx->newest_timestamp_10us) {
        rx->newest_timestamp_10us = ts;
    }
    return true;
}

int cs_mav_rx_set_floor(cs_mav_rx_t *rx, uint64_t floor_10us, const mavlink_message_t *keep) {
    if (rx == NULL || floor_10us > CS_MAV_TIMESTAMP_MAX) {
        return CS_ERR_ARGUMENT;
    }
    rx->floor_10us = floor_10us;
    memset(rx->streams, 0, sizeof rx->streams);
    rx->stream_count = 0u;
    if (keep != NULL && (keep->incompat_flags & MAVLINK_IFLAG_SIGNED) != 0u) {
        rx->streams[0].sysid = keep->sysid;
        rx->streams[0].compid = keep->compid;
        rx->streams[0].link_id = keep->signature[0];
        rx->streams[0].last_timestamp_10us = signature_timestamp(keep);
        rx->stream_count = 1u;
    }
    return CS_OK;
}

uint64_t cs_mav_signature_timestamp(const mavlink_message_t *msg) {
    return (msg != NULL && (msg->incompat_flags & MAVLINK_IFLAG_SIGNED) != 0u) ? signature_timestamp(msg) : 0u;
}

/* ---------- framing ---------- */

#define MAV_STX 0xFDu
#define MAV_HEADER_LEN ((size_t)MAVLINK_NUM_HEADER_BYTES)
#define MAV_CRC_LEN 2u

/// Drops the first `from` bytes the parser holds, then every byte up to the next start byte. These bytes belonged
/// to a dropped frame (already counted), so they are not junk: junk is counted where a byte arrives outside a frame.
static void resync(cs_mav_rx_t *rx, cs_mav_parser_t *p, size_t from) {
    (void)rx;
    size_t k = from < p->have ? from : p->have;
    while (k < p->have && p->raw[k] != MAV_STX) {
        k++;
    }
    memmove(p->raw, p->raw + k, p->have - k);
    p->have -= k;
    p->need = 0u;
    p->seen = p->seen > k ? p->seen - k : 0u;
    p->verified = p->verified > k ? p->verified - k : 0u;
}

/// Counts one dropped frame starting at raw[0] unless it lies inside an earlier dropped frame, and marks its
/// `length` bytes as part of a dropped frame.
static void count_drop(cs_mav_parser_t *p, uint32_t *counter, size_t length) {
    if (p->seen == 0u) {
        (*counter)++;
    }
    p->seen = p->seen > length ? p->seen : length;
}

/// Checks the header in raw[0..10): known incompatibility flags, a message id of the dialect, a payload length that
/// message can have. Sets need (the frame's full length) and returns true, or counts the reason and returns false.
static bool header_ok(cs_mav_rx_t *rx, cs_mav_parser_t *p) {
    const uint8_t len = p->raw[1];
    const uint8_t flags = p->raw[2];
    const uint32_t msgid = (uint32_t)p->raw[7] | ((uint32_t)p->raw[8] << 8) | ((uint32_t)p->raw[9] << 16);
    bool ok = false;
    if ((flags & (uint8_t)~MAVLINK_IFLAG_MASK) != 0u) {
        count_drop(p, &rx->counters.bad_flags, MAV_HEADER_LEN);
    } else {
        const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(msgid);
        if (entry == NULL) {
            count_drop(p, &rx->counters.unknown_msgid, MAV_HEADER_LEN);
        } else if (len == 0u || len > entry->max_msg_len) {
            count_drop(p, &rx->counters.bad_length, MAV_HEADER_LEN);
        } else {
            p->need = MAV_HEADER_LEN + len + MAV_CRC_LEN +
                      ((flags & MAVLINK_IFLAG_SIGNED) != 0u ? (size_t)MAVLINK_SIGNATURE_BLOCK_LEN : 0u);
            ok = true;
        }
    }
    return ok;
}

/// The complete frame in raw[0..need) as a mavlink_message_t (payload zero-filled beyond its length).
static void build_frame(const cs_mav_parser_t *p, uint16_t crc, mavlink_message_t *frame) {
    const uint8_t len = p->raw[1];
    memset(frame, 0, sizeof(*frame));
    frame->checksum = crc;
    frame->magic = p->raw[0];
    frame->len = len;
    frame->incompat_flags = p->raw[2];
    frame->compat_flags = p->raw[3];
    frame->seq = p->raw[4];
    frame->sysid = p->raw[5];
    frame->compid = p->raw[6];
    frame->msgid = ((uint32_t)p->raw[7] | ((uint32_t)p->raw[8] << 8) | ((uint32_t)p->raw[9] << 16)) & 0xFFFFFFu;
    memcpy(_MAV_PAYLOAD_NON_CONST(frame), &p->raw[MAV_HEADER_LEN], len);
    frame->ck[0] = p->raw[MAV_HEADER_LEN + len];
    frame->ck[1] = p->raw[MAV_HEADER_LEN + len + 1u];
    if ((frame->incompat_flags & MAVLINK_IFLAG_SIGNED) != 0u) {
        memcpy(frame->signature, &p->raw[MAV_HEADER_LEN + len + MAV_CRC_LEN], MAVLINK_SIGNATURE_BLOCK_LEN);
    }
}

/// Judges the complete frame in raw[0..need): CRC, then the signing policy. Drops its bytes: all of them, or only
/// the start byte after a bad CRC, or all but the signature block after a bad signature (both searched again).
static int complete(cs_mav_rx_t *rx, cs_mav_parser_t *p, mavlink_message_t *msg) {
    const uint8_t len = p->raw[1];
    const uint32_t msgid = (uint32_t)p->raw[7] | ((uint32_t)p->raw[8] << 8) | ((uint32_t)p->raw[9] << 16);
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(msgid); /* not NULL: header_ok found it */
    uint16_t crc = 0u;
    crc_init(&crc);
    crc_accumulate_buffer(&crc, (const char *)&p->raw[1], (uint16_t)(MAV_HEADER_LEN - 1u + len));
    crc_accumulate(entry != NULL ? entry->crc_extra : 0u, &crc);
    if (entry == NULL || p->raw[MAV_HEADER_LEN + len] != (uint8_t)(crc & 0xFFu) ||
        p->raw[MAV_HEADER_LEN + len + 1u] != (uint8_t)(crc >> 8)) {
        /* Counted unless it starts in the signature block of a frame whose CRC matched. Those 13 bytes are searched
           again only in case bytes were lost there; on a clean link they are the signature, which holds a start byte
           and a plausible header now and then: a robot hearing two others for a minute, in about one run (one key)
           in a hundred. */
        if (p->verified == 0u) {
            rx->counters.crc_errors++;
        }
        p->seen = p->seen > p->need ? p->seen : p->need;
        resync(rx, p, 1u);
        return 0;
    }
    build_frame(p, crc, msg);
    const size_t need = p->need;
    const bool is_signed = (msg->incompat_flags & MAVLINK_IFLAG_SIGNED) != 0u;
    if (rx->ignore_sysid_last > 0u && msg->sysid >= rx->ignore_sysid_first && msg->sysid <= rx->ignore_sysid_last) {
        rx->counters.ignored_sysid++;
        /* Its signature block is not checked, so it may hold the start of the next packet: searched again. */
        p->seen = p->seen > need ? p->seen : need;
        p->verified = p->verified > need ? p->verified : need;
        resync(rx, p, is_signed ? need - MAVLINK_SIGNATURE_BLOCK_LEN : need);
        return 0;
    }
    bool ok = true;
    if (rx->signing) {
        if (is_signed) {
            const uint32_t bad = rx->counters.bad_signature;
            ok = accept_signed(rx, msg);
            if (rx->counters.bad_signature != bad) {
                /* A truncated packet's "signature" may hold the start of the next genuine packet. */
                p->seen = p->seen > need ? p->seen : need;
                p->verified = p->verified > need ? p->verified : need;
                resync(rx, p, need - MAVLINK_SIGNATURE_BLOCK_LEN);
                return 0;
            }
        } else if (!unsigned_allowed(rx, msg->msgid)) {
            rx->counters.unsigned_rejected++;
            ok = false;
        }
    }
    memmove(p->raw, p->raw + need, p->have - need);
    p->have -= need;
    p->need = 0u;
    p->seen = p->seen > need ? p->seen - need : 0u;
    p->verified = p->verified > need ? p->verified - need : 0u;
    if (ok) {
        rx->counters.accepted++;
    }
    return ok ? 1 : 0;
}

/// Examines the bytes the parser holds until they are the start of a valid frame still arriving, or a packet was
/// accepted (returns 1). Every pass drops at least one byte or ends, so at most CS_MAV_MAX_PACKET_LEN + 1 passes.
static int settle(cs_mav_rx_t *rx, cs_mav_parser_t *p, mavlink_message_t *msg) {
    int result = 0;
    for (size_t pass = 0; pass <= CS_MAV_MAX_PACKET_LEN && result == 0 && p->have > 0u; pass++) {
        if (p->raw[0] != MAV_STX) {
            resync(rx, p, 0u);
        } else if (p->have < MAV_HEADER_LEN) {
            break;
        } else if (p->need == 0u && !header_ok(rx, p)) {
            resync(rx, p, 1u); /* dropped at once: the next start byte may be inside this header */
        } else if (p->have < p->need) {
            break;
        } else {
            result = complete(rx, p, msg);
        }
    }
    return result;
}

int cs_mav_rx_byte(cs_mav_rx_t *rx, cs_mav_parser_t *parser, uint8_t byte, mavlink_message_t *msg) {
    if (rx == NULL || parser == NULL || msg == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (parser->have == 0u && byte != MAV_STX) {
        rx->counters.junk_bytes++;
        return 0;
    }
    if (parser->have >= CS_MAV_MAX_PACKET_LEN) { /* unreachable (a frame is judged at need <= 280): stay safe */
        resync(rx, parser, 1u);
    }
    parser->raw[parser->have++] = byte;
    return settle(rx, parser, msg);
}

int cs_mav_rx_bytes(cs_mav_rx_t *rx, cs_mav_parser_t *parser, const uint8_t *bytes, size_t length,
                    size_t *consumed, mavlink_message_t *msg) {
    if (rx == NULL || parser == NULL || (bytes == NULL && length > 0u) || consumed == NULL || msg == NULL) {
        return CS_ERR_ARGUMENT;
    }
    int result = settle(rx, parser, msg); /* what an earlier resynchronisation left comes first */
    size_t used = 0u;
    while (used < length && result == 0) {
        result = cs_mav_rx_byte(rx, parser, bytes[used], msg);
        used++;
    }
    *consumed = used;
    return result;
}

int cs_mav_tx_init(cs_mav_tx_t *tx, const cs_mav_tx_cfg_t *cfg) {
    if (tx == NULL || cfg == NULL) {
        return CS_ERR_ARGUMENT;
    }
    memset(tx, 0, sizeof(*tx));
    tx->system_id = cfg->system_id;
    tx->component_id = cfg->component_id;
    tx->signing = cfg->key != NULL;
    tx->status.current_tx_seq = cfg->first_seq;
    tx->sign.link_id = cfg->link_id;
    if (tx->signing) {
        memcpy(tx->sign.secret_key, cfg->key, CS_MAV_KEY_LEN);
        tx->sign.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
    }
    return CS_OK;
}

int cs_mav_tx_pack(cs_mav_tx_t *tx, uint32_t msgid, const void *payload, size_t payload_len,
                   uint64_t timestamp_10us, uint8_t *out, size_t capacity) {
    if (tx == NULL || (payload == NULL && payload_len > 0u) || out == NULL || timestamp_10us > CS_MAV_TIMESTAMP_MAX) {
        return CS_ERR_ARGUMENT;
    }
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(msgid);
    if (entry == NULL) {
        return CS_ERR_NOT_FOUND;
    }
    /* Generated structs are laid out in wire order with only tail padding (at most 7 bytes): sizeof may exceed
       the wire length, and only the wire length is copied. */
    if (payload_len > (size_t)entry->max_msg_len + 7u) {
        return CS_ERR_ARGUMENT;
    }
    const size_t copy_len = payload_len < entry->max_msg_len ? payload_len : entry->max_msg_len;
    uint64_t ts = timestamp_10us;
    if (tx->any_sent && ts <= tx->last_timestamp_10us) {
        ts = tx->last_timestamp_10us + 1u;
    }
    if (tx->signing && ts > CS_MAV_TIMESTAMP_MAX) {
        return CS_ERR_ARGUMENT;
    }
    mavlink_message_t msg;
    memset(&msg, 0, sizeof(msg));
    if (copy_len > 0u) {
        memcpy(_MAV_PAYLOAD_NON_CONST(&msg), payload, copy_len);
    }
    msg.msgid = msgid & 0xFFFFFFu;  // entry != NULL: the id fits 24 bits
    const size_t trimmed = _mav_trim_payload(_MAV_PAYLOAD(&msg), entry->max_msg_len);
    const size_t needed = trimmed + MAVLINK_NUM_NON_PAYLOAD_BYTES + (tx->signing ? MAVLINK_SIGNATURE_BLOCK_LEN : 0u);
    if (capacity < needed) {
        return CS_ERR_CAPACITY;
    }
    tx->sign.timestamp = ts;
    tx->status.signing = tx->signing ? &tx->sign : NULL;
    /* mavgen's finalize returns the packet length, which mavlink_msg_to_send_buffer gives below anyway. */
    (void)mavlink_finalize_message_buffer(&msg, tx->system_id, tx->component_id, &tx->status, entry->min_msg_len,
                                          entry->max_msg_len, entry->crc_extra);
    const uint16_t written = mavlink_msg_to_send_buffer(out, &msg);
    if (tx->signing) {
        tx->last_timestamp_10us = ts;
        tx->any_sent = true;
    }
    return (int)written;
}
