/// clusterspace HIL native core: the sensors of hil/model/sensors.py (Sensors, the reference model and its
/// documentation) in C: encoders, gyro, compass and UWB fixes with their latency, sampled from the world's state.
///
/// When a sensor is due and every random number come from the Python side, planned ahead by
/// hil.model.sensors.SensorNoise, the same object the reference draws through: numpy's schedules and numpy's draws
/// in the reference's order, handed in per poll with hil_sensors_plan (so the readings are the reference's, bit for
/// bit). A poll takes the next planned entry; polling with none planned is CS_ERR_STATE. Fixes wait in a table of
/// HIL_SENSORS_MAX_PENDING entries until their latency has passed.
#ifndef HIL_SENSORS_MODEL_H
#define HIL_SENSORS_MODEL_H

#include "hil_native.h"

#define HIL_SENSORS_MAX_ROBOTS 256
#define HIL_SENSORS_MAX_PENDING 4096      ///< UWB fixes measured and not yet available
#define HIL_SENSORS_FIX_FIELDS 6          ///< t_s, t_avail_s, tag (robot index, -1 the target), x_m, y_m, outlier
#define HIL_SENSORS_COUNTER_FIELDS 3      ///< uwb_fixes, uwb_dropouts, uwb_outliers
/// A poll's due sensors (hil_sensors_plan's flags).
#define HIL_SENSORS_DUE_ENCODER 0x01u
#define HIL_SENSORS_DUE_GYRO 0x02u
#define HIL_SENSORS_DUE_COMPASS 0x04u     ///< with noise when the compass's noise_std_rad > 0
#define HIL_SENSORS_DUE_UWB 0x08u

typedef struct {
    int robots;                       ///< 1..HIL_SENSORS_MAX_ROBOTS
    int has_target;                   ///< 1: the target carries a UWB tag (the last tag)
    int plan_polls;                   ///< polls hil_sensors_plan may queue ahead, >= 1
    int encoder_counts_per_rev;       ///< EncoderConfig.counts_per_rev
    int world_counts_per_rev;         ///< the world's encoder_counts_per_wheel_rev
    double gyro_walk_radps_per_sqrt_s;
    double gyro_noise_std_radps;
    double compass_offset_rad;
    double compass_noise_std_rad;
    int64_t uwb_latency_us;           ///< round(UwbConfig.latency_s * 1e6)
    double uwb_sigma_m;
    double uwb_dropout_prob;
    double uwb_outlier_prob;
    double uwb_outlier_sigma_m;
} hil_sensors_config_t;

/// What one poll read (hil/model/sensors.py SensorFrame, as arrays). Readings of sensors not due are left as
/// they were; fixes has room for HIL_SENSORS_MAX_PENDING.
typedef struct {
    uint32_t due;                     ///< HIL_SENSORS_DUE_* bits of this poll
    int64_t *encoder_left;            ///< [robots], wrapped to int32 as a counter register reads
    int64_t *encoder_right;
    double *gyro_radps;               ///< [robots]
    double *compass_rad;              ///< [robots]
    double *fixes;                    ///< [fix_count][HIL_SENSORS_FIX_FIELDS], in measurement order
    int fix_count;
} hil_sensor_frame_t;

/// Bytes of caller memory sensors of cfg need (0 for an invalid cfg).
HIL_API size_t hil_sensors_sizeof(const hil_sensors_config_t *cfg);

/// Lays out the sensors in mem[0..size) with each robot's gyro bias at start (gyro_bias_radps[robots], drawn by
/// SensorNoise). Returns CS_OK, CS_ERR_ARGUMENT or CS_ERR_CAPACITY (size too small).
HIL_API int hil_sensors_init(void *mem, size_t size, const hil_sensors_config_t *cfg, const double *gyro_bias_radps);

/// Queues count polls: flags[i] (HIL_SENSORS_DUE_*), and the draws of the due ones in poll order: for each gyro
/// reading 2 * robots standard normals (the bias walk's, then the white noise's), for each noisy compass reading
/// robots normals of its noise, for each UWB measurement 4 per tag (dropout uniform, outlier uniform, normals x, y).
/// gyro, compass and uwb hold exactly the rows the flags ask for. Returns CS_OK, CS_ERR_ARGUMENT, CS_ERR_CAPACITY
/// (more than plan_polls would be queued; nothing is).
HIL_API int hil_sensors_plan(void *mem, int count, const uint8_t *flags, const double *gyro, const double *compass,
                             const double *uwb);

/// Polls planned entries not taken yet.
HIL_API int hil_sensors_planned(const void *mem);

/// Takes the next planned poll at t_us from the world's state: poses [robots][3] (x_m, y_m, theta_rad),
/// wheel_angle_rad and wheel_radps [robots][2] (left, right), the wheel radius and track, and the target's position
/// when it has a tag. Fills out. Returns CS_OK, CS_ERR_ARGUMENT, CS_ERR_STATE (nothing planned) or CS_ERR_CAPACITY
/// (the pending fixes table is full).
HIL_API int hil_sensors_poll(void *mem, int64_t t_us, const double *poses, const double *wheel_angle_rad,
                             const double *wheel_radps, double wheel_radius_m, double track_width_m,
                             double target_x_m, double target_y_m, hil_sensor_frame_t *out);

/// For the reference tests: hil_sensors_poll into flat arrays: encoders [robots][2], gyro [robots], compass
/// [robots], fixes [HIL_SENSORS_MAX_PENDING][HIL_SENSORS_FIX_FIELDS]. Returns the fix count, or the poll's error.
/// *due gets the poll's flags.
HIL_API int hil_sensors_poll_arrays(void *mem, int64_t t_us, const double *poses, const double *wheel_angle_rad,
                                    const double *wheel_radps, double wheel_radius_m, double track_width_m,
                                    double target_x_m, double target_y_m, int64_t *encoders, double *gyro,
                                    double *compass, double *fixes, uint32_t *due);

/// Counters into out[0..HIL_SENSORS_COUNTER_FIELDS) and the present gyro biases into bias (may be NULL).
/// Returns CS_OK or CS_ERR_ARGUMENT.
HIL_API int hil_sensors_counters(const void *mem, double *out, double *bias);

#endif
