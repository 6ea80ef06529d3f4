/* Test support for the link and app tests: a station that signs real MAVLink 2 packets with the codec, a port
   whose radio and CAN writes land in buffers, and a receiver that decodes (and verifies) what the robot sent.
   Everything lives in one caller-owned struct (static in the test, so the stack stays small on the M4). */
#ifndef TEST_LINK_SUPPORT_H
#define TEST_LINK_SUPPORT_H

#include <string.h>

#include "canfd_stream.h"
#include "hal.h"
#include "mav_codec.h"
#include "unity.h"

#ifndef TLS_RADIO_CAP /* a test may keep less of the robot's output (RAM on the M4 is 16 KiB) */
#define TLS_RADIO_CAP 1536u
#endif
#ifndef TLS_CAN_CAP
#define TLS_CAN_CAP 16u
#endif
#define TLS_STATION_SYSID ((uint8_t)CS_SYSTEM_ID_STATION)        /* the dialect's ids */
#define TLS_STATION_COMPID ((uint8_t)MAV_COMP_ID_MISSIONPLANNER)
#define TLS_NONCE 0xC0FFEE01u  /* the boot nonce the tests give their robots */

static const uint8_t tls_key[CS_MAV_KEY_LEN] = {
    0x40, 0x41, 0x42, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49, 0x4a, 0x4b, 0x4c, 0x4d, 0x4e, 0x4f,
    0x50, 0x51, 0x52, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5a, 0x5b, 0x5c, 0x5d, 0x5e, 0x5f};
static const uint8_t tls_wrong_key[CS_MAV_KEY_LEN] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16,
                                                      17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32};

typedef struct {
    /* what the robot wrote */
    uint8_t radio[TLS_RADIO_CAP];
    size_t radio_len;
    cs_canfd_frame_t can[TLS_CAN_CAP];
    size_t can_len;
    size_t radio_room; /* radio_write accepts at most this many bytes in total (SIZE_MAX: no limit) */
    cs_hal_t io;
    /* the station's senders */
    cs_mav_tx_t signer;
    cs_mav_tx_t wrong_signer;
    cs_mav_tx_t plain;
    uint64_t station_ts_10us;
    uint64_t station_time_us;  /* the station clock tls_velocity and tls_session_open put in their messages */
    uint8_t packet[CS_MAV_MAX_PACKET_LEN];
    size_t packet_len;
    /* decoding what the robot sent */
    cs_mav_rx_t rx;
    cs_mav_parser_t parser;
} tls_t;

static int tls_radio_write(void *user, const uint8_t *bytes, size_t length) {
    tls_t *t = user;
    if (t->radio_len + length > TLS_RADIO_CAP || t->radio_len + length > t->radio_room) {
        return CS_ERR_CAPACITY;
    }
    memcpy(t->radio + t->radio_len, bytes, length);
    t->radio_len += length;
    return (int)length;
}

static int tls_can_write(void *user, const cs_canfd_frame_t *frame) {
    tls_t *t = user;
    if (t->can_len >= TLS_CAN_CAP) {
        return 0;
    }
    t->can[t->can_len++] = *frame;
    return 1;
}

static void tls_init(tls_t *t) {
    memset(t, 0, sizeof(*t));
    t->radio_room = (size_t)-1;
    t->io.user = t;
    t->io.radio_write = tls_radio_write;
    t->io.can_write = tls_can_write;
    cs_mav_tx_cfg_t s = {TLS_STATION_SYSID, TLS_STATION_COMPID, 0u, 0u, tls_key};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&t->signer, &s));
    s.key = tls_wrong_key;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&t->wrong_signer, &s));
    s.key = NULL;
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_tx_init(&t->plain, &s));
    t->station_ts_10us = 1000u;
    cs_mav_rx_cfg_t r = {tls_key, NULL, 0u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&t->rx, &r));
    cs_mav_parser_reset(&t->parser);
}

/* Packs one station message into t->packet with tx (signer, wrong_signer or plain). */
static size_t tls_pack(tls_t *t, cs_mav_tx_t *tx, uint32_t msgid, const void *payload, size_t len) {
    t->station_ts_10us += 100u;
    int n = cs_mav_tx_pack(tx, msgid, payload, len, t->station_ts_10us, t->packet, sizeof t->packet);
    TEST_ASSERT_TRUE(n > 0);
    t->packet_len = (size_t)n;
    return t->packet_len;
}

/* Packs a signed CS_SESSION_OPEN for robot target quoting nonce, at the station time t->station_time_us. */
static size_t tls_session_open(tls_t *t, cs_mav_tx_t *tx, uint8_t target, uint32_t nonce, uint8_t arm) {
    mavlink_cs_session_open_t so;
    memset(&so, 0, sizeof so);
    so.station_time_us = t->station_time_us;
    so.boot_nonce = nonce;
    so.target_system = target;
    so.arm = arm;
    return tls_pack(t, tx, MAVLINK_MSG_ID_CS_SESSION_OPEN, &so, sizeof so);
}

/* A broadcast commanding the robots of mask: robot k (bit k-1) gets (vx_of_robot1 + 0.01 (k-1), -0.02 (k-1)) m/s,
   rounded to whole mm/s. */
static void tls_velocity(mavlink_cs_velocity_broadcast_t *cmd, uint16_t seq, uint32_t mask, float vx_of_robot1) {
    memset(cmd, 0, sizeof(*cmd));
    cmd->seq = seq;
    cmd->robot_mask = mask;
    for (size_t k = 0; k < CS_MAX_COMMANDED_ROBOTS; k++) {
        if ((mask & (UINT32_C(1) << k)) != 0u) {
            const float vx_mmps = (vx_of_robot1 + 0.01f * (float)k) * 1000.0f;
            cmd->velocity_mmps[2u * k] = (int16_t)(vx_mmps >= 0.0f ? vx_mmps + 0.5f : vx_mmps - 0.5f);
            cmd->velocity_mmps[2u * k + 1u] = (int16_t)(-20 * (int)k);
        }
    }
}

/* Decodes the next message of msgid from the robot's radio output starting at *offset (verifying signatures).
   Returns true and fills msg when found; *offset moves past it. */
static bool tls_next(tls_t *t, size_t *offset, uint32_t msgid, mavlink_message_t *msg) {
    while (*offset < t->radio_len) {
        size_t used = 0;
        int r = cs_mav_rx_bytes(&t->rx, &t->parser, t->radio + *offset, t->radio_len - *offset, &used, msg);
        *offset += used;
        if (r == 1 && msg->msgid == msgid) {
            return true;
        }
    }
    return false;
}

/* Counts the robot's radio messages of msgid from the start of the buffer (fresh decoder each time). */
static size_t tls_count(tls_t *t, uint32_t msgid) {
    cs_mav_rx_cfg_t r = {tls_key, NULL, 0u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&t->rx, &r));
    cs_mav_parser_reset(&t->parser);
    size_t offset = 0;
    size_t count = 0;
    mavlink_message_t msg;
    while (tls_next(t, &offset, msgid, &msg)) {
        count++;
    }
    return count;
}

/* The last robot message of msgid on the radio; fails the test when there is none. */
static void tls_last(tls_t *t, uint32_t msgid, mavlink_message_t *out) {
    memset(out, 0, sizeof(*out));
    cs_mav_rx_cfg_t r = {tls_key, NULL, 0u, 0u, 0u, 0u};
    TEST_ASSERT_EQUAL_INT(CS_OK, cs_mav_rx_init(&t->rx, &r));
    cs_mav_parser_reset(&t->parser);
    size_t offset = 0;
    bool found = false;
    mavlink_message_t msg;
    while (tls_next(t, &offset, msgid, &msg)) {
        *out = msg;
        found = true;
    }
    TEST_ASSERT_TRUE_MESSAGE(found, "robot sent no such message");
}

#endif
