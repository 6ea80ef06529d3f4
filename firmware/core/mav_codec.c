/// clusterspace firmware: MAVLink 2 receive and send with signing (see mav_codec.h).
#include "mav_codec.h"

#include <string.h>

#define CS_MAV_SIGNATURE_LEN 6u

void cs_mav_parser_reset(cs_mav_parser_t *parser) {
    if (parser != NULL) {
        memset(parser, 0, sizeof(*parser));
        parser->status.parse_state = MAVLINK_PARSE_STATE_IDLE;
    }
}

int cs_mav_rx_init(cs_mav_rx_t *rx, const cs_mav_rx_cfg_t *cfg) {
    if (rx == NULL || cfg == NULL || (cfg->unsigned_count > 0u && cfg->unsigned_msgids == NULL) ||
        cfg->unsigned_count > CS_MAV_MAX_UNSIGNED_IDS) {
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

/// Applies signature and replay rules to a signed frame; updates the stream table only on acceptance.
static bool accept_signed(cs_mav_rx_t *rx, const mavlink_message_t *frame) {
    if (!signature_matches(rx, frame)) {
        rx->counters.bad_signature++;
        return false;
    }
    const uint8_t link_id = frame->signature[0];
    const uint64_t ts = signature_timestamp(frame);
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

int cs_mav_rx_byte(cs_mav_rx_t *rx, cs_mav_parser_t *parser, uint8_t byte, mavlink_message_t *msg) {
    if (rx == NULL || parser == NULL || msg == NULL) {
        return CS_ERR_ARGUMENT;
    }
    parser->status.signing = NULL;  // signatures are checked below, with counters per reason
    parser->status.signing_streams = NULL;
    const uint8_t framing = mavlink_frame_char_buffer(&parser->frame, &parser->status, byte, NULL, NULL);
    int result = 0;
    if (framing == MAVLINK_FRAMING_BAD_CRC && parser->status.parse_state == MAVLINK_PARSE_STATE_IDLE) {
        /* A signed packet reports BAD_CRC twice: after the CRC and after the signature; count it once, at the end. */
        rx->counters.crc_errors++;
    } else if (framing == MAVLINK_FRAMING_OK) {
        const mavlink_message_t *frame = &parser->frame;
        const bool is_signed = (frame->incompat_flags & MAVLINK_IFLAG_SIGNED) != 0u;
        bool ok = true;
        if (rx->signing) {
            if (is_signed) {
                ok = accept_signed(rx, frame);
            } else if (!unsigned_allowed(rx, frame->msgid)) {
                rx->counters.unsigned_rejected++;
                ok = false;
            }
        }
        if (ok) {
            memcpy(msg, frame, sizeof(*msg));
            rx->counters.accepted++;
            result = 1;
        }
    }
    return result;
}

int cs_mav_rx_bytes(cs_mav_rx_t *rx, cs_mav_parser_t *parser, const uint8_t *bytes, size_t length,
                    size_t *consumed, mavlink_message_t *msg) {
    if (rx == NULL || parser == NULL || (bytes == NULL && length > 0u) || consumed == NULL || msg == NULL) {
        return CS_ERR_ARGUMENT;
    }
    int result = 0;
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
    (void)mavlink_finalize_message_buffer(&msg, tx->system_id, tx->component_id, &tx->status, entry->min_msg_len,
                                          entry->max_msg_len, entry->crc_extra);
    const uint16_t written = mavlink_msg_to_send_buffer(out, &msg);
    if (tx->signing) {
        tx->last_timestamp_10us = ts;
        tx->any_sent = true;
    }
    return (int)written;
}
