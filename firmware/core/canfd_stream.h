/// clusterspace firmware: a node's MAVLink byte stream over CAN FD (29-bit ids), and per-source reassembly.
///
/// Identifier layout (29 bits, sent with CS_CAN_EFF_FLAG; protocol/README.md is the reference):
///   bits 28..26 priority (0 highest), bits 25..24 protocol = 1 (clusterspace MAVLink stream), bit 23 start
///   (the frame's first byte begins one cs_canfd_tx_segment call, normally one MAVLink packet), bits 22..16 byte
///   count 1..64 (the real number of stream bytes: CAN FD lengths are only 0-8, 12, 16, 20, 24, 32, 48, 64, so the
///   frame is padded with 0x00 to the next valid length), bits 15..8 source node id, bits 7..0 frame sequence
///   number (per source, +1 per frame, wraps at 255).
/// A receiver keeps one entry per source (fixed table); a sequence gap or a new source makes it wait for the next
/// start frame and tells the caller to reset that source's MAVLink parser, so a lost frame costs the packets it
/// touched and nothing else (the MAVLink CRC and signature catch what remains). Nothing blocks or allocates.
/// A full table is never a permanent lock-out: the start frame of a new source takes the entry of the least
/// recently heard source that the caller has not marked trusted (cs_canfd_rx_trust, e.g. after a correctly signed
/// packet), so made-up node ids can only push out each other, never the station.
#ifndef CS_CANFD_STREAM_H
#define CS_CANFD_STREAM_H

#include "cs_common.h"
#include "cs_constants.h"
#include "hal.h"

#define CS_CANFD_PROTOCOL_MAVLINK 1u
#define CS_CANFD_MAX_SOURCES 8u     ///< Sources one receiver tracks.
#define CS_CANFD_MAX_PRIORITY 7u
#define CS_CANFD_FRAMES_PER_PACKET 5u  ///< Frames one 280-byte MAVLink packet needs (ceil(280 / 64)).
#define CS_CANFD_LINUX_BYTES 72u       ///< A Linux `struct canfd_frame` datagram, as the HIL's bus carries it.
#define CS_CAN_LINUX_BYTES 16u         ///< A Linux `struct can_frame` (classic CAN) datagram.

/// Takes one datagram of a Linux CAN socket (little-endian, as on x86 and ARM): a `struct canfd_frame`
/// (CS_CANFD_LINUX_BYTES: u32 can_id, u8 len, u8 flags, 2 reserved, 64 data) or a classic `struct can_frame`
/// (CS_CAN_LINUX_BYTES: 8 data bytes, no flags) into frame, a length above the kind's limit cut to it. Returns 1, or
/// CS_ERR_PROTOCOL for a datagram of another size (frame zeroed but for can_id), CS_ERR_ARGUMENT for NULL.
int cs_canfd_frame_from_linux(const uint8_t *raw, size_t length, cs_canfd_frame_t *frame);

/// Writes frame as a Linux `struct canfd_frame` datagram into raw (CS_CANFD_LINUX_BYTES, reserved bytes zero).
/// Does nothing for NULL.
void cs_canfd_frame_to_linux(const cs_canfd_frame_t *frame, uint8_t *raw);

/// Priorities (lower wins arbitration): CS_CANFD_PRIO_HIL, _COMMAND, _TELEMETRY and _BULK of the generated
/// cs_constants.h (enum CS_CAN_PRIORITY of clusterspace.xml; protocol/constants.toml says which message takes which).

/// Builds the 29-bit identifier (with CS_CAN_EFF_FLAG). Fields are masked to their widths.
uint32_t cs_canfd_make_id(uint8_t priority, bool start, uint8_t count, uint8_t node_id, uint8_t seq);

/// Source node id (bits 15..8) of a frame identifier of this layout (29-bit, protocol 1), 0 for any other frame.
static inline uint8_t cs_canfd_source_node(uint32_t can_id) {
    const bool stream = (can_id & CS_CAN_EFF_FLAG) != 0u && ((can_id >> 24) & 0x3u) == CS_CANFD_PROTOCOL_MAVLINK;
    return stream ? (uint8_t)((can_id >> 8) & 0xFFu) : 0u;
}

/// Smallest valid CAN FD data length >= count (count <= 64); 64 for larger counts.
uint8_t cs_canfd_dlc_len(size_t count);

typedef struct {
    uint8_t node_id;
    uint8_t next_seq;
} cs_canfd_tx_t;

/// Initialises tx for source node_id; the first frame carries sequence number 0. Returns CS_OK or CS_ERR_ARGUMENT.
int cs_canfd_tx_init(cs_canfd_tx_t *tx, uint8_t node_id);

/// Cuts bytes[0..length) into CAN FD frames (FDF and BRS set), 64 stream bytes per frame except the last; the
/// first frame has the start bit. Writes them to frames[0..capacity) and returns their count, 0 for length 0.
/// Returns CS_ERR_ARGUMENT for a NULL pointer or priority above CS_CANFD_MAX_PRIORITY, CS_ERR_CAPACITY when
/// capacity frames cannot hold the bytes (then nothing is written and the sequence number does not advance).
int cs_canfd_tx_segment(cs_canfd_tx_t *tx, uint8_t priority, const uint8_t *bytes, size_t length,
                        cs_canfd_frame_t *frames, size_t capacity);

typedef struct {
    uint32_t frames;       ///< Frames of this protocol taken in (accepted or dropped).
    uint32_t foreign;      ///< Frames ignored: 11-bit id or another protocol.
    uint32_t malformed;    ///< Frames dropped: byte count 0 or above the frame's length.
    uint32_t lost;         ///< Frames missing, from sequence gaps.
    uint32_t unsynced;     ///< Frames dropped while waiting for a start frame.
    uint32_t sources_full; ///< Frames dropped because the source table was full of trusted sources.
    uint32_t evicted;      ///< Untrusted sources pushed out of a full table by a new source.
} cs_canfd_rx_counters_t;

typedef struct {
    bool in_use;
    bool synced;
    bool trusted;          ///< Set by cs_canfd_rx_trust; a trusted entry is never evicted.
    uint8_t node_id;
    uint8_t next_seq;
    uint32_t last_frame;   ///< Value of the receiver's frame counter when this source was last heard.
} cs_canfd_source_t;

typedef struct {
    cs_canfd_source_t sources[CS_CANFD_MAX_SOURCES];
    size_t capacity;       ///< Entries in use of sources[] (CS_CANFD_MAX_SOURCES unless limited).
    cs_canfd_rx_counters_t counters;
} cs_canfd_rx_t;

/// Stream bytes of one accepted frame.
typedef struct {
    size_t source_index;  ///< 0..CS_CANFD_MAX_SOURCES-1: index of the source entry (keep one parser per index).
    uint8_t node_id;      ///< Source node id from the identifier.
    bool restart;         ///< Reset this source's parser before feeding data (new source, or after a gap).
    const uint8_t *data;  ///< Points into the frame given to cs_canfd_rx_accept.
    size_t length;        ///< 1..64.
} cs_canfd_chunk_t;

/// Empties the source table and the counters; the table holds CS_CANFD_MAX_SOURCES sources. Returns CS_OK or
/// CS_ERR_ARGUMENT.
int cs_canfd_rx_init(cs_canfd_rx_t *rx);

/// Limits the table to capacity sources (1..CS_CANFD_MAX_SOURCES), e.g. to the parsers a caller keeps; chunk
/// source indices then stay below capacity. Call after cs_canfd_rx_init. Returns CS_OK or CS_ERR_ARGUMENT.
int cs_canfd_rx_limit(cs_canfd_rx_t *rx, size_t capacity);

/// Marks the source at source_index (a chunk's) as trusted: it keeps its entry while the receiver lives.
/// Returns CS_OK, or CS_ERR_ARGUMENT for NULL or an index that holds no source.
int cs_canfd_rx_trust(cs_canfd_rx_t *rx, size_t source_index);

/// Takes one received frame (CAN FD or classic). Returns 1 and fills chunk with the stream bytes to feed to the
/// parser of chunk->source_index, 0 when the frame was ignored or dropped (counted), CS_ERR_ARGUMENT for NULL.
int cs_canfd_rx_accept(cs_canfd_rx_t *rx, const cs_canfd_frame_t *frame, cs_canfd_chunk_t *chunk);

#endif
