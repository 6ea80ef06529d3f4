/// clusterspace fuzzing: helpers shared by the libFuzzer harnesses of firmware/fuzz/ (host only, never firmware).
///
/// - fuzz_in_t: a cursor over the fuzzer's input; reads past the end give zeros and set `done`.
/// - An independent signature oracle: mavgen's own mavlink_signature_check, run with a fresh signing state, says
///   whether an accepted packet's signature really matches the key (the codec computes it with its own code).
/// - fuzz_replay_model_t: a plain re-statement of the codec's replay rule (per (sysid, compid, link id) stream the
///   timestamp must increase; a new stream must not be older than the window behind the newest accepted one; at most
///   CS_MAV_MAX_STREAMS streams), to predict what the codec must accept and to check what it did accept.
/// - fuzz_pack_signed: packs one message of the shared vectors' ids with the vectors' key and given header.
/// Every harness aborts (FUZZ_CHECK) on a broken invariant, so libFuzzer records the input as a finding.
#ifndef CS_FUZZ_COMMON_H
#define CS_FUZZ_COMMON_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cs_vectors.h"
#include "mav_codec.h"

#define FUZZ_CHECK(cond)                                                                   \
    do {                                                                                   \
        if (!(cond)) {                                                                     \
            fprintf(stderr, "fuzz invariant broken at %s:%d: %s\n", __FILE__, __LINE__, #cond); \
            abort();                                                                       \
        }                                                                                  \
    } while (0)

/// The window for new signed streams used by every harness (MAVLink's one minute, in 10 us units).
#define FUZZ_NEW_STREAM_WINDOW_10US 6000000ull

typedef struct {
    const uint8_t *data;
    size_t size;
    size_t pos;
    bool done;
} fuzz_in_t;

static inline void fuzz_in_init(fuzz_in_t *in, const uint8_t *data, size_t size) {
    in->data = data;
    in->size = size;
    in->pos = 0u;
    in->done = size == 0u;
}

static inline uint8_t fuzz_u8(fuzz_in_t *in) {
    uint8_t value = 0u;
    if (in->pos < in->size) {
        value = in->data[in->pos];
        in->pos++;
    }
    in->done = in->pos >= in->size;
    return value;
}

/// Little-endian unsigned integer of n (<= 8) bytes.
static inline uint64_t fuzz_uint(fuzz_in_t *in, size_t n) {
    uint64_t value = 0u;
    for (size_t i = 0; i < n && i < 8u; i++) {
        value |= (uint64_t)fuzz_u8(in) << (8u * i);
    }
    return value;
}

/// Up to n bytes (fewer at the end of the input); returns how many were copied into out.
static inline size_t fuzz_bytes(fuzz_in_t *in, uint8_t *out, size_t n) {
    size_t left = in->size - in->pos;
    size_t count = n < left ? n : left;
    if (count > 0u) {
        memcpy(out, &in->data[in->pos], count);
        in->pos += count;
    }
    in->done = in->pos >= in->size;
    return count;
}

/// The key of the shared vectors (all vectors carry the same one).
static inline const uint8_t *fuzz_key(void) {
    return cs_vectors[0].key;
}

static inline uint64_t fuzz_signature_timestamp(const mavlink_message_t *msg) {
    uint64_t ts = 0u;
    for (size_t i = 0; i < 6u; i++) {
        ts |= (uint64_t)msg->signature[1u + i] << (8u * i);
    }
    return ts;
}

/// True when msg carries a signature that mavgen's own check accepts for the vectors' key.
static inline bool fuzz_signature_oracle(const mavlink_message_t *msg) {
    mavlink_signing_t signing;
    mavlink_signing_streams_t streams;
    memset(&signing, 0, sizeof(signing));
    memset(&streams, 0, sizeof(streams));
    memcpy(signing.secret_key, fuzz_key(), sizeof(signing.secret_key));
    return (msg->incompat_flags & MAVLINK_IFLAG_SIGNED) != 0u && mavlink_signature_check(&signing, &streams, msg);
}

typedef struct {
    uint8_t sysid;
    uint8_t compid;
    uint8_t link_id;
    uint64_t last_10us;
} fuzz_stream_t;

typedef struct {
    fuzz_stream_t streams[CS_MAV_MAX_STREAMS];
    size_t count;
    uint64_t newest_10us;
} fuzz_replay_model_t;

static inline void fuzz_replay_model_init(fuzz_replay_model_t *m) {
    memset(m, 0, sizeof(*m));
}

static inline size_t fuzz_replay_find(const fuzz_replay_model_t *m, uint8_t sysid, uint8_t compid, uint8_t link) {
    size_t found = m->count;
    for (size_t i = 0; i < m->count; i++) {
        if (m->streams[i].sysid == sysid && m->streams[i].compid == compid && m->streams[i].link_id == link) {
            found = i;
        }
    }
    return found;
}

/// Whether a correctly signed packet of this stream and timestamp must be accepted.
static inline bool fuzz_replay_would_accept(const fuzz_replay_model_t *m, uint8_t sysid, uint8_t compid,
                                            uint8_t link, uint64_t ts) {
    size_t i = fuzz_replay_find(m, sysid, compid, link);
    if (i < m->count) {
        return ts > m->streams[i].last_10us;
    }
    return m->count < CS_MAV_MAX_STREAMS && ts + FUZZ_NEW_STREAM_WINDOW_10US >= m->newest_10us;
}

/// Checks that an accepted signed packet obeys the replay rule, then records it.
static inline void fuzz_replay_accepted(fuzz_replay_model_t *m, const mavlink_message_t *msg) {
    const uint8_t link = msg->signature[0];
    const uint64_t ts = fuzz_signature_timestamp(msg);
    FUZZ_CHECK(fuzz_replay_would_accept(m, msg->sysid, msg->compid, link, ts));
    size_t i = fuzz_replay_find(m, msg->sysid, msg->compid, link);
    if (i == m->count) {
        m->streams[i].sysid = msg->sysid;
        m->streams[i].compid = msg->compid;
        m->streams[i].link_id = link;
        m->count++;
    }
    m->streams[i].last_10us = ts;
    if (ts > m->newest_10us) {
        m->newest_10us = ts;
    }
}

/// Checks one packet accepted by a receiver with the vectors' key and HEARTBEAT as the only unsigned id: it is
/// correctly signed (by the oracle) and new for its stream, or an unsigned HEARTBEAT. Decodes it when its id is
/// one of the vectors' so that ASan sees the generated decoders read it.
static inline void fuzz_check_accepted(fuzz_replay_model_t *m, const mavlink_message_t *msg) {
    FUZZ_CHECK(msg->len <= MAVLINK_MAX_PAYLOAD_LEN);
    FUZZ_CHECK(msg->msgid <= 0xFFFFFFu);
    if ((msg->incompat_flags & MAVLINK_IFLAG_SIGNED) != 0u) {
        FUZZ_CHECK(fuzz_signature_oracle(msg));
        fuzz_replay_accepted(m, msg);
    } else {
        FUZZ_CHECK(msg->msgid == MAVLINK_MSG_ID_HEARTBEAT);
    }
    for (size_t i = 0; i < CS_VECTOR_COUNT; i++) {
        if (cs_vectors[i].msgid == msg->msgid) {
            (void)cs_vectors[i].decode_matches(msg); /* decoded for ASan; fuzzed fields need not match */
        }
    }
}

/// The rx configuration every harness uses: the vectors' key, HEARTBEAT accepted unsigned, one-minute window.
static inline void fuzz_rx_init_signed(cs_mav_rx_t *rx) {
    static const uint32_t unsigned_ids[] = {MAVLINK_MSG_ID_HEARTBEAT};
    const cs_mav_rx_cfg_t cfg = {fuzz_key(), unsigned_ids, 1u, FUZZ_NEW_STREAM_WINDOW_10US, 0u, 0u};
    FUZZ_CHECK(cs_mav_rx_init(rx, &cfg) == CS_OK);
}

/// Packets completed by rx so far, whatever their fate.
static inline uint32_t fuzz_rx_completed(const cs_mav_rx_t *rx) {
    const cs_mav_rx_counters_t *c = &rx->counters;
    return c->accepted + c->crc_errors + c->unsigned_rejected + c->bad_signature + c->replayed + c->streams_full;
}

/// Header and payload of one packet built by a harness from its input.
typedef struct {
    size_t vector_index;  ///< Which of the shared vectors' message ids.
    uint8_t sysid;
    uint8_t compid;
    uint8_t link_id;
    bool sign;
    uint64_t timestamp_10us;  ///< 48 bits.
    uint8_t payload[MAVLINK_MAX_PAYLOAD_LEN];
} fuzz_packet_t;

/// Reads a packet description: vector index, sysid, compid, link id, 6-byte timestamp, payload length and bytes
/// (a missing payload is zero: the message's fields take the fuzzer's bytes in wire order).
static inline void fuzz_read_packet(fuzz_in_t *in, bool sign, fuzz_packet_t *p) {
    memset(p, 0, sizeof(*p));
    p->vector_index = fuzz_u8(in) % CS_VECTOR_COUNT;
    p->sysid = fuzz_u8(in);
    p->compid = fuzz_u8(in);
    p->link_id = fuzz_u8(in);
    p->sign = sign;
    p->timestamp_10us = fuzz_uint(in, 6u);
    (void)fuzz_bytes(in, p->payload, fuzz_u8(in)); /* short at the end of the input: the rest stays zero */
}

/// Packs p into out (CS_MAV_MAX_PACKET_LEN bytes); returns the byte count.
static inline size_t fuzz_pack(const fuzz_packet_t *p, uint8_t *out) {
    cs_mav_tx_t tx;
    const cs_mav_tx_cfg_t cfg = {p->sysid, p->compid, p->link_id, 0u, p->sign ? fuzz_key() : NULL};
    FUZZ_CHECK(cs_mav_tx_init(&tx, &cfg) == CS_OK);
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(cs_vectors[p->vector_index].msgid);
    FUZZ_CHECK(entry != NULL);
    const int n = cs_mav_tx_pack(&tx, entry->msgid, p->payload, entry->max_msg_len, p->timestamp_10us, out,
                                 CS_MAV_MAX_PACKET_LEN);
    FUZZ_CHECK(n > 0 && (size_t)n <= CS_MAV_MAX_PACKET_LEN);
    return (size_t)n;
}

#endif
