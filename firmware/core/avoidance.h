/// clusterspace firmware: robot-level obstacle avoidance, the paper's eq. 27-30 as docs/design.md gives them.
///
/// For each obstacle a with centre (xa, ya), shape (nu, xi) and radii R > r > 0:
///   d^2 = ((x - xa)/nu)^2 + ((y - ya)/xi)^2,   V = (min{0, (d^2 - R^2)/(d^2 - r^2)})^2,
///   for r < d < R: dV/dx = 4 (R^2 - r^2)(d^2 - R^2)(x - xa) / (nu^2 (d^2 - r^2)^3), dV/dy the same with y and xi^2.
/// That gradient points toward the obstacle, so the repulsive velocity is -k grad V. Each obstacle's gradient is
/// saturated to |grad| <= gradient_limit (it grows like (d^2 - r^2)^-3); d <= r, where the formula gives 0, is an
/// emergency: the obstacle contributes a gradient of full magnitude gradient_limit along the outward normal of its
/// ellipse (grad d^2 direction), and inside_r is flagged. Up to CS_AVOIDANCE_MAX_OBSTACLES obstacles are summed
/// (the paper's future work), and the sum is saturated again to gradient_limit.
/// Units: d, R and r are in metres when nu = xi = 1 (nu and xi are dimensionless stretch factors), the gradient in
/// 1/m, the gain k in m^2/s, so -k grad V is in m/s. Stateless: nothing here blocks, allocates or keeps state.
#ifndef CS_AVOIDANCE_H
#define CS_AVOIDANCE_H

#include "cs_common.h"
#include "cs_constants.h"

#define CS_AVOIDANCE_MAX_OBSTACLES CS_OBSTACLE_LIST_CAPACITY  ///< protocol/constants.toml [limits]
/// Accepted ranges of an obstacle's fields (cs_obstacle_check): stretch factors nu, xi in [MIN, MAX]_STRETCH (their
/// squares stay normal single-precision numbers, so d^2 is never 0/0), radii at most MAX_RADIUS_M, centre
/// coordinates within +-MAX_COORD_M.
#define CS_AVOIDANCE_MIN_STRETCH 1.0e-3f
#define CS_AVOIDANCE_MAX_STRETCH 1.0e3f
#define CS_AVOIDANCE_MAX_RADIUS_M 1.0e3f
#define CS_AVOIDANCE_MAX_COORD_M 1.0e6f

typedef struct {
    float x_m;               ///< Centre, global frame.
    float y_m;
    float nu;                ///< Stretch along x, > 0 (1 for a circle).
    float xi;                ///< Stretch along y, > 0 (1 for a circle).
    float detect_radius_m;   ///< R: outside it the obstacle has no effect. 0 means the configured default.
    float avoid_radius_m;    ///< r: at or inside it is an emergency. 0 means the configured default.
} cs_obstacle_t;

typedef struct {
    float gain_m2ps;                 ///< k, >= 0.
    float gradient_limit_per_m;      ///< Saturation of |grad V| per obstacle and of the sum, > 0.
    float default_detect_radius_m;   ///< R used when an obstacle gives 0, > default_avoid_radius_m.
    float default_avoid_radius_m;    ///< r used when an obstacle gives 0, > 0.
} cs_avoidance_config_t;

typedef struct {
    float grad_x_per_m;      ///< Summed, saturated gradient of V (points toward the obstacles).
    float grad_y_per_m;
    float vx_mps;            ///< Repulsive velocity -k grad V, global frame.
    float vy_mps;
    uint8_t active_count;    ///< Obstacles with d < R (the emergency ones included).
    bool active;             ///< Some obstacle has d < R.
    bool inside_r;           ///< Some obstacle has d <= r (emergency).
} cs_avoidance_out_t;

/// Checks cfg: finite fields with k >= 0, gradient_limit > 0 and default R > default r > 0.
/// Returns CS_OK or CS_ERR_ARGUMENT (also for NULL).
int cs_avoidance_config_check(const cs_avoidance_config_t *cfg);

/// Checks one obstacle against cfg: finite centre within +-CS_AVOIDANCE_MAX_COORD_M, nu and xi in
/// [CS_AVOIDANCE_MIN_STRETCH, CS_AVOIDANCE_MAX_STRETCH], radii in [0, CS_AVOIDANCE_MAX_RADIUS_M], and the effective
/// R > r > 0 (a radius of 0 takes the configured default). Returns CS_OK or CS_ERR_ARGUMENT (also for NULL).
int cs_obstacle_check(const cs_avoidance_config_t *cfg, const cs_obstacle_t *obstacle);

/// Computes the avoidance output for a robot at (x_m, y_m) and count obstacles (0..CS_AVOIDANCE_MAX_OBSTACLES;
/// obstacles may be NULL when count is 0). Returns the number of active obstacles (>= 0), or CS_ERR_ARGUMENT when
/// a pointer is NULL, cfg or an obstacle fails its check, the position is not finite or count is too large; then out
/// is all zeros.
int cs_avoidance_compute(const cs_avoidance_config_t *cfg, float x_m, float y_m, const cs_obstacle_t *obstacles,
                         size_t count, cs_avoidance_out_t *out);

#endif
