/// clusterspace firmware: the robot's MAVLink link to the station, over the radio byte stream and/or CAN FD.
///
/// Receive: bytes (cs_link_radio_input) or CAN frames (cs_link_can_input, reassembled per source by canfd_stream)
/// go through one cs_mav_rx_t (framing that resynchronises, the signing policy; mav_codec.h). Robots do not listen
/// to robots: packets from system ids 1..CS_LINK_MAX_ROBOT_ID (the other robots' telemetry on a shared radio or
/// bus, or this robot's own echo) are dropped after their CRC and before any signature work (counted in the rx
/// counters' ignored_sysid), and so are CAN frames from those node ids before reassembly (other_robot_frames): a
/// cluster of any size costs each robot only the station's traffic, and other robots never take stream-table or
/// reassembly entries the station needs. Signing policy with a
/// key: every packet must be signed (good signature, timestamp increasing per stream) except HEARTBEAT, which may
/// come unsigned and changes nothing. Without a key (insecure mode) everything with a good CRC is taken.
/// Sessions (session.h): the robot acts only on commands of a session opened since its boot. Until a CS_SESSION_OPEN
/// quoting this boot's nonce (cfg.boot_nonce) arrives, every message but that one and HEARTBEAT is dropped and
/// counted (no_session); one quoting another nonce too. The opening gives the robot the station's clock, arms it
/// (arm = 1) or opens it disarmed (arm = 0), and sets the receive floor to its signing timestamp: packets signed
/// before it are refused from then on (too_old), so no recording made before it moves the robot; afterwards the
/// robot signs on the station's time base (its signing timestamp plus the elapsed time: MAVLink's epoch when the
/// station signs on it). Accepted messages of the session are dispatched at once:
/// - CS_VELOCITY_BROADCAST: the robot's slot is its system id k: when bit k-1 of robot_mask is set, elements 2(k-1)
///   and 2(k-1)+1 of velocity_mmps (east, north, CS_VELOCITY_UNIT_MPS per count) go to cs_robot_set_command if the
///   robot is armed and the command is fresh: made (station_time_us) at most CMD_MAX_AGE before the robot's
///   estimate of the station's clock, else it is counted stale. A clear bit: not for this robot. The accepted seq
///   is reported as cmd_seq. The robot's own watchdog (WD_TIMEOUT, 0.5 s) does the rest: no valid command for that long, motors
///   to zero and failsafe.
/// - CS_OBSTACLE: entries with the same station_time_us are gathered; when entries 0..count-1 are all there the list
///   replaces the robot's (count 0: empty list). A newer station_time_us restarts the gathering; entries of a list
///   already applied (or older) are ignored.
/// - PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET (target_system = this robot or 0) over the robot's parameter
///   table; each queues PARAM_VALUE answers (a refused set answers the unchanged value and is counted).
/// - COMMAND_LONG (target_system = this robot or 0): MAV_CMD_COMPONENT_ARM_DISARM param1 0 (disarm: the command is
///   dropped so the motors stop at once; param1 1 is refused: arming needs CS_SESSION_OPEN), MAV_CMD_DO_PAUSE_CONTINUE
///   param1 = 0 (stop: the command is dropped, the robot stays armed); anything else is answered
///   MAV_RESULT_UNSUPPORTED. Each gets a COMMAND_ACK, as does a CS_SESSION_OPEN (command MAV_CMD_COMPONENT_ARM_DISARM).
/// Robots boot disarmed: velocity commands are ignored (counted) until armed.
/// Send (cs_link_service, once per control tick): queued COMMAND_ACKs, then at most CS_LINK_PARAMS_PER_SERVICE
/// PARAM_VALUEs, then CS_ROBOT_STATE (position, heading, status bits, cmd_seq) and HEARTBEAT when the caller says
/// they are due (TELEM_HZ and 1 Hz from the scheduler), CS_LINK_STATUS (every drop counter, the session, the CPU
/// load) with every LSTAT_PERIOD-th heartbeat, on the first service and after each opening. Everything sent is
/// signed when a key is set, with the timestamp max(timestamp_base + now / 10 us, newest timestamp accepted + 1)
/// (MAVLink's rule for a system without a clock), and goes to the radio and/or CAN through the port's cs_hal_t
/// (radio_write, can_write). The link counts what the port accepted (the HIL lockstep totals) and what it refused.
/// Nothing here blocks or allocates.
#ifndef CS_LINK_H
#define CS_LINK_H

#include "canfd_stream.h"
#include "cs_common.h"
#include "hal.h"
#include "mav_codec.h"
#include "robot.h"
#include "session.h"

#define CS_LINK_COMPONENT_ID ((uint8_t)MAV_COMP_ID_AUTOPILOT1)  ///< The robots' MAVLink component id.
#define CS_LINK_MAX_ROBOT_ID CS_MAX_COMMANDED_ROBOTS  ///< CS_VELOCITY_BROADCAST carries robots 1..32.
#define CS_LINK_PARAMS_PER_SERVICE 4u    ///< PARAM_VALUEs sent per cs_link_service call at most.
#define CS_LINK_ACK_QUEUE 4u             ///< COMMAND_ACKs waiting to be sent.
/// CAN sources reassembled at once (the station, the other robots): frames of canfd_stream source entries beyond
/// this are dropped and counted (can_sources_full). Each costs one MAVLink frame buffer (about 330 bytes).
#define CS_LINK_CAN_PARSERS 4u
#define CS_LINK_DUE_TELEMETRY 0x01u      ///< cs_link_service: send CS_ROBOT_STATE now.
#define CS_LINK_DUE_HEARTBEAT 0x02u      ///< cs_link_service: send HEARTBEAT now.

typedef struct {
    uint8_t system_id;        ///< This robot's MAVLink system id and CAN node id, 1..CS_LINK_MAX_ROBOT_ID.
    const uint8_t *key;       ///< 32-byte signing key (copied); NULL = insecure: nothing checked, nothing signed.
    uint8_t link_id;          ///< Link id written into outgoing signatures.
    uint64_t timestamp_base_10us;  ///< Signing time at HAL time 0 until a session opens (0: the port has no clock).
    uint32_t boot_nonce;      ///< This boot's random nonce (not 0), from the port's best entropy.
    bool use_radio;           ///< Send on the radio (hal->radio_write).
    bool use_can;             ///< Send on CAN FD (hal->can_write).
} cs_link_config_t;

typedef struct {
    uint32_t commands_accepted;   ///< CS_VELOCITY_BROADCASTs whose command was given to the robot.
    uint32_t commands_disarmed;   ///< CS_VELOCITY_BROADCASTs ignored because the robot was disarmed.
    uint32_t commands_invalid;    ///< Messages refused for their content (non-finite, bad index or count...).
    uint32_t not_for_us;          ///< Messages for another robot or without an element for this one.
    uint32_t params_rejected;     ///< PARAM_SETs refused (unknown name, out of range, rule broken).
    uint32_t obstacle_lists;      ///< Complete obstacle lists given to the robot.
    uint32_t ignored;             ///< Accepted messages the robot has no use for.
    uint32_t no_session;          ///< Messages dropped because no session of this boot was open (or a wrong nonce).
    uint32_t stale_commands;      ///< CS_VELOCITY_BROADCASTs older than CMD_MAX_AGE.
    uint32_t arm_refused;         ///< COMMAND_LONG arm requests refused (arming needs CS_SESSION_OPEN).
    uint32_t can_sources_full;    ///< CAN frames dropped: more sources than CS_LINK_CAN_PARSERS.
    uint32_t other_robot_frames;  ///< CAN frames from robot node ids (1..CS_LINK_MAX_ROBOT_ID), not reassembled.
    uint32_t tx_packets;          ///< Packets handed to the port.
    uint32_t tx_dropped;          ///< Packets the port refused (queue full or error), not sent.
    uint32_t radio_tx_bytes;      ///< Bytes the port's radio_write accepted so far (wraps).
    uint32_t can_tx_frames;       ///< Frames the port's can_write accepted so far (wraps).
} cs_link_counters_t;

typedef struct {
    cs_link_config_t cfg;
    const cs_hal_t *io;
    cs_mav_rx_t rx;
    cs_mav_parser_t radio_parser;
    cs_canfd_rx_t can_rx;
    cs_mav_parser_t can_parsers[CS_LINK_CAN_PARSERS];
    cs_mav_tx_t tx;
    cs_canfd_tx_t can_tx;
    cs_session_t session;
    bool armed;
    bool status_due;              ///< CS_LINK_STATUS goes out at the next service.
    uint32_t heartbeats_since_status;  ///< Heartbeats sent since the last CS_LINK_STATUS (LSTAT_PERIOD).
    uint16_t cmd_seq;
    uint16_t cpu_load_dpct;
    uint32_t params_pending;      ///< Bit i: PARAM_VALUE of parameter i is due.
    mavlink_command_ack_t acks[CS_LINK_ACK_QUEUE];
    size_t ack_count;
    uint64_t obstacles_time_us;   ///< station_time_us of the list being gathered.
    uint8_t obstacles_count;
    uint8_t obstacles_have;       ///< Bit i: entry i arrived.
    bool obstacles_applied;       ///< A complete list was applied ...
    uint64_t obstacles_applied_us;  ///< ... with this station_time_us (older or equal entries are ignored).
    cs_obstacle_t obstacles[CS_AVOIDANCE_MAX_OBSTACLES];
    cs_link_counters_t counters;
} cs_link_t;

/// Initialises link from cfg; io is the port's HAL whose radio_write / can_write the link sends with (it must
/// outlive the link; the functions for the enabled transports must be set). The robot starts disarmed.
/// Returns CS_OK or CS_ERR_ARGUMENT (link untouched) for NULL, a system id outside 1..CS_LINK_MAX_ROBOT_ID, a boot
/// nonce of 0, a missing write function or no transport enabled.
int cs_link_init(cs_link_t *link, const cs_link_config_t *cfg, const cs_hal_t *io);

/// Feeds received radio bytes[0..length) and dispatches every accepted message to robot at HAL time now_us.
/// Returns the number of messages accepted (>= 0) or CS_ERR_ARGUMENT for NULL.
int cs_link_radio_input(cs_link_t *link, cs_robot_t *robot, const uint8_t *bytes, size_t length, uint64_t now_us);

/// Feeds one received CAN frame (foreign or broken frames are counted by canfd_stream and dropped) and dispatches
/// the accepted messages. Returns the number of messages accepted (>= 0) or CS_ERR_ARGUMENT for NULL.
int cs_link_can_input(cs_link_t *link, cs_robot_t *robot, const cs_canfd_frame_t *frame, uint64_t now_us);

/// Sends what is due at HAL time now_us: queued acks, up to CS_LINK_PARAMS_PER_SERVICE parameter values, then
/// CS_ROBOT_STATE and HEARTBEAT when due_mask has CS_LINK_DUE_TELEMETRY / CS_LINK_DUE_HEARTBEAT, CS_LINK_STATUS
/// with every LSTAT_PERIOD-th heartbeat and when it is due on its own (first service, a session opened).
/// Returns the number of packets sent (>= 0) or CS_ERR_ARGUMENT for NULL.
int cs_link_service(cs_link_t *link, const cs_robot_t *robot, uint64_t now_us, uint32_t due_mask);

/// Sets the CPU load reported in CS_ROBOT_STATE, decipercent (clamped to 0..1000).
void cs_link_set_cpu_load(cs_link_t *link, uint32_t load_dpct);

/// Fills st with the link's CS_LINK_STATUS at HAL time now_us (counters since boot, the session, the boot nonce;
/// fixes_rejected is the robot's own count of gated UWB fixes; cpu_load the last cs_link_set_cpu_load). Does
/// nothing for NULL.
void cs_link_status_message(const cs_link_t *link, const cs_robot_t *robot, uint64_t now_us,
                            mavlink_cs_link_status_t *st);

/// True when the robot is armed. False for NULL.
bool cs_link_armed(const cs_link_t *link);

/// The CS_ROBOT_STATUS bits (dialect enum) of the robot's status flags plus the link's armed bit.
uint16_t cs_link_status_bits(const cs_link_t *link, uint32_t robot_flags);

#endif
