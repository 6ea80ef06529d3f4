/// clusterspace firmware: MAVLink byte stream over CAN FD (see canfd_stream.h).
#include "canfd_stream.h"

#include <string.h>

#define ID_PRIO_SHIFT 26u
#define ID_PROTO_SHIFT 24u
#define ID_START_BIT (1u << 23)
#define ID_COUNT_SHIFT 16u
#define ID_NODE_SHIFT 8u

uint32_t cs_canfd_make_id(uint8_t priority, bool start, uint8_t count, uint8_t node_id, uint8_t seq) {
    return CS_CAN_EFF_FLAG | ((uint32_t)(priority & 0x7u) << ID_PRIO_SHIFT) |
           (CS_CANFD_PROTOCOL_MAVLINK << ID_PROTO_SHIFT) | (start ? ID_START_BIT : 0u) |
           ((uint32_t)(count & 0x7Fu) << ID_COUNT_SHIFT) | ((uint32_t)node_id << ID_NODE_SHIFT) | (uint32_t)seq;
}

uint8_t cs_canfd_dlc_len(size_t count) {
    static const uint8_t lengths[] = {12u, 16u, 20u, 24u, 32u, 48u, 64u};
    uint8_t len = 64u;
    if (count <= 8u) {
        len = (uint8_t)count;
    } else {
        for (size_t i = sizeof(lengths); i > 0u; i--) {
            if (lengths[i - 1u] >= count) {
                len = lengths[i - 1u];
            }
        }
    }
    return len;
}

int cs_canfd_frame_from_linux(const uint8_t *raw, size_t length, cs_canfd_frame_t *frame) {
    if (raw == NULL || frame == NULL) {
        return CS_ERR_ARGUMENT;
    }
    memset(frame, 0, sizeof(*frame));
    if (length < 4u) {
        return CS_ERR_PROTOCOL;
    }
    frame->can_id = (uint32_t)raw[0] | (uint32_t)raw[1] << 8 | (uint32_t)raw[2] << 16 | (uint32_t)raw[3] << 24;
    if (length == CS_CANFD_LINUX_BYTES) {
        frame->len = raw[4] > CS_CANFD_MAX_DATA ? (uint8_t)CS_CANFD_MAX_DATA : raw[4];
        frame->flags = raw[5];
        memcpy(frame->data, raw + 8, CS_CANFD_MAX_DATA);
        return 1;
    }
    if (length == CS_CAN_LINUX_BYTES) {
        frame->len = raw[4] > 8u ? 8u : raw[4];
        memcpy(frame->data, raw + 8, 8u);
        return 1;
    }
    return CS_ERR_PROTOCOL;
}

void cs_canfd_frame_to_linux(const cs_canfd_frame_t *frame, uint8_t *raw) {
    if (frame == NULL || raw == NULL) {
        return;
    }
    memset(raw, 0, CS_CANFD_LINUX_BYTES);
    for (size_t i = 0; i < 4u; i++) {
        raw[i] = (uint8_t)(frame->can_id >> (8u * i));
    }
    raw[4] = frame->len;
    raw[5] = frame->flags;
    memcpy(raw + 8, frame->data, CS_CANFD_MAX_DATA);
}

int cs_canfd_tx_init(cs_canfd_tx_t *tx, uint8_t node_id) {
    if (tx == NULL) {
        return CS_ERR_ARGUMENT;
    }
    tx->node_id = node_id;
    tx->next_seq = 0u;
    return CS_OK;
}

int cs_canfd_tx_segment(cs_canfd_tx_t *tx, uint8_t priority, const uint8_t *bytes, size_t length,
                        cs_canfd_frame_t *frames, size_t capacity) {
    if (tx == NULL || (bytes == NULL && length > 0u) || (frames == NULL && capacity > 0u) ||
        priority > CS_CANFD_MAX_PRIORITY) {
        return CS_ERR_ARGUMENT;
    }
    const size_t needed = (length + CS_CANFD_MAX_DATA - 1u) / CS_CANFD_MAX_DATA;
    if (needed > capacity) {
        return CS_ERR_CAPACITY;
    }
    for (size_t i = 0; i < needed; i++) {
        const size_t offset = i * CS_CANFD_MAX_DATA;
        const size_t count = (length - offset) < CS_CANFD_MAX_DATA ? (length - offset) : CS_CANFD_MAX_DATA;
        cs_canfd_frame_t *frame = &frames[i];
        memset(frame, 0, sizeof(*frame));
        frame->can_id = cs_canfd_make_id(priority, i == 0u, (uint8_t)count, tx->node_id, tx->next_seq);
        frame->len = cs_canfd_dlc_len(count);
        frame->flags = (uint8_t)(CS_CANFD_FDF | CS_CANFD_BRS);
        memcpy(frame->data, &bytes[offset], count);
        tx->next_seq = (uint8_t)(tx->next_seq + 1u);
    }
    return (int)needed;
}

int cs_canfd_rx_init(cs_canfd_rx_t *rx) {
    if (rx == NULL) {
        return CS_ERR_ARGUMENT;
    }
    memset(rx, 0, sizeof(*rx));
    rx->capacity = CS_CANFD_MAX_SOURCES;
    return CS_OK;
}

int cs_canfd_rx_limit(cs_canfd_rx_t *rx, size_t capacity) {
    if (rx == NULL || capacity == 0u || capacity > CS_CANFD_MAX_SOURCES) {
        return CS_ERR_ARGUMENT;
    }
    for (size_t i = capacity; i < CS_CANFD_MAX_SOURCES; i++) {
        rx->sources[i].in_use = false;
    }
    rx->capacity = capacity;
    return CS_OK;
}

int cs_canfd_rx_trust(cs_canfd_rx_t *rx, size_t source_index) {
    if (rx == NULL || source_index >= rx->capacity || !rx->sources[source_index].in_use) {
        return CS_ERR_ARGUMENT;
    }
    rx->sources[source_index].trusted = true;
    return CS_OK;
}

/// Returns the index of node_id's entry, creating it when absent (for a start frame, in a free entry or in place of
/// the least recently heard untrusted source); rx->capacity when there is none to be had.
static size_t source_slot(cs_canfd_rx_t *rx, uint8_t node_id, bool start) {
    size_t found = rx->capacity;
    size_t free_slot = rx->capacity;
    size_t oldest_untrusted = rx->capacity;
    for (size_t i = 0; i < rx->capacity; i++) {
        const cs_canfd_source_t *s = &rx->sources[i];
        if (s->in_use && s->node_id == node_id) {
            found = i;
        } else if (!s->in_use) {
            free_slot = free_slot < rx->capacity ? free_slot : i;
        } else if (!s->trusted && (oldest_untrusted == rx->capacity ||
                                   (uint32_t)(rx->counters.frames - s->last_frame) >
                                       (uint32_t)(rx->counters.frames - rx->sources[oldest_untrusted].last_frame))) {
            oldest_untrusted = i;
        }
    }
    if (found == rx->capacity && start) {
        if (free_slot == rx->capacity && oldest_untrusted < rx->capacity) {
            free_slot = oldest_untrusted;
            rx->counters.evicted++;
        }
        if (free_slot < rx->capacity) {
            found = free_slot;
            rx->sources[found].in_use = true;
            rx->sources[found].synced = false;
            rx->sources[found].trusted = false;
            rx->sources[found].node_id = node_id;
        }
    }
    return found;
}

int cs_canfd_rx_accept(cs_canfd_rx_t *rx, const cs_canfd_frame_t *frame, cs_canfd_chunk_t *chunk) {
    if (rx == NULL || frame == NULL || chunk == NULL) {
        return CS_ERR_ARGUMENT;
    }
    const uint32_t id = frame->can_id;
    if ((id & CS_CAN_EFF_FLAG) == 0u || ((id >> ID_PROTO_SHIFT) & 0x3u) != CS_CANFD_PROTOCOL_MAVLINK) {
        rx->counters.foreign++;
        return 0;
    }
    rx->counters.frames++;
    const size_t count = (id >> ID_COUNT_SHIFT) & 0x7Fu;
    if (count == 0u || count > frame->len || count > CS_CANFD_MAX_DATA) {
        rx->counters.malformed++;
        return 0;
    }
    const uint8_t node_id = (uint8_t)((id >> ID_NODE_SHIFT) & 0xFFu);
    const uint8_t seq = (uint8_t)(id & 0xFFu);
    const bool start = (id & ID_START_BIT) != 0u;
    const size_t slot = source_slot(rx, node_id, start);
    if (slot == rx->capacity) {
        if (start) {
            rx->counters.sources_full++;
        } else {
            rx->counters.unsynced++; /* a new source's first frame must be a start frame */
        }
        return 0;
    }
    cs_canfd_source_t *src = &rx->sources[slot];
    src->last_frame = rx->counters.frames;
    if (src->synced && seq != src->next_seq) {
        rx->counters.lost += (uint8_t)(seq - src->next_seq);
        src->synced = false;
    }
    src->next_seq = (uint8_t)(seq + 1u);
    bool restart = false;
    if (!src->synced) {
        if (!start) {
            rx->counters.unsynced++;
            return 0;
        }
        src->synced = true;
        restart = true;
    }
    chunk->source_index = slot;
    chunk->node_id = node_id;
    chunk->restart = restart;
    chunk->data = frame->data;
    chunk->length = count;
    return 1;
}
