/// clusterspace HIL native core: the HIL's end of the lockstep links (see lockstep.h).
#include "lockstep.h"

#include <errno.h>
#include <math.h>
#include <poll.h>
#include <sched.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "fd_io.h"
#include "mav_codec.h"
#include "spin_backoff.h"

#define HIL_SYSTEM_ID ((uint8_t)CS_SYSTEM_ID_POSITIONING)  /* the dialect's enum: clusterspace.xml */
#define HIL_COMPONENT_ID ((uint8_t)CS_COMPONENT_ID_POSITIONING)
#define RX_CHUNK 1024u
/* Bounds of the wait loops, beside their deadlines: every pass either makes progress, yields the CPU (the first
   WAIT_SPIN_US of a collect) or sleeps in poll(). */
#define MAX_WAIT_PASSES 100000
/* A collect yields the CPU instead of sleeping for this long: the answers usually come within tens of microseconds,
   and falling asleep in poll() and being woken costs about as much again (see `make bench`). */
#define WAIT_SPIN_US 200u

typedef struct {
    int fd;        /* read end; -1: detached */
    int write_fd;  /* write end: the same descriptor for a socket, another for a pair of FIFOs */
    cs_mav_tx_t tx;
    cs_mav_rx_t rx;
    cs_mav_parser_t parser;
    uint8_t pending[RX_CHUNK];  /* bytes read after a step's answer: the next step's */
    size_t pending_len;
    uint32_t other_messages;
} robot_link_t;

typedef struct {
    robot_link_t robots[HIL_MAX_ROBOTS];
    cs_spin_backoff_t backoff;  /* collects sleep at once while the CPU is found contended */
} hil_lockstep_t;

/* The HIL steps every robot one velocity broadcast can command (the table derives from the dialect). */
CS_STATIC_ASSERT(HIL_MAX_ROBOTS == (int)CS_MAX_COMMANDED_ROBOTS, "lockstep table != CS_MAX_COMMANDED_ROBOTS");

static robot_link_t *link_at(void *ls, int index) {
    if (ls == NULL || index < 0 || index >= (int)HIL_MAX_ROBOTS) {
        return NULL;
    }
    return &((hil_lockstep_t *)ls)->robots[index];
}

size_t hil_lockstep_sizeof(void) {
    return sizeof(hil_lockstep_t);
}

static void reset_link(robot_link_t *link, int fd, int write_fd) {
    memset(link, 0, sizeof(*link));
    link->fd = fd;
    link->write_fd = write_fd;
    const cs_mav_tx_cfg_t tx_cfg = {HIL_SYSTEM_ID, HIL_COMPONENT_ID, 0u, 0u, NULL};
    (void)cs_mav_tx_init(&link->tx, &tx_cfg); /* fixed, valid settings: cannot fail */
    const cs_mav_rx_cfg_t rx_cfg = {NULL, NULL, 0u, 0u, 0u, 0u};  /* the HIL link is unsigned and point to point */
    (void)cs_mav_rx_init(&link->rx, &rx_cfg); /* fixed, valid settings: cannot fail */
    cs_mav_parser_reset(&link->parser);
}

int hil_lockstep_init(void *ls) {
    if (ls == NULL) {
        return CS_ERR_ARGUMENT;
    }
    for (int i = 0; i < (int)HIL_MAX_ROBOTS; i++) {
        reset_link(link_at(ls, i), -1, -1);
    }
    (void)cs_spin_backoff_init(&((hil_lockstep_t *)ls)->backoff); /* fails only for NULL */
    return CS_OK;
}

int hil_lockstep_attach(void *ls, int index, int read_fd, int write_fd) {
    robot_link_t *link = link_at(ls, index);
    if (link == NULL || read_fd < 0 || write_fd < 0) {
        return CS_ERR_ARGUMENT;
    }
    reset_link(link, read_fd, write_fd);
    return CS_OK;
}

int hil_lockstep_detach(void *ls, int index) {
    robot_link_t *link = link_at(ls, index);
    if (link == NULL) {
        return CS_ERR_ARGUMENT;
    }
    reset_link(link, -1, -1);
    return CS_OK;
}

/* The wire's 32-bit wrap of a whole number carried as a double (|value| < 2^53). */
static uint32_t wrap_u32(double value) {
    return (uint32_t)(uint64_t)(int64_t)value;
}

int hil_lockstep_encode(void *ls, int index, const double *sample, uint8_t *out, size_t capacity) {
    robot_link_t *link = link_at(ls, index);
    if (link == NULL || sample == NULL || out == NULL || !(sample[0] >= 0.0)) {
        return CS_ERR_ARGUMENT;
    }
    mavlink_cs_hil_sensors_t m;
    memset(&m, 0, sizeof m);
    m.sim_time_us = (uint64_t)sample[0];
    m.encoder_left_counts = (int32_t)wrap_u32(sample[1]);
    m.encoder_right_counts = (int32_t)wrap_u32(sample[2]);
    m.gyro_z_radps = (float)sample[3];
    m.compass_heading_rad = (float)sample[4];
    m.uwb_x_m = (float)sample[5];
    m.uwb_y_m = (float)sample[6];
    m.uwb_valid = sample[7] != 0.0 ? 1u : 0u;
    m.radio_rx_bytes_total = wrap_u32(sample[8]);
    m.can_rx_frames_total = wrap_u32(sample[9]);
    const int n = cs_mav_tx_pack(&link->tx, MAVLINK_MSG_ID_CS_HIL_SENSORS, &m, sizeof m, 0u, out, capacity);
    if (n == CS_ERR_CAPACITY) {
        return CS_ERR_CAPACITY;
    }
    return n > 0 ? n : CS_ERR_ARGUMENT;
}

/* Parses bytes until one CS_HIL_ACTUATORS completes (stored in row, *used = bytes taken) or the bytes run out. */
static bool parse_until_answer(robot_link_t *link, const uint8_t *bytes, size_t length, size_t *used, double *row) {
    size_t i = 0u;
    bool found = false;
    mavlink_message_t msg;
    while (i < length && !found) {
        if (cs_mav_rx_byte(&link->rx, &link->parser, bytes[i], &msg) == 1) {
            if (msg.msgid == MAVLINK_MSG_ID_CS_HIL_ACTUATORS) {
                mavlink_cs_hil_actuators_t a;
                mavlink_msg_cs_hil_actuators_decode(&msg, &a);
                row[0] = (double)a.sim_time_us;
                row[1] = (double)a.left_duty;
                row[2] = (double)a.right_duty;
                row[3] = (double)a.status;
                row[4] = (double)a.radio_tx_bytes_total;
                row[5] = (double)a.can_tx_frames_total;
                found = true;
            } else {
                link->other_messages++;
            }
        }
        i++;
    }
    *used = i;
    return found;
}

int hil_lockstep_feed(void *ls, int index, const uint8_t *bytes, size_t length, double *out, size_t max_messages) {
    robot_link_t *link = link_at(ls, index);
    if (link == NULL || (bytes == NULL && length > 0u) || (out == NULL && max_messages > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    size_t off = 0u;
    size_t count = 0u;
    double row[HIL_ACTUATOR_FIELDS];
    while (off < length) {  /* each pass consumes at least one byte */
        size_t used = 0u;
        if (parse_until_answer(link, bytes + off, length - off, &used, row) && count < max_messages) {
            memcpy(out + count * HIL_ACTUATOR_FIELDS, row, sizeof row);
            count++;
        }
        off += used;
    }
    return (int)count;
}

int hil_lockstep_counters(const void *ls, int index, uint32_t *out) {
    const robot_link_t *link = link_at((void *)(uintptr_t)ls, index);
    if (link == NULL || out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    out[0] = link->rx.counters.crc_errors;
    out[1] = link->other_messages;
    out[2] = link->rx.counters.unknown_msgid + link->rx.counters.bad_flags + link->rx.counters.bad_length;
    return CS_OK;
}

int hil_lockstep_send(void *ls, const double *samples, int timeout_ms, int *failed) {
    if (ls == NULL || samples == NULL || failed == NULL || timeout_ms < 0) {
        return CS_ERR_ARGUMENT;
    }
    const uint64_t deadline_ms = hil_monotonic_ms() + (uint64_t)timeout_ms;
    for (int i = 0; i < (int)HIL_MAX_ROBOTS; i++) {
        robot_link_t *link = link_at(ls, i);
        if (link->fd < 0) {
            continue;
        }
        uint8_t frame[CS_MAV_MAX_PACKET_LEN];
        int n = hil_lockstep_encode(ls, i, samples + (size_t)i * HIL_SAMPLE_FIELDS, frame, sizeof frame);
        if (n > 0) {
            n = hil_write_all(link->write_fd, frame, (size_t)n, deadline_ms);
        }
        if (n < 0) {
            *failed = i;
            return n;
        }
    }
    return CS_OK;
}

/* Takes robot i's answer from its buffered bytes, then from what its socket holds now. Returns 1 (answer in row),
   0 (none yet) or a negative error. */
static int try_answer(robot_link_t *link, double *row) {
    size_t used = 0u;
    if (link->pending_len > 0u) {
        const bool found = parse_until_answer(link, link->pending, link->pending_len, &used, row);
        memmove(link->pending, link->pending + used, link->pending_len - used);
        link->pending_len -= used;
        if (found) {
            return 1;
        }
    }
    for (int pass = 0; pass < 64; pass++) {  /* 64 KiB per step at most: far more than one answer */
        const ssize_t n = read(link->fd, link->pending, sizeof link->pending);
        if (n == 0) {
            return CS_ERR_CLOSED;
        }
        if (n < 0) {
            return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR ? 0 : CS_ERR_IO;
        }
        const bool found = parse_until_answer(link, link->pending, (size_t)n, &used, row);
        link->pending_len = (size_t)n - used;
        memmove(link->pending, link->pending + used, link->pending_len);
        if (found) {
            return 1;
        }
    }
    return 0;
}

int hil_lockstep_collect(void *ls, uint64_t sim_time_us, int timeout_ms, double *out, int *failed) {
    if (ls == NULL || out == NULL || failed == NULL || timeout_ms < 0) {
        return CS_ERR_ARGUMENT;
    }
    bool waiting[HIL_MAX_ROBOTS];
    int missing = 0;
    for (int i = 0; i < (int)HIL_MAX_ROBOTS; i++) {
        waiting[i] = link_at(ls, i)->fd >= 0;
        missing += waiting[i] ? 1 : 0;
    }
    const uint64_t deadline_ms = hil_monotonic_ms() + (uint64_t)timeout_ms;
    hil_lockstep_t *state = ls;
    const bool may_spin = cs_spin_backoff_may_spin(&state->backoff);
    uint64_t spin_until_us = may_spin ? hil_monotonic_us() + WAIT_SPIN_US : 0u;
    bool contended = false;
    for (int pass = 0; pass < MAX_WAIT_PASSES && missing > 0; pass++) {
        struct pollfd fds[HIL_MAX_ROBOTS];
        int index_of[HIL_MAX_ROBOTS];
        nfds_t nfds = 0u;
        for (int i = 0; i < (int)HIL_MAX_ROBOTS; i++) {
            if (!waiting[i]) {
                continue;
            }
            robot_link_t *link = link_at(ls, i);
            double *row = out + (size_t)i * HIL_ACTUATOR_FIELDS;
            const int r = try_answer(link, row);
            if (r < 0 || (r == 1 && row[0] != (double)sim_time_us)) {
                *failed = i;
                return r < 0 ? r : CS_ERR_PROTOCOL;
            }
            if (r == 1) {
                waiting[i] = false;
                missing--;
            } else {
                fds[nfds].fd = link->fd;
                fds[nfds].events = POLLIN;
                fds[nfds].revents = 0;
                index_of[nfds] = i;
                nfds++;
            }
        }
        if (missing == 0) {
            break;
        }
        const uint64_t before_us = hil_monotonic_us();
        if (before_us < spin_until_us) {
            (void)sched_yield(); /* always succeeds on Linux */
            if (hil_monotonic_us() - before_us > CS_SPIN_CONTENDED_YIELD_US) {
                spin_until_us = 0u;  /* sleep in poll() from now on (spin_backoff.h says why) */
                contended = true;
            }
            continue;
        }
        const int wait_ms = hil_remaining_ms(deadline_ms);
        if (wait_ms == 0 || poll(fds, nfds, wait_ms) == 0) {
            *failed = index_of[0];
            return CS_ERR_TIMEOUT;
        }
    }
    if (missing > 0) {
        for (int i = 0; i < (int)HIL_MAX_ROBOTS; i++) {
            if (waiting[i]) {
                *failed = i;
                break;
            }
        }
        return CS_ERR_TIMEOUT;
    }
    if (may_spin) {
        cs_spin_backoff_report(&state->backoff, contended);
    }
    return CS_OK;
}
