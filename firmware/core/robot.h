/// clusterspace firmware: one robot's control composition, run once per control tick (100 Hz).
///
/// cs_robot_tick reads the sensors through the HAL, runs the pose estimator (encoders and gyro predict, compass and
/// UWB fixes update), adds the obstacle avoidance velocity -k grad V to the station's command (xdot, ydot), turns
/// that into (v, omega) and wheel speed references (velocity_track), runs the two wheel PI(D)s and sets the motors.
/// A command watchdog zeroes the motors and raises CS_ROBOT_FLAG_FAILSAFE when no valid command came for WD_TIMEOUT
/// seconds (a parameter, 0.5 s by default) or none came yet; the next valid command clears it. Inside some
/// obstacle's avoidance radius r (an emergency) the station's command is ignored and only the full repulsion drives.
/// When the encoders cannot be read the wheels cannot be controlled: that tick sets the motors to zero and raises
/// CS_ROBOT_FLAG_SENSOR_FAULT.
///
/// The link module feeds it: cs_robot_set_command (from the station's velocity messages), cs_robot_set_obstacles,
/// cs_robot_param_set / cs_robot_params (PARAM protocol); it reads cs_robot_status for telemetry. Times are the
/// HAL's microseconds (hal->time_us), the same clock for commands and ticks. The control period comes from
/// cfg.control_rate_hz, not from clock reads. Encoder counts grow when the wheel drives the robot forward.
/// All state is in cs_robot_t (under 1 KiB: 720 bytes on x86-64); nothing here blocks or allocates.
#ifndef CS_ROBOT_H
#define CS_ROBOT_H

#include "avoidance.h"
#include "cs_common.h"
#include "estimator.h"
#include "hal.h"
#include "params.h"
#include "velocity_track.h"
#include "wheel_pid.h"

/// The robot model constants (CS_WHEEL_RADIUS_M, CS_TRACK_WIDTH_M, CS_ENCODER_COUNTS_PER_WHEEL_REV,
/// CS_MAX_WHEEL_SPEED_RADPS, CS_ROBOT_BODY_RADIUS_M) and CS_CONTROL_RATE_HZ come from protocol/constants.toml, the
/// one source the HIL world uses too, through the generated cs_constants.h.
#include "cs_constants.h"

/// Status flag bits (cs_robot_status_t.flags).
#define CS_ROBOT_FLAG_FAILSAFE 0x01u      ///< Watchdog: no valid command within WD_TIMEOUT; motors at zero.
#define CS_ROBOT_FLAG_AVOID_ACTIVE 0x02u  ///< Some obstacle is within its detection radius R.
#define CS_ROBOT_FLAG_INSIDE_R 0x04u      ///< Some obstacle is within its avoidance radius r (emergency).
#define CS_ROBOT_FLAG_EST_DEGRADED 0x08u  ///< No accepted UWB fix for EST_FIX_TMO (dead reckoning only).
#define CS_ROBOT_FLAG_SENSOR_FAULT 0x10u  ///< A sensor read failed on the last tick.

typedef struct {
    float wheel_radius_m;          ///< > 0.
    float track_width_m;           ///< > 0.
    float counts_per_rev;          ///< Encoder counts per wheel revolution, > 0.
    float max_wheel_speed_radps;   ///< Wheel speed at duty 1, > 0.
    uint32_t control_rate_hz;      ///< Rate at which cs_robot_tick is called, 1..1000.
    float initial_x_m;             ///< Starting pose guess (the estimator starts uncertain and degraded).
    float initial_y_m;
    float initial_heading_rad;
} cs_robot_config_t;

typedef struct {
    uint64_t time_us;              ///< HAL time of the last tick.
    uint32_t ticks;                ///< Ticks run so far (wraps).
    float x_m;                     ///< Estimated pose.
    float y_m;
    float heading_rad;
    float v_mps;                   ///< Measured (encoders) forward speed.
    float omega_radps;             ///< Turn rate used by the estimator (gyro, or encoders when it fails).
    float v_ref_mps;               ///< Forward speed asked of the wheels.
    float omega_ref_radps;
    float wheel_left_radps;        ///< Measured wheel speeds.
    float wheel_right_radps;
    float duty_left;               ///< Motor outputs of the last tick.
    float duty_right;
    float cmd_xdot_mps;            ///< Last accepted station command (after the magnitude limit).
    float cmd_ydot_mps;
    float avoid_vx_mps;            ///< Avoidance velocity -k grad V of the last tick.
    float avoid_vy_mps;
    uint32_t flags;                ///< CS_ROBOT_FLAG_* bits.
    uint32_t uwb_accepted;
    uint32_t uwb_rejected;
    uint8_t obstacle_count;
} cs_robot_status_t;

typedef struct {
    cs_robot_config_t cfg;
    float dt_s;
    cs_params_t params;
    cs_wheel_pid_t wheel_left;
    cs_wheel_pid_t wheel_right;
    cs_estimator_t est;
    cs_velocity_track_config_t track_cfg;
    cs_avoidance_config_t avoid_cfg;
    cs_obstacle_t obstacles[CS_AVOIDANCE_MAX_OBSTACLES];
    size_t obstacle_count;
    uint64_t obstacles_us;
    float cmd_xdot_mps;
    float cmd_ydot_mps;
    uint64_t cmd_us;
    bool have_cmd;
    cs_robot_status_t status;
} cs_robot_t;

/// Fills cfg with the P3-DX-like constants above, 100 Hz, starting pose (0, 0, 0).
void cs_robot_config_default(cs_robot_config_t *cfg);

/// Initialises robot from cfg with default parameters, no command (so failsafe) and no obstacles.
/// Returns CS_OK, or CS_ERR_ARGUMENT (robot untouched) for NULL or a bad cfg.
int cs_robot_init(cs_robot_t *robot, const cs_robot_config_t *cfg);

/// Accepts the station's global velocity command (xdot_mps, ydot_mps) at HAL time now_us and feeds the watchdog.
/// A command faster than CMD_MAX_MPS is scaled down to it, keeping its direction.
/// Returns CS_OK, or CS_ERR_ARGUMENT (nothing changed, watchdog not fed) for NULL or non-finite values.
int cs_robot_set_command(cs_robot_t *robot, float xdot_mps, float ydot_mps, uint64_t now_us);

/// Forgets the velocity command, as if none had come: from the next tick the robot is in failsafe (motors at zero)
/// until the next cs_robot_set_command. Used for disarm and stop. Does nothing for NULL.
void cs_robot_clear_command(cs_robot_t *robot);

/// Replaces the obstacle list with count (0..CS_AVOIDANCE_MAX_OBSTACLES) obstacles, copied; list may be NULL when
/// count is 0. Radii of 0 take AV_R_DETECT / AV_R_AVOID. The list stays until replaced.
/// Returns CS_OK, or CS_ERR_ARGUMENT (old list kept) when count is too large or any obstacle fails cs_obstacle_check.
int cs_robot_set_obstacles(cs_robot_t *robot, const cs_obstacle_t *list, size_t count, uint64_t now_us);

/// Runs one control tick through hal (time_us, encoders_read, gyro_read, compass_read, uwb_read, motors_set must be
/// set; the radio and CAN functions are not used). Always calls motors_set exactly once (zero in failsafe or fault).
/// Returns CS_OK, or CS_ERR_ARGUMENT (nothing done) for NULL or a missing HAL function.
int cs_robot_tick(cs_robot_t *robot, const cs_hal_t *hal);

/// Copies the status of the last tick (with the current obstacle count) to *out.
void cs_robot_status(const cs_robot_t *robot, cs_robot_status_t *out);

/// The robot's parameter table, for reading (PARAM_REQUEST_LIST / PARAM_REQUEST_READ).
const cs_params_t *cs_robot_params(const cs_robot_t *robot);

/// Sets parameter index and applies it to the controllers at once. Returns CS_OK, or the error of cs_params_set
/// (nothing changed), or CS_ERR_REJECTED (nothing changed) when a new default radius would make a stored obstacle
/// invalid. A lower CMD_MAX_MPS also scales down the command in force (keeping its direction).
int cs_robot_param_set(cs_robot_t *robot, size_t index, float value);

#endif
