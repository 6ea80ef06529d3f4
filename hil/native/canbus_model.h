/// clusterspace HIL native core: the CAN FD bus on simulated time of hil/links/canbus/model.py (CanBusModel, the
/// reference model and its documentation) in C, with the datagram checks, bit times and candump lines of
/// hil/links/canbus/frames.py.
///
/// Nodes are indices 0..nodes-1; the Python side keeps the names and gives each node its rank in the names' sorted
/// order (arbitration between equal identifiers goes to the name that sorts first, as in the reference). Datagrams
/// are Linux `struct canfd_frame` (72 bytes) or `struct can_frame` (16); anything else, and every frame the reference
/// refuses, is dropped and counted (malformed). candump -L lines of delivered frames are written to log_fd (-1: no
/// log) in blocks, and by hil_canbus_flush. Fixed capacities: queue_frames queued per node (a push beyond is refused
/// with CS_ERR_CAPACITY) and inbox_frames delivered, not taken, per node (beyond that the oldest is dropped and
/// counted in inbox_overflow: the reference keeps them all, which differs only for a node that stops reading).
#ifndef HIL_CANBUS_MODEL_H
#define HIL_CANBUS_MODEL_H

#include "hil_native.h"

#define HIL_CANBUS_MAX_NODES 256
#define HIL_CANBUS_DATAGRAM_BYTES 72
#define HIL_CANBUS_COUNTER_FIELDS 5  ///< frames_sent, deliveries, malformed, busy_s, inbox_overflow

typedef struct {
    int nodes;                 ///< 2..HIL_CANBUS_MAX_NODES
    int bitrate;               ///< nominal bit/s, > 0
    int data_bitrate;          ///< data phase of BRS frames, bit/s, > 0
    int queue_frames;          ///< per node, >= 1
    int inbox_frames;          ///< per node, >= 1
    int log_fd;                ///< candump -L lines go here (written with write(2)); -1: none
    int name_rank[HIL_CANBUS_MAX_NODES];  ///< rank of node i's name in sorted order (distinct)
} hil_canbus_config_t;

/// Bytes of caller memory a bus of cfg needs (0 for an invalid cfg).
HIL_API size_t hil_canbus_sizeof(const hil_canbus_config_t *cfg);

/// Lays out a bus in mem[0..size). Returns CS_OK, CS_ERR_ARGUMENT (NULL, a setting out of range, ranks not
/// distinct in 0..nodes-1) or CS_ERR_CAPACITY (size too small).
HIL_API int hil_canbus_init(void *mem, size_t size, const hil_canbus_config_t *cfg);

/// Queues one datagram from sender at t_s (CanBusModel.push). Returns 1, 0 for a malformed datagram (counted),
/// CS_ERR_ARGUMENT (unknown sender, time going back; nothing changes), CS_ERR_CAPACITY (the sender's queue is full).
HIL_API int hil_canbus_push(void *mem, int sender, const uint8_t *raw, size_t length, double t_s);

/// Takes up to max_frames datagrams delivered to node by t_s (CanBusModel.receive), in bus order: datagram i into
/// out[i * HIL_CANBUS_DATAGRAM_BYTES ...] and its length into lengths[i]; the rest stay for the next call.
/// Returns the count or CS_ERR_ARGUMENT.
HIL_API int hil_canbus_receive(void *mem, int node, double t_s, uint8_t *out, uint8_t *lengths, size_t max_frames);

/// Runs the bus to t_s (CanBusModel.advance). Returns CS_OK or CS_ERR_ARGUMENT (time going back) or CS_ERR_IO (the
/// log could not be written).
HIL_API int hil_canbus_advance(void *mem, double t_s);

/// Counters into out[0..HIL_CANBUS_COUNTER_FIELDS) and each node's frames queued into sent_by_node[0..nodes) (may be
/// NULL). Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_canbus_counters(const void *mem, double *out, double *sent_by_node);

/// CanBusModel.utilization(). Returns the fraction, or -1.0 for NULL.
HIL_API double hil_canbus_utilization(const void *mem);

/// Writes the log lines still buffered to log_fd. Returns CS_OK, CS_ERR_IO or CS_ERR_ARGUMENT.
HIL_API int hil_canbus_flush(void *mem);

#endif
