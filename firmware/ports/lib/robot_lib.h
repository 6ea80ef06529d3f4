/// clusterspace firmware as a library: one robot's application (app.h) stepped in-process, its HIL link, radio and
/// CAN on memory instead of sockets, UARTs or FIFOs.
///
/// This is a port like firmware/ports/host and firmware/ports/mps2: the same firmware/core sources, the same
/// lockstep step (cs_app_step, docs/lockstep.md), only the port's I/O differs. A caller (the HIL's native core, or
/// a test) keeps one cs_lib_robot_t per robot in its own memory and steps each with the step's HIL link bytes (a
/// CS_HIL_SENSORS frame), the radio bytes and the CAN datagrams the HIL's models delivered to it; the step leaves
/// the CS_HIL_ACTUATORS answer, the radio bytes and the CAN datagrams the robot wrote, readable until the next
/// step. What comes in is what the host port's options bring (robot id, signing key, transports, signing time base,
/// boot nonce); the robot's parameters come over its link from the station, as on hardware. A restarted robot is
/// cs_lib_robot_init again with a new boot nonce. Nothing here allocates, blocks, reads a clock or keeps state
/// outside the struct; several robots step in one process.
#ifndef CS_ROBOT_LIB_H
#define CS_ROBOT_LIB_H

#include "app.h"
#include "canfd_stream.h"

#if defined(__GNUC__)
#define CS_LIB_API __attribute__((visibility("default")))
#else
#define CS_LIB_API
#endif

/// Bumped when a signature or the struct layout below changes.
#define CS_LIB_ABI_VERSION 1
/// Radio bytes one step may write. A tick sends at most its acks, CS_LINK_PARAMS_PER_SERVICE parameter values,
/// CS_ROBOT_STATE, HEARTBEAT and CS_LINK_STATUS, far below this; a write that does not fit is refused (the link
/// counts it dropped).
#define CS_LIB_RADIO_OUT_BYTES 8192u
/// CAN frames one step may write (the same packets cut into frames of 64 bytes).
#define CS_LIB_CAN_OUT_FRAMES 128u

typedef struct {
    uint8_t robot_id;            ///< MAVLink system id and CAN node id, 1..CS_LINK_MAX_ROBOT_ID.
    const uint8_t *key;          ///< 32-byte signing key (copied); NULL: insecure, nothing signed or checked.
    bool use_radio;              ///< The robot has a radio (its bytes in and out of each step).
    bool use_can;                ///< The robot has a CAN FD controller (datagrams in and out of each step).
    uint64_t sign_base_10us;     ///< Signing time at simulated time 0 until a session opens (the host's --sign-base-10us).
    uint32_t boot_nonce;         ///< This boot's nonce, not 0 (the host's --boot-nonce).
} cs_lib_options_t;

typedef struct {
    cs_app_t app;
    cs_hal_t io;                 ///< radio_write and can_write into the output buffers below.
    const uint8_t *hil_in;       ///< The step's input, lent for the duration of cs_lib_robot_step.
    size_t hil_in_length;
    size_t hil_in_offset;
    const uint8_t *radio_in;
    size_t radio_in_length;
    size_t radio_in_offset;
    const uint8_t *can_in;       ///< can_in_count datagrams of CS_CANFD_LINUX_BYTES, lengths in can_in_lengths.
    const uint8_t *can_in_lengths;
    size_t can_in_count;
    size_t can_in_offset;
    uint8_t radio_out[CS_LIB_RADIO_OUT_BYTES];  ///< What the last step wrote, in order.
    size_t radio_out_length;
    uint8_t can_out[CS_LIB_CAN_OUT_FRAMES][CS_CANFD_LINUX_BYTES];  ///< Linux struct canfd_frame datagrams.
    size_t can_out_count;
    uint8_t answer[CS_MAV_MAX_PACKET_LEN];     ///< The last step's CS_HIL_ACTUATORS frame.
    size_t answer_length;
} cs_lib_robot_t;

/// Returns CS_LIB_ABI_VERSION of the sources the library was built from.
CS_LIB_API int cs_lib_abi_version(void);

/// Returns sizeof(cs_lib_robot_t): the bytes a caller supplies per robot (any alignment of malloc or numpy).
CS_LIB_API size_t cs_lib_robot_sizeof(void);

/// Initialises robot as a fresh boot (cs_app_init with the options, as the host port's main does). Returns CS_OK,
/// or CS_ERR_ARGUMENT (robot unusable) for NULL, a robot id outside 1..CS_LINK_MAX_ROBOT_ID, no transport, or a
/// boot nonce of 0.
CS_LIB_API int cs_lib_robot_init(cs_lib_robot_t *robot, const cs_lib_options_t *options);

/// Runs one lockstep step (cs_app_step) on memory: hil[0..hil_length) are the HIL link bytes (normally one
/// CS_HIL_SENSORS frame), radio[0..radio_length) the radio bytes delivered since the last step, and can_count
/// datagrams at can[i * CS_CANFD_LINUX_BYTES], each can_lengths[i] bytes long, the CAN datagrams. First the outputs
/// of the last step are cleared. Returns 1 when the step was answered (the outputs hold the answer and what the
/// tick wrote), 0 when the HIL bytes held no whole CS_HIL_SENSORS (a partial one is kept for the next call), or a
/// negative code: CS_ERR_ARGUMENT for NULL with a length above 0, CS_ERR_PROTOCOL when the message's totals ask for
/// more radio bytes or CAN datagrams than were given (the step stays pending: a later call with the rest goes on),
/// another code of cs_app_step. Inputs beyond the message's totals are left unread (the caller gives them again).
CS_LIB_API int cs_lib_robot_step(cs_lib_robot_t *robot, const uint8_t *hil, size_t hil_length, const uint8_t *radio,
                                 size_t radio_length, const uint8_t *can, const uint8_t *can_lengths,
                                 size_t can_count);

/// The radio bytes of the last step's input it read (the rest belong to later steps). Returns 0 for NULL.
CS_LIB_API size_t cs_lib_robot_radio_taken(const cs_lib_robot_t *robot);

/// The CAN datagrams of the last step's input it read. Returns 0 for NULL.
CS_LIB_API size_t cs_lib_robot_can_taken(const cs_lib_robot_t *robot);

#endif
