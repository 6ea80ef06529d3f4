/// clusterspace hardware abstraction layer: the only door from the core modules to hardware or the OS.
///
/// A port (firmware/ports/host, firmware/ports/mps2) fills one cs_hal_t with its functions and a user pointer to
/// its own context; core code calls only these. Several robots can run in one process (each its own cs_hal_t),
/// and unit tests supply a small simulated HAL of their own. No function here blocks or allocates.
#ifndef CS_HAL_H
#define CS_HAL_H

#include <stddef.h>
#include <stdint.h>

#define CS_CANFD_MAX_DATA 64u
#define CS_CAN_EFF_FLAG 0x80000000u  ///< 29-bit identifier, as in Linux <linux/can.h>.
#define CS_CANFD_BRS 0x01u           ///< Bit-rate switch, as in Linux.
#define CS_CANFD_FDF 0x04u           ///< FD frame, as in Linux.

/// One CAN (FD) frame, laid out byte for byte as Linux `struct canfd_frame` (72 bytes).
typedef struct {
    uint32_t can_id;  ///< Identifier with CS_CAN_EFF_FLAG for 29-bit ids.
    uint8_t len;      ///< Data length in bytes: 0..8, 12, 16, 20, 24, 32, 48 or 64.
    uint8_t flags;    ///< CS_CANFD_BRS, CS_CANFD_FDF.
    uint8_t res0;
    uint8_t res1;
    uint8_t data[CS_CANFD_MAX_DATA];
} cs_canfd_frame_t;

typedef struct {
    void *user;  ///< The port's context, passed back to every function.

    /// Monotonic time in microseconds since start. In HIL lockstep it is the simulated time.
    uint64_t (*time_us)(void *user);
    /// Sets the motor duty cycles, each in [-1, 1] (positive drives the robot forward). Values are clamped.
    void (*motors_set)(void *user, float left_duty, float right_duty);
    /// Reads the cumulative encoder counts of both wheels (they wrap as int32). Returns CS_OK or a negative code.
    int (*encoders_read)(void *user, int32_t *left_counts, int32_t *right_counts);
    /// Reads the gyro's z rate in rad/s (counter-clockwise positive). Returns CS_OK or a negative code.
    int (*gyro_read)(void *user, float *rate_z_radps);
    /// Reads the compass heading in rad, counter-clockwise from +x (east). Returns CS_OK or a negative code.
    int (*compass_read)(void *user, float *heading_rad);
    /// Takes the newest UWB position fix, in metres, global frame. Returns 1 for a new fix, 0 for none, < 0 on error.
    int (*uwb_read)(void *user, float *x_m, float *y_m);
    /// Reads up to capacity received radio bytes without waiting. Returns the count (>= 0) or a negative code.
    int (*radio_read)(void *user, uint8_t *buffer, size_t capacity);
    /// Queues bytes for the radio without waiting. Returns the count accepted (>= 0) or a negative code.
    int (*radio_write)(void *user, const uint8_t *bytes, size_t length);
    /// Takes one received CAN frame without waiting. Returns 1 for a frame, 0 for none, < 0 on error.
    int (*can_read)(void *user, cs_canfd_frame_t *frame);
    /// Queues one CAN frame without waiting. Returns 1 when queued, 0 when the queue is full, < 0 on error.
    int (*can_write)(void *user, const cs_canfd_frame_t *frame);
} cs_hal_t;

#endif
