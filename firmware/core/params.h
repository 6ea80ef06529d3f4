/// clusterspace firmware: the fixed table of named, range-checked float parameters (gains, limits, timeouts).
///
/// The table (names, units, ranges, defaults) is constant data in params.c; a cs_params_t holds one robot's values.
/// Names are at most CS_PARAM_NAME_MAX (16) characters, as MAVLink PARAM_VALUE's param_id wants: a name of exactly
/// 16 characters has no terminating NUL there, so lookups read at most 16 characters. The link module serves this
/// table through PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET / PARAM_VALUE (type MAV_PARAM_TYPE_REAL32);
/// the robot module re-applies the values to its controllers after every accepted set (cs_robot_param_set).
/// A set is refused, changing nothing, when the value is not finite or outside [min, max]. Nothing here blocks or
/// allocates.
#ifndef CS_PARAMS_H
#define CS_PARAMS_H

#include "cs_common.h"

#define CS_PARAM_NAME_MAX 16u

/// Parameter ids: the index of each entry in the table (stable: the link reports them as param_index).
typedef enum {
    CS_PARAM_WHL_KP = 0,     ///< WHL_KP: wheel PI(D) proportional gain, duty per rad/s.
    CS_PARAM_WHL_KI,         ///< WHL_KI: integral gain, duty per rad.
    CS_PARAM_WHL_KD,         ///< WHL_KD: derivative gain (on measurement), duty per rad/s^2.
    CS_PARAM_WHL_I_MAX,      ///< WHL_I_MAX: integrator bound, duty.
    CS_PARAM_WHL_FILT_S,     ///< WHL_FILT_S: wheel speed low-pass time constant, s.
    CS_PARAM_VT_HEAD_KP,     ///< VT_HEAD_KP: heading loop gain, rad/s per rad.
    CS_PARAM_VT_V_MAX,       ///< VT_V_MAX: forward speed limit, m/s.
    CS_PARAM_VT_W_MAX,       ///< VT_W_MAX: turn rate limit, rad/s.
    CS_PARAM_VT_HOLD_MPS,    ///< VT_HOLD_MPS: commands slower than this hold the heading, m/s.
    CS_PARAM_CMD_MAX_MPS,    ///< CMD_MAX_MPS: commanded (xdot, ydot) magnitude limit, m/s.
    CS_PARAM_AV_K,           ///< AV_K: avoidance gain k, m^2/s.
    CS_PARAM_AV_GRAD_MAX,    ///< AV_GRAD_MAX: avoidance gradient saturation, 1/m.
    CS_PARAM_AV_R_DETECT,    ///< AV_R_DETECT: default detection radius R, m.
    CS_PARAM_AV_R_AVOID,     ///< AV_R_AVOID: default avoidance radius r, m (kept below AV_R_DETECT).
    CS_PARAM_EST_SIG_V,      ///< EST_SIG_V: position random-walk density, m/s per sqrt(s).
    CS_PARAM_EST_SIG_W,      ///< EST_SIG_W: heading random-walk density, rad/s per sqrt(s).
    CS_PARAM_EST_SIG_UWB,    ///< EST_SIG_UWB: UWB fix standard deviation, m.
    CS_PARAM_EST_SIG_CMP,    ///< EST_SIG_CMP: compass standard deviation, rad.
    CS_PARAM_EST_GATE_UWB,   ///< EST_GATE_UWB: UWB innovation gate, chi-square with 2 dof.
    CS_PARAM_EST_GATE_CMP,   ///< EST_GATE_CMP: compass innovation gate, chi-square with 1 dof.
    CS_PARAM_EST_FIX_TMO,    ///< EST_FIX_TMO: no accepted fix for this long: degraded, s.
    CS_PARAM_WD_TIMEOUT,     ///< WD_TIMEOUT: command watchdog, s (motors to zero and failsafe after it), at most 1.
    CS_PARAM_TELEM_HZ,       ///< TELEM_HZ: CS_ROBOT_STATE rate, Hz; the period is rounded to whole control ticks.
    CS_PARAM_CMD_MAX_AGE,    ///< CMD_MAX_AGE: velocity commands older than this (station time) are stale, s.
    CS_PARAM_LSTAT_PERIOD,   ///< LSTAT_PERIOD: CS_LINK_STATUS with every this-many-th heartbeat (1 Hz), s, rounded.
    CS_PARAM_COUNT
} cs_param_id_t;

typedef struct {
    const char *name;      ///< At most CS_PARAM_NAME_MAX characters.
    float min;
    float max;
    float default_value;
} cs_param_def_t;

typedef struct {
    float values[CS_PARAM_COUNT];
} cs_params_t;

/// Sets every value to its default.
void cs_params_init(cs_params_t *params);

/// The definition of parameter index, or NULL when index >= CS_PARAM_COUNT.
const cs_param_def_t *cs_params_def(size_t index);

/// Finds a parameter by name, reading at most CS_PARAM_NAME_MAX characters of name (it need not be NUL-terminated
/// when it has all 16). Returns its index (>= 0) or CS_ERR_NOT_FOUND (also for NULL).
int cs_params_find(const char *name);

/// Writes the value of parameter index to *value. Returns CS_OK, or CS_ERR_NOT_FOUND for a bad index,
/// CS_ERR_ARGUMENT for NULL.
int cs_params_get(const cs_params_t *params, size_t index, float *value);

/// Sets parameter index to value. Returns CS_OK; CS_ERR_NOT_FOUND for a bad index; CS_ERR_ARGUMENT (nothing
/// changed) for NULL, a non-finite value or one outside [min, max]; CS_ERR_REJECTED (nothing changed) when the
/// value would break a rule between parameters (AV_R_AVOID must stay below AV_R_DETECT).
int cs_params_set(cs_params_t *params, size_t index, float value);

/// The value of parameter id, without checks (id must be below CS_PARAM_COUNT).
static inline float cs_param(const cs_params_t *params, cs_param_id_t id) {
    return params->values[id];
}

#endif
