/// clusterspace firmware: the robot application, one struct holding the robot, its link, the scheduler, the
/// HIL-fed HAL and the lockstep step's state. The ports only move bytes and time.
///
/// HIL lockstep (docs/lockstep.md): every port, the cycle bench and the fuzzer run the one step, cs_app_step, on a
/// small port I/O interface (cs_app_port_t), instead of each writing the order of a step again. The step is meant
/// for every way the firmware runs: a process per robot on sockets or semihosting FIFOs today, and the same step
/// called with in-memory I/O by an in-process library build in which the HIL's native core steps several robots in
/// one process, one cs_app_t each. So: no statics (all state is in cs_app_t, the caller's memory), no heap, I/O only
/// through the port's callbacks and their user pointer, waits only inside those callbacks, and every loop bounded
/// by a count (CS_APP_STEP_MAX_READS, CS_APP_HIL_READS_PER_CALL).
///
/// Without a HIL (wall-clock mode) the port sets the time (cs_app_set_time), hands in what arrives
/// (cs_app_radio_input, cs_app_can_input) and calls cs_app_tick every 10 ms. The pieces cs_app_step is made of
/// (cs_app_hil_input, cs_app_step_totals, cs_app_tick, cs_app_hil_actuators) stay public for tests.
/// The HIL link is unsigned and point to point; other messages on it are ignored (counted). A CS_HIL_SENSORS with
/// non-finite readings or a time going backwards still makes a step (the HIL waits for its answer) but its
/// readings are refused (counted; the previous ones stay). Nothing here allocates; only the port's callbacks block.
#ifndef CS_APP_H
#define CS_APP_H

#include "cs_common.h"
#include "hil_hal.h"
#include "link.h"
#include "mav_codec.h"
#include "robot.h"
#include "scheduler.h"

typedef struct {
    cs_link_config_t link;
    cs_robot_config_t robot;
} cs_app_config_t;

#define CS_APP_HIL_BUFFER_BYTES 64u      ///< HIL link bytes one hil_read takes at most (a CS_HIL_SENSORS is 53).
#define CS_APP_RADIO_CHUNK_BYTES 128u    ///< Radio bytes one radio_read takes at most (on cs_app_step's stack).
#define CS_APP_HIL_READS_PER_CALL 16u    ///< hil_read calls one cs_app_step makes before it returns 0.
/// Radio and CAN reads one cs_app_step makes toward its totals before it gives up with CS_ERR_TIMEOUT (each read
/// either delivers or waits as long as the port lets it; a step needs a few).
#define CS_APP_STEP_MAX_READS 1000000u

typedef struct {
    uint32_t steps;              ///< CS_HIL_SENSORS messages taken (steps started).
    uint32_t sensors_rejected;   ///< Of those, readings refused (non-finite or time going backwards).
    uint32_t hil_other;          ///< Other messages on the HIL link, ignored.
    uint32_t ticks;              ///< cs_app_tick calls.
} cs_app_counters_t;

/// The port I/O function whose failure ended a cs_app_step (cs_app_lockstep_t.failed_io).
typedef enum {
    CS_APP_IO_NONE = 0,
    CS_APP_IO_HIL_READ,
    CS_APP_IO_RADIO_READ,
    CS_APP_IO_CAN_READ,
    CS_APP_IO_HIL_WRITE,
} cs_app_io_t;

/// What a port lends cs_app_step: reads of the HIL link, the radio and CAN, the write of the answer, and optional
/// hooks around the control tick. Each function gets user back and never takes more than capacity. A step calls
/// hil_read only until its CS_HIL_SENSORS is complete, radio_read and can_read only after that, and hil_write once
/// at its end, so a port can time each phase (e.g. start its wait deadline at the first radio read after hil_write).
/// The tick's own radio bytes and CAN frames go out through the cs_hal_t given to cs_app_init.
typedef struct {
    void *user;
    /// Reads up to capacity HIL link bytes, waiting as long as the port allows. Returns the count (> 0), 0 for
    /// none (cs_app_step then returns 0), or a negative CS_ERR_* (CS_ERR_TIMEOUT, CS_ERR_CLOSED, CS_ERR_IO...).
    int (*hil_read)(void *user, uint8_t *buffer, size_t capacity);
    /// Writes the whole answer. Returns length, or a negative CS_ERR_*.
    int (*hil_write)(void *user, const uint8_t *bytes, size_t length);
    /// Reads up to capacity radio bytes (never more than the step still misses). Returns the count, 0 for none yet
    /// (asked again), or a negative CS_ERR_*. NULL: the port has no radio input and the radio total is not awaited.
    int (*radio_read)(void *user, uint8_t *buffer, size_t capacity);
    /// Takes one CAN frame. Returns 1 for a frame, 0 for none yet (asked again), CS_ERR_PROTOCOL for a malformed
    /// datagram (it counts toward the total: the bus delivered it), or another negative CS_ERR_*. NULL: the port has
    /// no CAN and the CAN total is not awaited.
    int (*can_read)(void *user, cs_canfd_frame_t *frame);
    /// Optional (NULL): called right before the control tick.
    void (*tick_begin)(void *user);
    /// Optional (NULL): called right after the control tick. Returns true with *cpu_load_dpct set to report that
    /// CPU load in telemetry from the next tick on (decipercent of a control period, cs_app_set_cpu_load), false to
    /// leave the load as it is.
    bool (*tick_end)(void *user, uint32_t *cpu_load_dpct);
} cs_app_port_t;

/// Where the lockstep stands. The received totals count what cs_app_step read (not cs_app_radio_input calls).
typedef struct {
    bool pending;                ///< A CS_HIL_SENSORS arrived and its tick has not run yet.
    uint64_t time_us;            ///< sim_time_us of the last CS_HIL_SENSORS (the answer carries it).
    uint32_t radio_rx_target;    ///< The pending step's radio_rx_bytes_total.
    uint32_t can_rx_target;      ///< The pending step's can_rx_frames_total.
    uint32_t radio_rx_bytes;     ///< Radio bytes received so far (wraps, as the totals do).
    uint32_t can_rx_frames;      ///< CAN frames received so far, malformed ones included (wraps).
    uint32_t can_rx_malformed;   ///< Of those, datagrams can_read reported malformed.
    cs_app_io_t failed_io;       ///< The port function that made the last cs_app_step fail, else CS_APP_IO_NONE.
    uint8_t hil_buffer[CS_APP_HIL_BUFFER_BYTES];  ///< HIL link bytes read, parsed up to hil_offset.
    size_t hil_length;
    size_t hil_offset;
} cs_app_lockstep_t;

typedef struct {
    cs_robot_t robot;
    cs_link_t link;
    cs_scheduler_t sched;
    int rate_control;
    int rate_telemetry;
    int rate_heartbeat;
    float telemetry_hz_applied;  ///< The TELEM_HZ the telemetry divider was set for (0: none yet).
    cs_hil_hal_t hh;
    cs_hal_t robot_hal;          ///< hh's functions: what cs_robot_tick runs on.
    cs_mav_rx_t hil_rx;
    cs_mav_parser_t hil_parser;
    cs_mav_tx_t hil_tx;
    cs_app_lockstep_t lockstep;
    cs_app_counters_t counters;
} cs_app_t;

/// Fills cfg with cs_robot_config_default, system id 1, no key, radio on, CAN off, timestamp base 0 and boot nonce 0:
/// the port must set link.boot_nonce (its best entropy, never 0) before cs_app_init.
void cs_app_config_default(cs_app_config_t *cfg);

/// Initialises app from cfg; io is the port's HAL whose radio_write / can_write the link uses (it must outlive app).
/// Returns CS_OK, or CS_ERR_ARGUMENT for NULL or a cfg that cs_robot_init or cs_link_init refuses (CS_ERR_STATE
/// would be a broken invariant of this module: its own scheduler or HIL link refusing fixed settings).
int cs_app_init(cs_app_t *app, const cs_app_config_t *cfg, const cs_hal_t *io);

/// Runs one HIL lockstep step on the port's I/O, in the order of docs/lockstep.md:
/// 1. takes the sensors: HIL link bytes (buffered ones first, then hil_read) up to the next CS_HIL_SENSORS, whose
///    readings and sim_time_us are in the HAL at once;
/// 2. reads the radio, then CAN, until the received totals reach the message's radio_rx_bytes_total and
///    can_rx_frames_total, never beyond (later bytes belong to later steps), each dispatched at the step's time;
/// 3. runs one control tick (cs_app_tick, between tick_begin and tick_end), which sends what is due;
/// 4. answers: CS_HIL_ACTUATORS (cs_app_hil_actuators) to hil_write, after the tick's radio bytes and CAN frames.
/// Returns 1 when the step was answered; 0 when no CS_HIL_SENSORS completed (hil_read gave 0, or
/// CS_APP_HIL_READS_PER_CALL reads brought none; partial messages are kept): call again; CS_ERR_ARGUMENT for NULL
/// or a port without hil_read or hil_write. Otherwise the negative code of the port function that failed, or
/// CS_ERR_TIMEOUT after CS_APP_STEP_MAX_READS reads short of the totals, or CS_ERR_IO for a read or write that
/// moved more than asked; lockstep.failed_io names the function. A step that failed in 2 stays pending, and the next
/// call goes on reading toward the same totals; after a failed hil_write the step is over (its tick ran).
int cs_app_step(cs_app_t *app, const cs_app_port_t *port);

/// Feeds HIL link bytes[0..length) up to and including the first CS_HIL_SENSORS; *consumed says how many were
/// used (all when none completed), so the caller continues with bytes + *consumed after the step.
/// Returns 1 when a CS_HIL_SENSORS completed (a step is pending), 0 when not, CS_ERR_ARGUMENT for NULL,
/// CS_ERR_STATE (nothing consumed) when the previous step's tick has not run yet.
int cs_app_hil_input(cs_app_t *app, const uint8_t *bytes, size_t length, size_t *consumed);

/// The pending step's radio_rx_bytes_total and can_rx_frames_total. Returns CS_OK, CS_ERR_STATE when no step is
/// pending, CS_ERR_ARGUMENT for NULL.
int cs_app_step_totals(const cs_app_t *app, uint32_t *radio_rx_bytes_total, uint32_t *can_rx_frames_total);

/// Sets the time without a HIL (wall-clock mode): never backwards. Does nothing for NULL.
void cs_app_set_time(cs_app_t *app, uint64_t now_us);

/// Passes received radio bytes to the link at the present time. Returns the messages accepted or CS_ERR_ARGUMENT.
int cs_app_radio_input(cs_app_t *app, const uint8_t *bytes, size_t length);

/// Passes one received CAN frame to the link at the present time. Returns the messages accepted or CS_ERR_ARGUMENT.
int cs_app_can_input(cs_app_t *app, const cs_canfd_frame_t *frame);

/// Runs one base tick (100 Hz) at the present time: the control tick, then the link's due output (telemetry at
/// TELEM_HZ, heartbeat at 1 Hz, acks and parameter values). Ends the pending step. Returns CS_OK or CS_ERR_ARGUMENT.
int cs_app_tick(cs_app_t *app);

/// Packs the CS_HIL_ACTUATORS answer of the last step (its sim_time_us, the duties of the last tick, the status
/// bits, the link's radio and CAN transmit totals) into out. Returns the byte count, CS_ERR_ARGUMENT for NULL,
/// CS_ERR_CAPACITY when capacity is too small (CS_MAV_MAX_PACKET_LEN suffices).
int cs_app_hil_actuators(cs_app_t *app, uint8_t *out, size_t capacity);

/// Sets the CPU load reported in telemetry, decipercent (the port measures it). Does nothing for NULL.
void cs_app_set_cpu_load(cs_app_t *app, uint32_t load_dpct);

#endif
