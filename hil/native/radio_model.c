/// clusterspace HIL native core: the radio-modem channel (see radio_model.h; the model is hil/links/radio.py's).
#include "radio_model.h"

#include <math.h>
#include <string.h>

#include "layout.h"
#include "rng.h"

#define TIME_EPS_S 1e-9  /* hil/links/radio.py TIME_EPS_S */

typedef struct {
    double t_queued_s;
    uint32_t offset;  /* in the endpoint's transmit ring */
    uint32_t length;
} packet_t;

typedef struct {
    double deliver_s;
    uint32_t length;
} chunk_t;

typedef struct {
    uint8_t *tx;          /* transmit ring, tx_cap bytes */
    uint32_t tx_start;    /* first queued byte */
    uint32_t tx_used;     /* = queued_bytes */
    packet_t *packets;    /* packet ring, packet_cap entries */
    uint32_t packet_start;
    uint32_t packet_count;
    uint8_t *inbox;       /* receive ring, inbox_cap bytes: delivered bytes, then in-flight ones */
    uint32_t inbox_start;
    uint32_t inbox_delivered;
    uint32_t inbox_flying;
    chunk_t *chunks;      /* in-flight chunk ring, chunk_cap entries */
    uint32_t chunk_start;
    uint32_t chunk_count;
} endpoint_t;

struct hil_radio {
    hil_radio_config_t cfg;
    double byte_time_s;
    double loss_prob;
    uint32_t tx_cap;
    uint32_t packet_cap;
    uint32_t inbox_cap;
    uint32_t chunk_cap;
    endpoint_t ep[HIL_RADIO_MAX_ENDPOINTS];
    bool current_active;
    int current_sender;
    double current_start_s;
    double current_end_s;
    uint32_t current_length;
    uint8_t *current;     /* the packet on the air, max_packet_bytes */
    uint8_t *scratch;     /* one receiver's copy under damage, max_packet_bytes */
    uint8_t *flip;        /* per byte: flipped bit + 1, or 0 */
    double free_at_s;
    int last_sender;
    double now_s;
    double busy_done_s;
    uint32_t queued_packets;
    bool pushed;
    hil_pcg64_t rng;
    double counters[HIL_RADIO_COUNTER_FIELDS];
};

enum { C_OFFERED, C_OVERFLOW, C_PACKETS_SENT, C_BYTES_SENT, C_PACKETS_LOST, C_BYTES_LOST, C_CORRUPTED, C_DELIVERED,
       C_BUSY_S, C_INBOX_OVERFLOW };

static bool valid_prob(double p) {
    return p >= 0.0 && p <= 1.0;
}

static bool valid_config(const hil_radio_config_t *c) {
    return c != NULL && c->endpoints >= 2 && c->endpoints <= HIL_RADIO_MAX_ENDPOINTS && c->baud > 0 &&
           c->bits_per_byte > 0 && c->latency_s >= 0.0 && isfinite(c->latency_s) && c->turnaround_s >= 0.0 &&
           isfinite(c->turnaround_s) && valid_prob(c->packet_loss_prob) && valid_prob(c->byte_loss_prob) &&
           valid_prob(c->byte_corrupt_prob) && c->tx_buffer_bytes >= 1 && c->tx_buffer_bytes <= (1 << 24) &&
           c->max_packet_bytes >= 1 && c->max_packet_bytes <= HIL_RADIO_MAX_PACKET_BYTES &&
           c->inbox_bytes >= c->max_packet_bytes && c->inbox_bytes <= (1 << 24) && (c->star == 0 || c->star == 1);
}

/* One layout for sizeof and init: the struct, then per endpoint its rings, then the packet buffers. */
static size_t layout(const hil_radio_config_t *c, uint8_t *base, hil_radio_t **out) {
    hil_layout_t l;
    hil_layout_begin(&l, base);
    hil_radio_t *r = hil_layout_take(&l, sizeof(hil_radio_t));
    const uint32_t tx_cap = (uint32_t)c->tx_buffer_bytes;
    const uint32_t packet_cap = tx_cap / 8u + 64u;
    const uint32_t inbox_cap = (uint32_t)c->inbox_bytes;
    const uint32_t chunk_cap = inbox_cap / 8u + 64u;
    for (int i = 0; i < c->endpoints; i++) {
        uint8_t *tx = hil_layout_take(&l, tx_cap);
        packet_t *packets = hil_layout_take(&l, packet_cap * sizeof(packet_t));
        uint8_t *inbox = hil_layout_take(&l, inbox_cap);
        chunk_t *chunks = hil_layout_take(&l, chunk_cap * sizeof(chunk_t));
        if (r != NULL) {
            r->ep[i].tx = tx;
            r->ep[i].packets = packets;
            r->ep[i].inbox = inbox;
            r->ep[i].chunks = chunks;
        }
    }
    uint8_t *current = hil_layout_take(&l, (size_t)c->max_packet_bytes);
    uint8_t *scratch = hil_layout_take(&l, (size_t)c->max_packet_bytes);
    uint8_t *flip = hil_layout_take(&l, (size_t)c->max_packet_bytes);
    if (r != NULL) {
        r->tx_cap = tx_cap;
        r->packet_cap = packet_cap;
        r->inbox_cap = inbox_cap;
        r->chunk_cap = chunk_cap;
        r->current = current;
        r->scratch = scratch;
        r->flip = flip;
    }
    *out = r;
    return hil_layout_size(&l);
}

size_t hil_radio_sizeof(const hil_radio_config_t *cfg) {
    if (!valid_config(cfg)) {
        return 0u;
    }
    hil_radio_t *unused = NULL;
    return layout(cfg, NULL, &unused);
}

int hil_radio_init(void *mem, size_t size, const hil_radio_config_t *cfg) {
    if (mem == NULL || !valid_config(cfg)) {
        return CS_ERR_ARGUMENT;
    }
    if (size < hil_radio_sizeof(cfg)) {
        return CS_ERR_CAPACITY;
    }
    hil_radio_t *r = NULL;
    memset(mem, 0, hil_radio_sizeof(cfg));
    (void)layout(cfg, mem, &r); /* the size was checked above */
    r->cfg = *cfg;
    r->byte_time_s = (double)cfg->bits_per_byte / (double)cfg->baud;
    r->loss_prob = cfg->packet_loss_prob;
    r->last_sender = cfg->endpoints - 1;
    hil_pcg64_set(&r->rng, cfg->rng_words);
    return CS_OK;
}

static hil_radio_t *radio_of(void *mem) {
    return mem == NULL ? NULL : hil_layout_first(mem);
}

static const hil_radio_t *radio_of_const(const void *mem) {
    return mem == NULL ? NULL : hil_layout_first_const(mem);
}

/* Ring copies: count bytes at position pos of a ring of cap bytes. */
static void ring_write(uint8_t *ring, uint32_t cap, uint32_t pos, const uint8_t *src, uint32_t count) {
    const uint32_t first = count < cap - pos ? count : cap - pos;
    memcpy(ring + pos, src, first);
    memcpy(ring, src + first, count - first);
}

static void ring_read(const uint8_t *ring, uint32_t cap, uint32_t pos, uint8_t *dst, uint32_t count) {
    const uint32_t first = count < cap - pos ? count : cap - pos;
    memcpy(dst, ring + pos, first);
    memcpy(dst + first, ring, count - first);
}

/* One receiver's copy after byte corruption and loss (hil/links/radio.py _damage): all flips drawn, then all bits,
   then all losses. Returns the length of r->scratch. */
static uint32_t damage(hil_radio_t *r, const uint8_t *raw, uint32_t length) {
    const hil_radio_config_t *c = &r->cfg;
    memcpy(r->scratch, raw, length);
    memset(r->flip, 0, length);
    if (c->byte_corrupt_prob > 0.0) {
        for (uint32_t i = 0; i < length; i++) {
            r->flip[i] = hil_pcg64_next_double(&r->rng) < c->byte_corrupt_prob ? 1u : 0u;
        }
        for (uint32_t i = 0; i < length; i++) {
            const unsigned bit = (unsigned)(hil_pcg64_next_double(&r->rng) * 8.0);
            if (r->flip[i] != 0u) {
                r->scratch[i] = (uint8_t)(r->scratch[i] ^ (1u << bit));
            }
        }
    }
    uint32_t kept = length;
    if (c->byte_loss_prob > 0.0) {
        kept = 0u;
        for (uint32_t i = 0; i < length; i++) {
            if (hil_pcg64_next_double(&r->rng) >= c->byte_loss_prob) {
                r->scratch[kept] = r->scratch[i];
                r->flip[kept] = r->flip[i];
                kept++;
            }
        }
        r->counters[C_BYTES_LOST] += (double)(length - kept);
    }
    for (uint32_t i = 0; i < kept; i++) {
        r->counters[C_CORRUPTED] += r->flip[i] != 0u ? 1.0 : 0.0;
    }
    return kept;
}

/* A packet on its way to receiver, delivered at deliver_s (dropped and counted when the inbox is full). */
static void send_to(hil_radio_t *r, int receiver, const uint8_t *data, uint32_t length, double deliver_s) {
    endpoint_t *e = &r->ep[receiver];
    if (length > r->inbox_cap - e->inbox_delivered - e->inbox_flying || e->chunk_count >= r->chunk_cap) {
        r->counters[C_INBOX_OVERFLOW] += 1.0;
        return;
    }
    const uint32_t pos = (e->inbox_start + e->inbox_delivered + e->inbox_flying) % r->inbox_cap;
    ring_write(e->inbox, r->inbox_cap, pos, data, length);
    e->inbox_flying += length;
    chunk_t *ch = &e->chunks[(e->chunk_start + e->chunk_count) % r->chunk_cap];
    ch->deliver_s = deliver_s;
    ch->length = length;
    e->chunk_count++;
}

static void finish(hil_radio_t *r) {
    const hil_radio_config_t *c = &r->cfg;
    const uint32_t length = r->current_length;
    r->counters[C_PACKETS_SENT] += 1.0;
    r->counters[C_BYTES_SENT] += (double)length;
    r->busy_done_s += r->current_end_s - r->current_start_s;
    r->counters[C_BUSY_S] = r->busy_done_s;
    r->free_at_s = r->current_end_s + c->turnaround_s;
    const bool damages = c->byte_corrupt_prob > 0.0 || c->byte_loss_prob > 0.0;
    const int sender = r->current_sender;
    for (int receiver = 0; receiver < c->endpoints; receiver++) {
        const bool hears = c->star == 1 && sender != 0 ? receiver == 0 : receiver != sender;
        if (!hears) {
            continue;
        }
        if (r->loss_prob > 0.0 && hil_pcg64_next_double(&r->rng) < r->loss_prob) {
            r->counters[C_PACKETS_LOST] += 1.0;
            r->counters[C_BYTES_LOST] += (double)length;
            continue;
        }
        if (damages) {
            const uint32_t kept = damage(r, r->current, length);
            send_to(r, receiver, r->scratch, kept, r->current_end_s + c->latency_s);
        } else {
            send_to(r, receiver, r->current, length, r->current_end_s + c->latency_s);
        }
    }
}

/* The next transmission, if one can start by t_s (hil/links/radio.py _start_next). */
static bool start_next(hil_radio_t *r, double t_s) {
    const int n = r->cfg.endpoints;
    bool any = false;
    double earliest = 0.0;
    for (int i = 0; i < n; i++) {
        const endpoint_t *e = &r->ep[i];
        if (e->packet_count > 0u) {
            const double tq = e->packets[e->packet_start].t_queued_s;
            earliest = !any || tq < earliest ? tq : earliest;
            any = true;
        }
    }
    if (!any) {
        return false;
    }
    const double start = r->free_at_s > earliest ? r->free_at_s : earliest;
    if (start > t_s + TIME_EPS_S) {
        return false;
    }
    int index = -1;
    int best = n;
    for (int i = 0; i < n; i++) {
        const endpoint_t *e = &r->ep[i];
        if (e->packet_count > 0u && e->packets[e->packet_start].t_queued_s <= start + TIME_EPS_S) {
            const int rank = ((i - r->last_sender - 1) % n + n) % n;  /* round robin after the last sender */
            if (rank < best) {
                best = rank;
                index = i;
            }
        }
    }
    if (index < 0) {
        return false; /* cannot happen: the earliest packet is queued by start */
    }
    endpoint_t *e = &r->ep[index];
    const packet_t p = e->packets[e->packet_start];
    e->packet_start = (e->packet_start + 1u) % r->packet_cap;
    e->packet_count--;
    ring_read(e->tx, r->tx_cap, p.offset, r->current, p.length);
    e->tx_start = (p.offset + p.length) % r->tx_cap;
    e->tx_used -= p.length;
    r->queued_packets--;
    r->last_sender = index;
    r->current_active = true;
    r->current_sender = index;
    r->current_length = p.length;
    r->current_start_s = start;
    r->current_end_s = start + (double)p.length * r->byte_time_s;
    return true;
}

static int advance(hil_radio_t *r, double t_s) {
    if (!isfinite(t_s) || t_s < r->now_s - TIME_EPS_S) {
        return CS_ERR_ARGUMENT;
    }
    if (t_s <= r->now_s && !r->pushed) {
        return CS_OK; /* nothing queued and no time passed since the last call: nothing can change */
    }
    r->now_s = r->now_s > t_s ? r->now_s : t_s;
    r->pushed = false;
    const bool busy = r->current_active && r->current_end_s > t_s + TIME_EPS_S;
    const bool idle = !r->current_active && r->queued_packets == 0u;
    const uint32_t passes = busy || idle ? 0u : 2u * r->queued_packets + 2u;
    for (uint32_t pass = 0; pass < passes; pass++) {
        if (r->current_active) {
            if (r->current_end_s > t_s + TIME_EPS_S) {
                break;
            }
            finish(r);
            r->current_active = false;
        }
        if (!start_next(r, t_s)) {
            break;
        }
    }
    for (int i = 0; i < r->cfg.endpoints; i++) {
        endpoint_t *e = &r->ep[i];
        while (e->chunk_count > 0u && e->chunks[e->chunk_start].deliver_s <= t_s + TIME_EPS_S) { /* bounded: count */
            const uint32_t length = e->chunks[e->chunk_start].length;
            e->chunk_start = (e->chunk_start + 1u) % r->chunk_cap;
            e->chunk_count--;
            e->inbox_flying -= length;
            e->inbox_delivered += length;
            r->counters[C_DELIVERED] += (double)length;
        }
    }
    return CS_OK;
}

int hil_radio_advance(void *mem, double t_s) {
    hil_radio_t *r = radio_of(mem);
    return r == NULL ? CS_ERR_ARGUMENT : advance(r, t_s);
}

int hil_radio_push(void *mem, int sender, const uint8_t *data, size_t length, double t_s) {
    hil_radio_t *r = radio_of(mem);
    if (r == NULL || sender < 0 || sender >= r->cfg.endpoints || (data == NULL && length > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    const int status = advance(r, t_s);
    if (status != CS_OK) {
        return status;
    }
    endpoint_t *e = &r->ep[sender];
    const int64_t room_signed = (int64_t)r->tx_cap - (int64_t)e->tx_used;
    const uint32_t room = room_signed > 0 ? (uint32_t)room_signed : 0u;
    const uint32_t accepted = length < room ? (uint32_t)length : room;
    const uint32_t step = (uint32_t)r->cfg.max_packet_bytes;
    const uint32_t new_packets = (accepted + step - 1u) / step;
    if (new_packets > r->packet_cap - e->packet_count) {
        return CS_ERR_CAPACITY;
    }
    r->counters[C_OFFERED] += (double)length;
    r->counters[C_OVERFLOW] += (double)(length - accepted);
    for (uint32_t off = 0; off < accepted; off += step) {
        const uint32_t count = accepted - off < step ? accepted - off : step;
        const uint32_t pos = (e->tx_start + e->tx_used) % r->tx_cap;
        ring_write(e->tx, r->tx_cap, pos, data + off, count);
        e->tx_used += count;
        packet_t *p = &e->packets[(e->packet_start + e->packet_count) % r->packet_cap];
        p->t_queued_s = t_s;
        p->offset = pos;
        p->length = count;
        e->packet_count++;
        r->queued_packets++;
    }
    r->pushed = true;
    (void)advance(r, t_s); /* t_s was checked by the first advance */
    return (int)accepted;
}

int hil_radio_receive(void *mem, int receiver, double t_s, uint8_t *out, size_t capacity) {
    hil_radio_t *r = radio_of(mem);
    if (r == NULL || receiver < 0 || receiver >= r->cfg.endpoints || (out == NULL && capacity > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    const int status = advance(r, t_s);
    if (status != CS_OK) {
        return status;
    }
    endpoint_t *e = &r->ep[receiver];
    const uint32_t count = e->inbox_delivered < capacity ? e->inbox_delivered : (uint32_t)capacity;
    ring_read(e->inbox, r->inbox_cap, e->inbox_start, out, count);
    e->inbox_start = (e->inbox_start + count) % r->inbox_cap;
    e->inbox_delivered -= count;
    return (int)count;
}

int hil_radio_set_packet_loss(void *mem, double prob) {
    hil_radio_t *r = radio_of(mem);
    if (r == NULL || !(prob <= 1.0)) {
        return CS_ERR_ARGUMENT;
    }
    r->loss_prob = prob < 0.0 ? r->cfg.packet_loss_prob : prob;
    return CS_OK;
}

int hil_radio_counters(const void *mem, double *out) {
    const hil_radio_t *r = radio_of_const(mem);
    if (r == NULL || out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    memcpy(out, r->counters, sizeof r->counters);
    return CS_OK;
}

double hil_radio_utilization(const void *mem, double t_s) {
    const hil_radio_t *r = radio_of_const(mem);
    if (r == NULL) {
        return -1.0;
    }
    const double t = isnan(t_s) ? r->now_s : t_s;
    if (t <= 0.0) {
        return 0.0;
    }
    double busy = r->busy_done_s;
    if (r->current_active) {
        const double until = t < r->current_end_s ? t : r->current_end_s;
        const double part = until - r->current_start_s;
        busy += part > 0.0 ? part : 0.0;
    }
    const double u = busy / t;
    return u < 1.0 ? u : 1.0;
}

int hil_radio_queued_bytes(const void *mem, int sender) {
    const hil_radio_t *r = radio_of_const(mem);
    if (r == NULL || sender < 0 || sender >= r->cfg.endpoints) {
        return CS_ERR_ARGUMENT;
    }
    return (int)r->ep[sender].tx_used;
}
