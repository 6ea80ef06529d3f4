/// clusterspace firmware: pose estimator (x, y, heading) from wheel encoders, gyro, compass and UWB position fixes.
///
/// Method: an extended Kalman filter on the 3 states (x_m, y_m, heading_rad). Predict with the forward speed from the
/// encoders and the turn rate from the gyro (or the encoders when the gyro fails); update with UWB fixes (x, y) and
/// compass headings, each behind a chi-square innovation gate.
/// Why an EKF rather than a complementary filter: the outlier gate must know how uncertain the prediction is. During
/// a UWB dropout the dead-reckoned position grows less certain, and the covariance widens the gate by exactly that,
/// so the first good fix after a dropout is accepted while a wild fix after a short gap is refused; a complementary
/// filter has fixed gains and a fixed gate and gets one of the two wrong. The EKF also makes heading observable from
/// successive UWB fixes while driving (through the x-heading covariance) when the compass is disturbed. 3x3 matrices
/// cost a few hundred flops per tick on a Cortex-M4F. A gyro bias is not estimated: the compass updates bound the
/// heading drift it causes.
/// Degraded mode: with no accepted UWB fix for fix_timeout_s the estimator is flagged degraded (it keeps dead
/// reckoning) and its position variance is raised to initial_sigma_m^2, so the gate reopens and a robot whose
/// estimate drifted or which was moved re-acquires its fixes; the next accepted fix clears the flag.
/// The estimator starts degraded (no fix yet). Nothing here blocks or allocates; all loops are over 3 states.
#ifndef CS_ESTIMATOR_H
#define CS_ESTIMATOR_H

#include "cs_common.h"

typedef struct {
    float sigma_speed_mps;     ///< Position random-walk density: x and y variances grow by sigma^2 per s, > 0.
    float sigma_turn_radps;    ///< Heading random-walk density: heading variance grows by sigma^2 per s, > 0.
    float sigma_uwb_m;         ///< Standard deviation of one UWB fix per axis, > 0.
    float sigma_compass_rad;   ///< Standard deviation of one compass reading, > 0.
    float gate_uwb_chi2;       ///< Largest accepted Mahalanobis distance squared of a fix (2 dof), > 0.
    float gate_compass_chi2;   ///< The same for a compass reading (1 dof), > 0.
    float fix_timeout_s;       ///< No accepted UWB fix for this long: degraded, > 0.
    float initial_sigma_m;     ///< Position standard deviation at start and after degrading, > 0.
    float initial_sigma_rad;   ///< Heading standard deviation at start, > 0.
} cs_estimator_config_t;

typedef struct {
    cs_estimator_config_t cfg;
    float x_m;
    float y_m;
    float heading_rad;          ///< Wrapped to (-pi, pi].
    float p[3][3];              ///< Covariance of (x, y, heading).
    float since_fix_s;          ///< Time since the last accepted UWB fix (or since init).
    bool degraded;
    uint32_t uwb_accepted;
    uint32_t uwb_rejected;
    uint32_t compass_accepted;
    uint32_t compass_rejected;
} cs_estimator_t;

/// Checks cfg: every field finite and > 0. Returns CS_OK or CS_ERR_ARGUMENT (also for NULL).
int cs_estimator_config_check(const cs_estimator_config_t *cfg);

/// Starts est at the pose (x_m, y_m, heading_rad) with the initial standard deviations of cfg, degraded, counters
/// zero. Returns CS_OK or CS_ERR_ARGUMENT (est untouched) for NULL, a bad cfg or a non-finite pose.
int cs_estimator_init(cs_estimator_t *est, const cs_estimator_config_t *cfg, float x_m, float y_m, float heading_rad);

/// Replaces the noise and gate settings of a running estimator, keeping its state. CS_OK or CS_ERR_ARGUMENT.
int cs_estimator_configure(cs_estimator_t *est, const cs_estimator_config_t *cfg);

/// Dead-reckons over dt_s seconds with forward speed v_mps and turn rate omega_radps (midpoint heading), grows
/// the covariance and the time since the last fix, and sets the degraded flag when that time passes
/// fix_timeout_s. Returns CS_OK, or CS_ERR_ARGUMENT (nothing changed) for NULL, non-finite input or dt_s <= 0.
int cs_estimator_predict(cs_estimator_t *est, float v_mps, float omega_radps, float dt_s);

/// Offers a UWB position fix. Returns 1 when accepted (state corrected, degraded cleared), 0 when refused by the
/// innovation gate (state unchanged, uwb_rejected counted), or CS_ERR_ARGUMENT for NULL or a non-finite fix.
int cs_estimator_update_uwb(cs_estimator_t *est, float x_m, float y_m);

/// Offers a compass heading (rad, counter-clockwise from +x); the innovation is wrapped to (-pi, pi]. Returns 1 when
/// accepted, 0 when refused by the gate, or CS_ERR_ARGUMENT for NULL or a non-finite heading.
int cs_estimator_update_compass(cs_estimator_t *est, float heading_rad);

#endif
