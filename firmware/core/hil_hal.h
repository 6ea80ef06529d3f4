/// clusterspace firmware: a cs_hal_t fed by HIL lockstep sensor messages (CS_HIL_SENSORS) and recording the motor
/// duties for the answer (CS_HIL_ACTUATORS). Pure: no I/O, so the host and mps2 ports share it.
///
/// Time is the sim_time_us of the last sensor message (or, without a HIL, whatever the port sets with
/// cs_hil_hal_set_time). Until the first sensor message arrives every sensor read fails with CS_ERR_STATE, so the
/// robot raises its sensor-fault flag and holds the motors at zero. Each UWB fix is handed out once. The radio and
/// CAN functions of the filled cs_hal_t are NULL: the link uses the port's. Nothing here blocks or allocates.
#ifndef CS_HIL_HAL_H
#define CS_HIL_HAL_H

#include "cs_common.h"
#include "hal.h"

/// One step's sensor readings (the fields of CS_HIL_SENSORS).
typedef struct {
    uint64_t sim_time_us;
    int32_t encoder_left_counts;
    int32_t encoder_right_counts;
    float gyro_z_radps;
    float compass_heading_rad;
    float uwb_x_m;
    float uwb_y_m;
    bool uwb_valid;
} cs_hil_sensors_t;

typedef struct {
    uint64_t time_us;
    cs_hil_sensors_t sensors;
    bool have_sensors;     ///< A sensor message has arrived.
    bool uwb_fresh;        ///< The fix of the last message has not been read yet.
    float left_duty;       ///< Last motor command, clamped to [-1, 1].
    float right_duty;
    uint32_t motor_sets;   ///< motors_set calls so far (wraps).
    uint32_t rejected;     ///< Sensor messages refused (non-finite values or time going backwards).
} cs_hil_hal_t;

/// Starts hh with time 0, no sensor data, motors at zero.
void cs_hil_hal_init(cs_hil_hal_t *hh);

/// Fills hal with hh's functions (time, motors, encoders, gyro, compass, UWB) and hh as their user pointer; the
/// radio and CAN functions are set to NULL. Returns CS_OK or CS_ERR_ARGUMENT for NULL.
int cs_hil_hal_fill(cs_hil_hal_t *hh, cs_hal_t *hal);

/// Takes one step's readings: time becomes sensors->sim_time_us and later reads return these values.
/// Returns CS_OK, or CS_ERR_ARGUMENT (nothing changed, counted in rejected) for NULL, a non-finite float or a
/// sim_time_us below the present time.
int cs_hil_hal_set_sensors(cs_hil_hal_t *hh, const cs_hil_sensors_t *sensors);

/// Sets the time without sensor data (wall-clock mode of a port without HIL). Time never goes backwards: a smaller
/// value is ignored. Does nothing for NULL.
void cs_hil_hal_set_time(cs_hil_hal_t *hh, uint64_t now_us);

#endif
