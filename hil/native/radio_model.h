/// clusterspace HIL native core: the radio-modem channel of hil/links/radio.py (RadioChannel, the reference model
/// and its documentation) in C, operation for operation, so that a lockstep run moves its bytes without Python.
///
/// Endpoints are indices 0..endpoints-1 (the Python side keeps the names; endpoint 0 is the star topology's hub).
/// Times are the caller's simulated seconds, never decreasing. The random draws are numpy's: one PCG64 stream
/// (rng.h) in the order of the reference, which draws uniform doubles only (a packet's loss per receiver, then per
/// byte a flip, its bit and its loss). Fixed capacities, laid out in the caller's memory at init: each endpoint's
/// transmit buffer holds tx_buffer_bytes in at most tx_buffer_bytes / 8 + 64 packets (a push beyond that count is
/// refused with CS_ERR_CAPACITY: the reference has no such bound), and each receiver keeps inbox_bytes delivered and
/// in-flight bytes (beyond that a packet is dropped for that receiver and counted in inbox_overflow: the reference
/// keeps everything, which only differs for a receiver that stops reading for longer than its inbox holds).
#ifndef HIL_RADIO_MODEL_H
#define HIL_RADIO_MODEL_H

#include "hil_native.h"

#define HIL_RADIO_MAX_ENDPOINTS 256
#define HIL_RADIO_MAX_PACKET_BYTES 4096
#define HIL_RADIO_COUNTER_FIELDS 10  ///< hil_radio_counters: the fields of RadioCounters, then inbox_overflow.

typedef struct {
    int endpoints;              ///< 2..HIL_RADIO_MAX_ENDPOINTS
    int baud;                   ///< RadioConfig.baud (byte time bits_per_byte / baud)
    int bits_per_byte;
    double latency_s;
    double turnaround_s;
    double packet_loss_prob;
    double byte_loss_prob;
    double byte_corrupt_prob;
    int tx_buffer_bytes;        ///< per endpoint, >= 1
    int max_packet_bytes;       ///< 1..HIL_RADIO_MAX_PACKET_BYTES
    int star;                   ///< 1: topology "star" (hub: endpoint 0), 0: "broadcast"
    int inbox_bytes;            ///< per receiver, >= max_packet_bytes
    uint64_t rng_words[4];      ///< numpy PCG64 state (rng.h)
} hil_radio_config_t;

typedef struct hil_radio hil_radio_t;

/// Bytes of caller memory a channel of cfg needs (0 for an invalid cfg: see hil_radio_init).
HIL_API size_t hil_radio_sizeof(const hil_radio_config_t *cfg);

/// Lays out a channel in mem[0..size) (any alignment). Returns CS_OK, CS_ERR_ARGUMENT for NULL or a setting out of
/// range (as RadioConfig checks them, plus the bounds above), CS_ERR_CAPACITY when size is below hil_radio_sizeof.
HIL_API int hil_radio_init(void *mem, size_t size, const hil_radio_config_t *cfg);

/// Queues length bytes from sender at t_s (RadioChannel.push). Returns the bytes queued (the rest overflowed),
/// CS_ERR_ARGUMENT for an unknown sender or a time before an earlier call's (nothing changes), CS_ERR_CAPACITY when
/// the sender's packet table is full (nothing queued).
HIL_API int hil_radio_push(void *mem, int sender, const uint8_t *data, size_t length, double t_s);

/// Copies up to capacity of the bytes delivered to receiver by t_s and not taken yet into out (RadioChannel.receive;
/// bytes beyond capacity stay for the next call). Returns the count or CS_ERR_ARGUMENT.
HIL_API int hil_radio_receive(void *mem, int receiver, double t_s, uint8_t *out, size_t capacity);

/// Runs the channel to t_s (RadioChannel.advance). Returns CS_OK or CS_ERR_ARGUMENT (time going back, not finite).
HIL_API int hil_radio_advance(void *mem, double t_s);

/// The packet loss from now on (RadioChannel.set_packet_loss); a negative prob restores the configured one.
/// Returns CS_OK or CS_ERR_ARGUMENT for a probability above 1 or NaN.
HIL_API int hil_radio_set_packet_loss(void *mem, double prob);

/// RadioCounters into out[0..HIL_RADIO_COUNTER_FIELDS): bytes_offered, bytes_overflow, packets_sent, bytes_sent,
/// packets_lost, bytes_lost, bytes_corrupted, bytes_delivered, busy_s, inbox_overflow. Returns CS_OK or
/// CS_ERR_ARGUMENT.
HIL_API int hil_radio_counters(const void *mem, double *out);

/// RadioChannel.utilization(t_s); a NaN t_s means now. Returns the fraction, or -1.0 for NULL.
HIL_API double hil_radio_utilization(const void *mem, double t_s);

/// Bytes waiting in sender's transmit buffer (RadioChannel.queued_bytes). Returns the count or CS_ERR_ARGUMENT.
HIL_API int hil_radio_queued_bytes(const void *mem, int sender);

#endif
