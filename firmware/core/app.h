/// clusterspace firmware: the robot application, one struct holding the robot, its link, the scheduler and the
/// HIL-fed HAL. The ports only move bytes and time: they hand in what arrives (HIL link bytes, radio bytes, CAN
/// frames) and call cs_app_tick once per 10 ms (of simulated time in HIL lockstep, of wall-clock time without).
///
/// HIL lockstep, as the port runs it for every step:
/// 1. cs_app_hil_input with HIL link bytes until it returns 1: a CS_HIL_SENSORS completed. Its readings and
///    sim_time_us are in the HAL at once; cs_app_step_totals gives its radio_rx_bytes_total and can_rx_frames_total.
/// 2. The port reads its radio and CAN until its own received totals reach those values, passing everything to
///    cs_app_radio_input / cs_app_can_input (messages are dispatched at the step's time).
/// 3. cs_app_tick: one control tick, then the link sends what is due (written to the port before step 4).
/// 4. cs_app_hil_actuators packs the CS_HIL_ACTUATORS answer (duties, status bits, the link's transmit totals);
///    the port writes it to the HIL link.
/// The HIL link is unsigned and point to point; other messages on it are ignored (counted). A CS_HIL_SENSORS with
/// non-finite readings or a time going backwards still makes a step (the HIL waits for its answer) but its
/// readings are refused (counted; the previous ones stay). Nothing here blocks or allocates.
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

typedef struct {
    uint32_t steps;              ///< CS_HIL_SENSORS messages taken (steps started).
    uint32_t sensors_rejected;   ///< Of those, readings refused (non-finite or time going backwards).
    uint32_t hil_other;          ///< Other messages on the HIL link, ignored.
    uint32_t ticks;              ///< cs_app_tick calls.
} cs_app_counters_t;

typedef struct {
    cs_robot_t robot;
    cs_link_t link;
    cs_scheduler_t sched;
    int rate_control;
    int rate_telemetry;
    int rate_heartbeat;
    cs_hil_hal_t hh;
    cs_hal_t robot_hal;          ///< hh's functions: what cs_robot_tick runs on.
    cs_mav_rx_t hil_rx;
    cs_mav_parser_t hil_parser;
    cs_mav_tx_t hil_tx;
    bool step_pending;           ///< A CS_HIL_SENSORS arrived and its tick has not run yet.
    uint64_t step_time_us;       ///< sim_time_us of the last CS_HIL_SENSORS.
    uint32_t step_radio_total;
    uint32_t step_can_total;
    cs_app_counters_t counters;
} cs_app_t;

/// Fills cfg with cs_robot_config_default, system id 1, no key, radio on, CAN off, timestamp base 0 and boot nonce 0:
/// the port must set link.boot_nonce (its best entropy, never 0) before cs_app_init.
void cs_app_config_default(cs_app_config_t *cfg);

/// Initialises app from cfg; io is the port's HAL whose radio_write / can_write the link uses (it must outlive app).
/// Returns CS_OK, or CS_ERR_ARGUMENT for NULL or a cfg that cs_robot_init or cs_link_init refuses.
int cs_app_init(cs_app_t *app, const cs_app_config_t *cfg, const cs_hal_t *io);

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
