/// clusterspace firmware as a library: the in-memory port of one robot (see robot_lib.h).
#include "robot_lib.h"

#include <string.h>

int cs_lib_abi_version(void) {
    return CS_LIB_ABI_VERSION;
}

size_t cs_lib_robot_sizeof(void) {
    return sizeof(cs_lib_robot_t);
}

/* ---------- the HAL's writes: into the step's output buffers ---------- */

static int lib_radio_write(void *user, const uint8_t *bytes, size_t length) {
    cs_lib_robot_t *r = user;
    if (length > sizeof r->radio_out - r->radio_out_length) {
        return 0; /* cannot happen within one tick's output (robot_lib.h); the link counts the packet dropped */
    }
    memcpy(r->radio_out + r->radio_out_length, bytes, length);
    r->radio_out_length += length;
    return (int)length;
}

static int lib_can_write(void *user, const cs_canfd_frame_t *frame) {
    cs_lib_robot_t *r = user;
    if (r->can_out_count >= CS_LIB_CAN_OUT_FRAMES) {
        return 0; /* the queue is full: the link counts the packet dropped */
    }
    cs_canfd_frame_to_linux(frame, r->can_out[r->can_out_count]);
    r->can_out_count++;
    return 1;
}

int cs_lib_robot_init(cs_lib_robot_t *robot, const cs_lib_options_t *options) {
    if (robot == NULL || options == NULL || options->boot_nonce == 0u || (!options->use_radio && !options->use_can)) {
        return CS_ERR_ARGUMENT;
    }
    memset(robot, 0, sizeof(*robot));
    robot->io.user = robot;
    robot->io.radio_write = lib_radio_write;
    robot->io.can_write = lib_can_write;
    cs_app_config_t cfg;
    cs_app_config_default(&cfg);
    cfg.link.system_id = options->robot_id;
    cfg.link.key = options->key;
    cfg.link.use_radio = options->use_radio;
    cfg.link.use_can = options->use_can;
    cfg.link.timestamp_base_10us = options->sign_base_10us;
    cfg.link.boot_nonce = options->boot_nonce;
    return cs_app_init(&robot->app, &cfg, &robot->io) == CS_OK ? CS_OK : CS_ERR_ARGUMENT;
}

/* ---------- the step's port: reads from the lent input, the answer into answer[] ---------- */

static int lib_hil_read(void *user, uint8_t *buffer, size_t capacity) {
    cs_lib_robot_t *r = user;
    const size_t left = r->hil_in_length - r->hil_in_offset;
    const size_t n = left < capacity ? left : capacity;
    memcpy(buffer, r->hil_in + r->hil_in_offset, n);
    r->hil_in_offset += n;
    return (int)n; /* 0 when all is read: cs_app_step returns 0 */
}

static int lib_hil_write(void *user, const uint8_t *bytes, size_t length) {
    cs_lib_robot_t *r = user;
    if (length > sizeof r->answer) {
        return CS_ERR_CAPACITY;
    }
    memcpy(r->answer, bytes, length);
    r->answer_length = length;
    return (int)length;
}

static int lib_radio_read(void *user, uint8_t *buffer, size_t capacity) {
    cs_lib_robot_t *r = user;
    const size_t left = r->radio_in_length - r->radio_in_offset;
    if (left == 0u) {
        return CS_ERR_PROTOCOL; /* the totals promise bytes that were not given: nothing more will come */
    }
    const size_t n = left < capacity ? left : capacity;
    memcpy(buffer, r->radio_in + r->radio_in_offset, n);
    r->radio_in_offset += n;
    return (int)n;
}

static int lib_can_read(void *user, cs_canfd_frame_t *frame) {
    cs_lib_robot_t *r = user;
    if (r->can_in_offset >= r->can_in_count) {
        return CS_ERR_PROTOCOL; /* as for the radio */
    }
    const size_t i = r->can_in_offset++;
    /* 1, or CS_ERR_PROTOCOL for a datagram of another size: counted as received and malformed, as on a socket */
    return cs_canfd_frame_from_linux(r->can_in + i * CS_CANFD_LINUX_BYTES, r->can_in_lengths[i], frame);
}

int cs_lib_robot_step(cs_lib_robot_t *robot, const uint8_t *hil, size_t hil_length, const uint8_t *radio,
                      size_t radio_length, const uint8_t *can, const uint8_t *can_lengths, size_t can_count) {
    if (robot == NULL || (hil == NULL && hil_length > 0u) || (radio == NULL && radio_length > 0u) ||
        ((can == NULL || can_lengths == NULL) && can_count > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    robot->hil_in = hil;
    robot->hil_in_length = hil_length;
    robot->hil_in_offset = 0u;
    robot->radio_in = radio;
    robot->radio_in_length = radio_length;
    robot->radio_in_offset = 0u;
    robot->can_in = can;
    robot->can_in_lengths = can_lengths;
    robot->can_in_count = can_count;
    robot->can_in_offset = 0u;
    robot->radio_out_length = 0u;
    robot->can_out_count = 0u;
    robot->answer_length = 0u;
    /* No tick hooks: like the host port, the library reports no CPU load (the same bytes as the host binary). */
    const cs_app_port_t port = {.user = robot, .hil_read = lib_hil_read, .hil_write = lib_hil_write,
                                .radio_read = robot->app.link.cfg.use_radio ? lib_radio_read : NULL,
                                .can_read = robot->app.link.cfg.use_can ? lib_can_read : NULL,
                                .tick_begin = NULL, .tick_end = NULL};
    const int r = cs_app_step(&robot->app, &port);
    robot->hil_in = NULL; /* lent for this call only */
    robot->radio_in = NULL;
    robot->can_in = NULL;
    robot->can_in_lengths = NULL;
    return r;
}

size_t cs_lib_robot_radio_taken(const cs_lib_robot_t *robot) {
    return robot == NULL ? 0u : robot->radio_in_offset;
}

size_t cs_lib_robot_can_taken(const cs_lib_robot_t *robot) {
    return robot == NULL ? 0u : robot->can_in_offset;
}
