/// clusterspace firmware: MAVLink 2 receive and send with signing, one explicit instance per link.
///
/// Receive: a cs_mav_parser_t frames one byte stream (serial link, or one CAN source) and a cs_mav_rx_t (one per
/// link) checks each frame and applies the signing policy. Framing resynchronises: a header whose incompatibility
/// flags are unknown, whose message id is outside the dialect or whose payload length is impossible for its id (0,
/// or above the message's longest) is dropped at once; a complete frame with a bad CRC, and the signature block of a
/// frame whose signature does not match, are searched again for the next start byte. So a fake or truncated header
/// never takes the genuine packets after it along: their bytes are parsed again. The headers that the search inside
/// a dropped frame's bytes drops again are not counted (random bytes of its payload); frames with a valid header are
/// counted as any (a CRC error, or their fate under the policy). Policy with a key: a signed packet
/// is accepted only when its SHA-256 signature matches, its 48-bit timestamp is not below the floor
/// (cs_mav_rx_set_floor) and it is larger than the last one accepted from the same (system id, component id,
/// link id) stream (fixed table of CS_MAV_MAX_STREAMS streams); an unsigned packet only when its message id is on
/// the caller's list. Every drop is counted by reason. MAVLink 1 is not spoken: its bytes are skipped.
/// Send: a cs_mav_tx_t packs a payload struct into MAVLink 2 bytes and signs it with the caller's timestamp.
/// Nothing here blocks, allocates or keeps state outside the instances.
#ifndef CS_MAV_CODEC_H
#define CS_MAV_CODEC_H

#include "cs_common.h"
#include "cs_mavlink.h"

#define CS_MAV_KEY_LEN 32u
#define CS_MAV_MAX_STREAMS 16u          ///< Signed streams (sysid, compid, link id) remembered per cs_mav_rx_t.
#define CS_MAV_MAX_UNSIGNED_IDS 8u      ///< Message ids that may be accepted unsigned.
#define CS_MAV_TIMESTAMP_MAX 0xFFFFFFFFFFFFull  ///< Signing timestamps are 48 bits, in 10 us units.
#define CS_MAV_MAX_PACKET_LEN MAVLINK_MAX_PACKET_LEN  ///< 280 bytes: header, 255 payload, CRC, signature.

/// Framing state of one byte stream: the bytes of the frame being received (raw[0] is its start byte) and, once
/// its header has been checked, the frame's full length.
typedef struct {
    uint8_t raw[CS_MAV_MAX_PACKET_LEN];
    size_t have;  ///< Bytes in raw.
    size_t need;  ///< Length of the frame in raw once its header passed (0 before).
    size_t seen;  ///< Bytes at the front of raw that belonged to a dropped frame: headers dropped in them are not counted.
    /// Bytes at the front of raw that belonged to a frame whose CRC matched (the rest of its signature block, searched
    /// again): a frame starting in them whose CRC fails is a chance start byte in the signature, not counted.
    size_t verified;
} cs_mav_parser_t;

typedef struct {
    uint32_t accepted;           ///< Packets handed to the caller.
    uint32_t crc_errors;         ///< Complete frames with a wrong CRC (not those starting in the signature block of a frame whose CRC matched: chance start bytes).
    uint32_t unknown_msgid;      ///< Headers with a message id outside the dialect (dropped at the header).
    uint32_t bad_flags;          ///< Headers with incompatibility flags other than SIGNED (dropped at the header).
    uint32_t bad_length;         ///< Headers with a payload length 0 or above their message's longest.
    uint32_t unsigned_rejected;  ///< Unsigned packets whose message id is not on the unsigned list.
    uint32_t bad_signature;      ///< Signed packets whose signature does not match the key.
    uint32_t replayed;           ///< Signed packets whose timestamp does not increase for their stream (or too old for a new stream).
    uint32_t too_old;            ///< Signed packets with a timestamp below the floor.
    uint32_t streams_full;       ///< Signed packets of a new stream refused because the stream table is full.
    uint32_t junk_bytes;         ///< Bytes outside any frame (no start byte), skipped.
    uint32_t ignored_sysid;      ///< Frames with a good CRC from a system id the caller ignores (not judged further).
} cs_mav_rx_counters_t;

typedef struct {
    uint8_t sysid;
    uint8_t compid;
    uint8_t link_id;
    uint64_t last_timestamp_10us;
} cs_mav_stream_t;

typedef struct {
    /// 32-byte secret key, copied at init. NULL turns signing off for this link: every packet with a good CRC is
    /// accepted, signed or not, and signatures are not checked.
    const uint8_t *key;
    /// Message ids accepted without a signature (e.g. MAVLINK_MSG_ID_HEARTBEAT); at most CS_MAV_MAX_UNSIGNED_IDS.
    const uint32_t *unsigned_msgids;
    size_t unsigned_count;
    /// A stream not seen before is accepted only if its timestamp is at most this far (10 us units) behind the newest
    /// timestamp accepted on this link (MAVLink's rule uses one minute, 6000000). 0 disables this check.
    uint64_t new_stream_window_10us;
    /// Frames from system ids ignore_sysid_first..ignore_sysid_last are dropped after their CRC check, before the
    /// signing policy (counted in ignored_sysid; no signature is computed for them). 0..0: none ignored.
    uint8_t ignore_sysid_first;
    uint8_t ignore_sysid_last;
} cs_mav_rx_cfg_t;

typedef struct {
    uint8_t key[CS_MAV_KEY_LEN];
    bool signing;
    uint32_t unsigned_msgids[CS_MAV_MAX_UNSIGNED_IDS];
    size_t unsigned_count;
    uint64_t new_stream_window_10us;
    uint8_t ignore_sysid_first;  ///< System ids ignored (cs_mav_rx_cfg_t); ignore_sysid_last 0: none.
    uint8_t ignore_sysid_last;
    uint64_t newest_timestamp_10us;
    uint64_t floor_10us;         ///< Signed packets below this timestamp are refused (0: no floor).
    cs_mav_stream_t streams[CS_MAV_MAX_STREAMS];
    size_t stream_count;
    cs_mav_rx_counters_t counters;
} cs_mav_rx_t;

typedef struct {
    uint8_t system_id;
    uint8_t component_id;
    uint8_t link_id;    ///< Written into every signature (the receiver's stream key includes it).
    uint8_t first_seq;  ///< Sequence number of the first packet (normally 0).
    /// 32-byte secret key, copied at init; NULL sends unsigned packets.
    const uint8_t *key;
} cs_mav_tx_cfg_t;

typedef struct {
    uint8_t system_id;
    uint8_t component_id;
    bool signing;
    bool any_sent;
    uint64_t last_timestamp_10us;
    mavlink_signing_t sign;
    mavlink_status_t status;
} cs_mav_tx_t;

/// Puts the parser in its idle state (waiting for a start byte), forgetting any partial frame. Call it after a gap
/// in the byte stream (e.g. a CAN source's sequence gap).
void cs_mav_parser_reset(cs_mav_parser_t *parser);

/// Initialises rx from cfg (the key and the id list are copied; cfg may be discarded afterwards). All counters and
/// the stream table start empty, with no floor. Returns CS_OK, or CS_ERR_ARGUMENT when rx or cfg is NULL, or
/// unsigned_msgids is NULL with a non-zero count, or the count exceeds CS_MAV_MAX_UNSIGNED_IDS, or the ignored
/// system ids are not a range (ignore_sysid_first above ignore_sysid_last, or first 0 with last above 0).
int cs_mav_rx_init(cs_mav_rx_t *rx, const cs_mav_rx_cfg_t *cfg);

/// Starts a new epoch of the link (a session opening): from now on a signed packet with a timestamp below
/// floor_10us is refused (counted too_old), and the stream table is emptied except for the stream of keep (the
/// accepted packet that opened the epoch, NULL for none), which stays at keep's timestamp, so a copy of keep is
/// still a replay. Returns CS_OK, or CS_ERR_ARGUMENT for NULL rx or a floor above CS_MAV_TIMESTAMP_MAX.
int cs_mav_rx_set_floor(cs_mav_rx_t *rx, uint64_t floor_10us, const mavlink_message_t *keep);

/// The 48-bit signing timestamp of msg (10 us units), or 0 when msg is NULL or unsigned.
uint64_t cs_mav_signature_timestamp(const mavlink_message_t *msg);

/// Feeds one received byte of the stream framed by parser into rx, after any bytes the parser still holds from an
/// earlier resynchronisation. Returns 1 when a packet was accepted (copied to msg; the signing state of rx is
/// updated), 0 when none was (every dropped frame is counted in rx), CS_ERR_ARGUMENT when a pointer is NULL.
/// After a 1 the parser may hold further complete frames: cs_mav_rx_bytes with length 0 takes them.
int cs_mav_rx_byte(cs_mav_rx_t *rx, cs_mav_parser_t *parser, uint8_t byte, mavlink_message_t *msg);

/// Feeds bytes[0..length) (length 0: only what the parser holds) until the first accepted packet. Stores in
/// *consumed how many bytes of the input were used (all of them when 0 is returned) so the caller continues with
/// bytes + *consumed; call again, with length 0 at the end, until it returns 0 to take every packet.
/// Returns as cs_mav_rx_byte. Bounded: each call examines at most length + CS_MAV_MAX_PACKET_LEN start positions.
int cs_mav_rx_bytes(cs_mav_rx_t *rx, cs_mav_parser_t *parser, const uint8_t *bytes, size_t length,
                    size_t *consumed, mavlink_message_t *msg);

/// Initialises tx from cfg (the key is copied). Returns CS_OK or CS_ERR_ARGUMENT when a pointer is NULL.
int cs_mav_tx_init(cs_mav_tx_t *tx, const cs_mav_tx_cfg_t *cfg);

/// Packs one message into out as MAVLink 2 bytes: payload points to the generated mavlink_<name>_t struct of
/// msgid (payload_len = its sizeof: the struct's tail padding beyond the wire length is ignored; trailing zero
/// bytes are trimmed as MAVLink 2 requires). When tx signs, the
/// signature uses timestamp_10us (a monotonic 48-bit time in 10 us units); a timestamp not above the previous one
/// of this tx is raised to previous + 1 so that every packet stays acceptable. The sequence number advances by one.
/// Returns the byte count (> 0), CS_ERR_ARGUMENT for a NULL pointer, payload_len more than 7 above the message's
/// wire length or a
/// timestamp above CS_MAV_TIMESTAMP_MAX, CS_ERR_NOT_FOUND for a message id not in the dialect, CS_ERR_CAPACITY when
/// out is too small (CS_MAV_MAX_PACKET_LEN always suffices). Nothing changes on error.
int cs_mav_tx_pack(cs_mav_tx_t *tx, uint32_t msgid, const void *payload, size_t payload_len,
                   uint64_t timestamp_10us, uint8_t *out, size_t capacity);

#endif
