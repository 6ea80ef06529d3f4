/// clusterspace firmware: per-wheel speed controller, from cumulative encoder counts to a motor duty in [-1, 1].
///
/// One cs_wheel_pid_t per wheel. Each control period the caller first measures (cs_wheel_pid_measure: the encoder
/// count delta, wrap-around safe, becomes a low-pass filtered wheel speed in rad/s), then controls
/// (cs_wheel_pid_update: duty = feed-forward ref / max speed + PI(D) on the speed error).
/// Numerics follow PX4's src/lib/pid: the derivative acts on the measurement (no kick on reference steps), dt is
/// guarded, a new integrator value is kept only when finite and is then clamped, and the integrator does not grow
/// while the output is saturated in the direction of the error (anti-windup driven by output saturation).
/// Nothing here blocks or allocates.
#ifndef CS_WHEEL_PID_H
#define CS_WHEEL_PID_H

#include "cs_common.h"

/// Longest control period accepted, in seconds. Longer gaps mean a stalled loop: the update is refused.
#define CS_WHEEL_PID_MAX_DT_S 0.5f

typedef struct {
    float kp;                  ///< Duty per rad/s of speed error, >= 0.
    float ki;                  ///< Duty per rad of integrated speed error (duty per rad/s per s), >= 0.
    float kd;                  ///< Duty per rad/s^2, applied to the measured speed's rate of change, >= 0.
    float max_speed_radps;     ///< Wheel speed at duty 1 (the feed-forward scale), > 0.
    float counts_per_rev;      ///< Encoder counts per wheel revolution, > 0.
    float filter_tau_s;        ///< Time constant of the speed low-pass filter, >= 0; 0 means no filtering.
    float integrator_limit;    ///< Bound on |integrator term| in duty, in [0, 1]; 0 disables the integrator.
} cs_wheel_pid_config_t;

typedef struct {
    cs_wheel_pid_config_t cfg;
    int32_t last_counts;       ///< Encoder counts at the previous measurement.
    bool have_counts;          ///< False until the first measurement (which only records the counts).
    float speed_radps;         ///< Filtered measured wheel speed.
    float prev_speed_radps;    ///< Filtered speed at the previous update, for the derivative.
    bool have_prev_speed;      ///< False until the first update after a reset.
    float integrator;          ///< Integrator term, in duty.
    float duty;                ///< Last output, in [-1, 1].
    bool saturated;            ///< True when the last unclamped output was beyond [-1, 1].
} cs_wheel_pid_t;

/// Checks cfg: every field finite and within the ranges documented on cs_wheel_pid_config_t.
/// Returns CS_OK or CS_ERR_ARGUMENT (also for NULL).
int cs_wheel_pid_config_check(const cs_wheel_pid_config_t *cfg);

/// Initialises pid with a copy of cfg and resets it. Returns CS_OK, or CS_ERR_ARGUMENT (pid untouched) when a
/// pointer is NULL or cfg fails cs_wheel_pid_config_check.
int cs_wheel_pid_init(cs_wheel_pid_t *pid, const cs_wheel_pid_config_t *cfg);

/// Replaces the gains and limits of a running controller, keeping its measurement and clamping its integrator to
/// the new limit. Returns CS_OK or CS_ERR_ARGUMENT (nothing changed).
int cs_wheel_pid_configure(cs_wheel_pid_t *pid, const cs_wheel_pid_config_t *cfg);

/// Zeroes the integrator, the output and the derivative history; keeps the encoder history and the measured speed,
/// so measuring continues without a jump. Call it when the motors are forced to zero (failsafe).
void cs_wheel_pid_reset(cs_wheel_pid_t *pid);

/// Takes the wheel's cumulative encoder counts (an int32 that may wrap around) after dt_s seconds and updates the
/// filtered speed in rad/s, which it also writes to *speed_radps when that is not NULL. The first call only records
/// the counts (speed stays 0). Returns CS_OK, or CS_ERR_ARGUMENT when pid is NULL or dt_s is not in
/// (0, CS_WHEEL_PID_MAX_DT_S]: then only the counts are recorded, so the next good period measures from here.
int cs_wheel_pid_measure(cs_wheel_pid_t *pid, int32_t counts, float dt_s, float *speed_radps);

/// Computes the duty for reference speed ref_radps from the latest measured speed, over dt_s seconds, and stores it
/// in pid->duty (also written to *duty when not NULL). The reference is clamped to +-max_speed_radps.
/// Returns CS_OK, or CS_ERR_ARGUMENT when pid is NULL, ref_radps is not finite or dt_s is not in
/// (0, CS_WHEEL_PID_MAX_DT_S]; then the state is unchanged and *duty gets the previous duty.
int cs_wheel_pid_update(cs_wheel_pid_t *pid, float ref_radps, float dt_s, float *duty);

/// Signed count difference now - before, correct across int32 wrap-around for |difference| < 2^31.
int32_t cs_encoder_delta(int32_t now_counts, int32_t before_counts);

#endif
