/// clusterspace HIL native core: the CAN FD bus model (see canbus_model.h; the model is hil/links/canbus/model.py's).
#include "canbus_model.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "layout.h"

#define TIME_EPS_S 1e-9  /* hil/links/canbus/model.py TIME_EPS_S */
#define CAN_EFF_FLAG 0x80000000u
#define CAN_RTR_FLAG 0x40000000u
#define CAN_ERR_FLAG 0x20000000u
#define CAN_SFF_MASK 0x000007FFu
#define CAN_EFF_MASK 0x1FFFFFFFu
#define CANFD_FLAGS_MASK 0x07u
#define CANFD_BRS 0x01u
#define CANFD_BYTES 72u
#define CAN_BYTES 16u
#define LOG_BUFFER_BYTES 65536u
#define LOG_LINE_MAX 200u  /* "(time) vcan0 ID##F" and 64 bytes in hex */
#define LOG_FLUSH_AT (LOG_BUFFER_BYTES - LOG_LINE_MAX)
#define MAX_WRITE_PASSES 10000

typedef struct {
    double t_queued_s;
    uint32_t key;      /* arbitration: base id, IDE, extension, RTR (lower wins) */
    uint32_t ident;    /* id without flags */
    uint8_t raw[CANFD_BYTES];
    uint8_t raw_length;
    uint8_t data_length;
    uint8_t flags;
    uint8_t len8_dlc;
    bool extended;
    bool fd;
    bool remote;
} queued_t;

typedef struct {
    uint8_t raw[CANFD_BYTES];
    uint8_t length;
} datagram_t;

typedef struct {
    queued_t *queue;
    uint32_t queue_start;
    uint32_t queue_count;
    datagram_t *inbox;
    uint32_t inbox_start;
    uint32_t inbox_count;
} node_t;

typedef struct {
    hil_canbus_config_t cfg;
    node_t node[HIL_CANBUS_MAX_NODES];
    uint32_t queued;
    double free_at_s;
    double now_s;
    double counters[HIL_CANBUS_COUNTER_FIELDS];
    double sent_by_node[HIL_CANBUS_MAX_NODES];
    size_t log_length;
    bool log_failed;
    char log[LOG_BUFFER_BYTES];
} canbus_t;

enum { C_FRAMES_SENT, C_DELIVERIES, C_MALFORMED, C_BUSY_S, C_INBOX_OVERFLOW };

static bool valid_config(const hil_canbus_config_t *c) {
    if (c == NULL || c->nodes < 2 || c->nodes > HIL_CANBUS_MAX_NODES || c->bitrate <= 0 || c->data_bitrate <= 0 ||
        c->queue_frames < 1 || c->queue_frames > (1 << 20) || c->inbox_frames < 1 || c->inbox_frames > (1 << 20)) {
        return false;
    }
    bool seen[HIL_CANBUS_MAX_NODES] = {false};
    for (int i = 0; i < c->nodes; i++) {
        const int rank = c->name_rank[i];
        if (rank < 0 || rank >= c->nodes || seen[rank]) {
            return false;
        }
        seen[rank] = true;
    }
    return true;
}

static size_t layout(const hil_canbus_config_t *c, uint8_t *base, canbus_t **out) {
    hil_layout_t l;
    hil_layout_begin(&l, base);
    canbus_t *b = hil_layout_take(&l, sizeof(canbus_t));
    for (int i = 0; i < c->nodes; i++) {
        queued_t *queue = hil_layout_take(&l, (size_t)c->queue_frames * sizeof(queued_t));
        datagram_t *inbox = hil_layout_take(&l, (size_t)c->inbox_frames * sizeof(datagram_t));
        if (b != NULL) {
            b->node[i].queue = queue;
            b->node[i].inbox = inbox;
        }
    }
    *out = b;
    return hil_layout_size(&l);
}

size_t hil_canbus_sizeof(const hil_canbus_config_t *cfg) {
    canbus_t *unused = NULL;
    return valid_config(cfg) ? layout(cfg, NULL, &unused) : 0u;
}

int hil_canbus_init(void *mem, size_t size, const hil_canbus_config_t *cfg) {
    if (mem == NULL || !valid_config(cfg)) {
        return CS_ERR_ARGUMENT;
    }
    const size_t need = hil_canbus_sizeof(cfg);
    if (size < need) {
        return CS_ERR_CAPACITY;
    }
    memset(mem, 0, need);
    canbus_t *b = NULL;
    (void)layout(cfg, mem, &b); /* the size was checked above */
    b->cfg = *cfg;
    return CS_OK;
}

static canbus_t *bus_of(void *mem) {
    return mem == NULL ? NULL : hil_layout_first(mem);
}

/* hil/links/canbus/frames.py decode: true for a frame the bus carries. */
static bool decode(const uint8_t *raw, size_t length, queued_t *f) {
    if (length != CANFD_BYTES && length != CAN_BYTES) {
        return false;
    }
    const uint32_t can_id = (uint32_t)raw[0] | (uint32_t)raw[1] << 8 | (uint32_t)raw[2] << 16 |
                            (uint32_t)raw[3] << 24;
    const uint8_t len = raw[4];
    f->fd = length == CANFD_BYTES;
    f->flags = f->fd ? raw[5] : 0u;
    f->len8_dlc = f->fd ? 0u : raw[7];
    if ((can_id & CAN_ERR_FLAG) != 0u) {
        return false;
    }
    f->extended = (can_id & CAN_EFF_FLAG) != 0u;
    f->remote = (can_id & CAN_RTR_FLAG) != 0u;
    f->ident = can_id & CAN_EFF_MASK;
    if (!f->extended && f->ident > CAN_SFF_MASK) {
        return false;
    }
    if (f->fd) {
        static const uint8_t valid[] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
        bool ok = false;
        for (size_t i = 0; i < sizeof valid; i++) {
            ok = ok || valid[i] == len;
        }
        if (!ok || (f->flags & ~CANFD_FLAGS_MASK) != 0u || f->remote) {
            return false;
        }
    } else if (len > 8u) {
        return false;
    }
    f->data_length = f->remote ? 0u : len;
    memcpy(f->raw, raw, length);
    f->raw_length = (uint8_t)length;
    const uint32_t rtr = f->remote ? 1u : 0u;
    f->key = f->extended ? ((f->ident >> 18) << 20) | (1u << 19) | ((f->ident & 0x3FFFFu) << 1) | rtr
                         : (f->ident << 20) | rtr;
    return true;
}

/* frames.py frame_time_s (bit stuffing not counted). */
static double frame_time_s(const canbus_t *b, const queued_t *f) {
    const double nominal = (double)b->cfg.bitrate;
    if (!f->fd) {
        const int bits = (f->extended ? 67 : 47) + 8 * (int)f->data_length;
        return (double)bits / nominal;
    }
    const int arbitration = f->extended ? 36 : 17;
    const int data_phase = 1 + 4 + 8 * (int)f->data_length + 4 + (f->data_length <= 16u ? 17 : 21) + 1;
    const double rate = (f->flags & CANFD_BRS) != 0u ? (double)b->cfg.data_bitrate : nominal;
    return (double)(arbitration + 12) / nominal + (double)data_phase / rate;
}

static int flush_log(canbus_t *b) {
    size_t done = 0u;
    for (int pass = 0; pass < MAX_WRITE_PASSES && done < b->log_length && b->cfg.log_fd >= 0; pass++) {
        const ssize_t n = write(b->cfg.log_fd, b->log + done, b->log_length - done);
        if (n > 0) {
            done += (size_t)n;
        } else if (n < 0 && errno != EINTR && errno != EAGAIN) {
            b->log_failed = true;
            break;
        }
    }
    b->log_length = 0u;
    return b->log_failed ? CS_ERR_IO : CS_OK;
}

/* frames.py candump_line, with the frame's end time. */
static void log_line(canbus_t *b, const queued_t *f, double end_s) {
    if (b->cfg.log_fd < 0) {
        return;
    }
    char *p = b->log + b->log_length;
    const size_t room = LOG_BUFFER_BYTES - b->log_length;
    int n = snprintf(p, room, f->extended ? "(%.6f) vcan0 %08X#" : "(%.6f) vcan0 %03X#", end_s, (unsigned)f->ident);
    static const char hex[] = "0123456789ABCDEF";
    const uint8_t *data = f->raw + 8;
    char body[2u * 64u + 8u];
    size_t k = 0u;
    if (f->fd) {
        body[k++] = '#';
        body[k++] = hex[f->flags & 0x0Fu];
    } else if (f->remote) {
        body[k++] = 'R';
        if (f->raw[4] != 0u) {
            k += (size_t)snprintf(body + k, sizeof body - k, "%X", (unsigned)f->raw[4]);
        }
    }
    if (!f->remote) {
        for (size_t i = 0; i < f->data_length; i++) {
            body[k++] = hex[data[i] >> 4];
            body[k++] = hex[data[i] & 0x0Fu];
        }
        if (!f->fd && f->data_length == 8u && f->len8_dlc > 8u) {
            k += (size_t)snprintf(body + k, sizeof body - k, "_%X", (unsigned)f->len8_dlc);
        }
    }
    body[k] = '\0';
    n += snprintf(p + n, room - (size_t)n, "%s\n", body);
    b->log_length += (size_t)n;
    if (b->log_length >= LOG_FLUSH_AT) {
        (void)flush_log(b); /* a failure is kept in log_failed and reported by advance */
    }
}

static void deliver(canbus_t *b, int sender, const queued_t *f, double end_s, double duration_s) {
    b->counters[C_FRAMES_SENT] += 1.0;
    b->counters[C_BUSY_S] += duration_s;
    for (int i = 0; i < b->cfg.nodes; i++) {
        if (i == sender) {
            continue;
        }
        node_t *n = &b->node[i];
        const uint32_t cap = (uint32_t)b->cfg.inbox_frames;
        if (n->inbox_count >= cap) {  /* a node that stopped reading: its oldest frame goes */
            n->inbox_start = (n->inbox_start + 1u) % cap;
            n->inbox_count--;
            b->counters[C_INBOX_OVERFLOW] += 1.0;
        }
        datagram_t *d = &n->inbox[(n->inbox_start + n->inbox_count) % cap];
        memcpy(d->raw, f->raw, f->raw_length);
        d->length = f->raw_length;
        n->inbox_count++;
        b->counters[C_DELIVERIES] += 1.0;
    }
    log_line(b, f, end_s);
}

static int advance(canbus_t *b, double t_s) {
    if (t_s < b->now_s - TIME_EPS_S) {
        return CS_ERR_ARGUMENT;
    }
    b->now_s = b->now_s > t_s ? b->now_s : t_s;
    const uint32_t passes = b->queued + 1u;
    const uint32_t qcap = (uint32_t)b->cfg.queue_frames;
    for (uint32_t pass = 0; pass < passes; pass++) {
        bool any = false;
        double earliest = 0.0;
        for (int i = 0; i < b->cfg.nodes; i++) {
            const node_t *n = &b->node[i];
            if (n->queue_count > 0u) {
                const double tq = n->queue[n->queue_start].t_queued_s;
                earliest = !any || tq < earliest ? tq : earliest;
                any = true;
            }
        }
        if (!any) {
            break;
        }
        const double start = b->free_at_s > earliest ? b->free_at_s : earliest;
        if (start > t_s + TIME_EPS_S) {
            break;
        }
        int sender = -1;
        for (int i = 0; i < b->cfg.nodes; i++) {  /* arbitration among the heads queued by start */
            const node_t *n = &b->node[i];
            if (n->queue_count == 0u || n->queue[n->queue_start].t_queued_s > start + TIME_EPS_S) {
                continue;
            }
            const uint32_t key = n->queue[n->queue_start].key;
            if (sender < 0) {
                sender = i;
                continue;
            }
            const uint32_t best = b->node[sender].queue[b->node[sender].queue_start].key;
            if (key < best || (key == best && b->cfg.name_rank[i] < b->cfg.name_rank[sender])) {
                sender = i;
            }
        }
        if (sender < 0) {
            break; /* cannot happen: the earliest head is queued by start */
        }
        node_t *n = &b->node[sender];
        const queued_t *f = &n->queue[n->queue_start];
        const double duration = frame_time_s(b, f);
        const double end = start + duration;
        if (end > t_s + TIME_EPS_S) {
            break;
        }
        n->queue_start = (n->queue_start + 1u) % qcap;
        n->queue_count--;
        b->queued--;
        b->free_at_s = end;
        deliver(b, sender, f, end, duration);
    }
    return b->log_failed ? CS_ERR_IO : CS_OK;
}

int hil_canbus_advance(void *mem, double t_s) {
    canbus_t *b = bus_of(mem);
    return b == NULL ? CS_ERR_ARGUMENT : advance(b, t_s);
}

int hil_canbus_push(void *mem, int sender, const uint8_t *raw, size_t length, double t_s) {
    canbus_t *b = bus_of(mem);
    if (b == NULL || sender < 0 || sender >= b->cfg.nodes || (raw == NULL && length > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    const int status = advance(b, t_s);
    if (status != CS_OK) {
        return status;
    }
    node_t *n = &b->node[sender];
    queued_t f;
    memset(&f, 0, sizeof f);
    if (!decode(raw, length, &f)) {
        b->counters[C_MALFORMED] += 1.0;
        return 0;
    }
    const uint32_t cap = (uint32_t)b->cfg.queue_frames;
    if (n->queue_count >= cap) {
        return CS_ERR_CAPACITY;
    }
    f.t_queued_s = t_s;
    n->queue[(n->queue_start + n->queue_count) % cap] = f;
    n->queue_count++;
    b->queued++;
    b->sent_by_node[sender] += 1.0;
    return 1;
}

int hil_canbus_receive(void *mem, int node, double t_s, uint8_t *out, uint8_t *lengths, size_t max_frames) {
    canbus_t *b = bus_of(mem);
    if (b == NULL || node < 0 || node >= b->cfg.nodes || ((out == NULL || lengths == NULL) && max_frames > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    const int status = advance(b, t_s);
    if (status == CS_ERR_ARGUMENT) {
        return status;
    }
    node_t *n = &b->node[node];
    const uint32_t cap = (uint32_t)b->cfg.inbox_frames;
    size_t count = 0u;
    for (; count < max_frames && n->inbox_count > 0u; count++) {
        const datagram_t *d = &n->inbox[n->inbox_start];
        memcpy(out + count * HIL_CANBUS_DATAGRAM_BYTES, d->raw, d->length);
        lengths[count] = d->length;
        n->inbox_start = (n->inbox_start + 1u) % cap;
        n->inbox_count--;
    }
    return (int)count;
}

int hil_canbus_counters(const void *mem, double *out, double *sent_by_node) {
    const canbus_t *b = mem == NULL ? NULL : hil_layout_first_const(mem);
    if (b == NULL || out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    memcpy(out, b->counters, sizeof b->counters);
    if (sent_by_node != NULL) {
        memcpy(sent_by_node, b->sent_by_node, (size_t)b->cfg.nodes * sizeof(double));
    }
    return CS_OK;
}

double hil_canbus_utilization(const void *mem) {
    const canbus_t *b = mem == NULL ? NULL : hil_layout_first_const(mem);
    if (b == NULL) {
        return -1.0;
    }
    if (!(b->now_s > 0.0)) {
        return 0.0;
    }
    const double u = b->counters[C_BUSY_S] / b->now_s;
    return u < 1.0 ? u : 1.0;
}

int hil_canbus_flush(void *mem) {
    canbus_t *b = bus_of(mem);
    return b == NULL ? CS_ERR_ARGUMENT : flush_log(b);
}
