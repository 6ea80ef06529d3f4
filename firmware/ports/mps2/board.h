/// clusterspace mps2 port: the robot board on `mps2-an386` and its cs_hal_t.
///
/// UART0 carries the radio-modem byte stream, UART1 the HIL link (QEMU: the first and second `-serial`; main.c may move
/// either to semihosting FIFOs in HIL runs and replaces radio_write then), SysTick gives time. The board has no CAN
/// controller and no sensors of its own: until the HIL link supplies sensor data (mps2_board_set_sensors()), the sensor
/// reads return CS_ERR_STATE; motor duties are kept for the HIL link to send.
#ifndef MPS2_BOARD_H
#define MPS2_BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"
#include "uart.h"

#define MPS2_UART_BAUD_DIVISOR 217u  ///< 25 MHz / 115200 baud (QEMU does not pace bytes; real boards would).

/// Sensor values as the HIL link last delivered them.
typedef struct {
    int32_t left_counts;
    int32_t right_counts;
    float gyro_z_radps;
    float compass_rad;
    float uwb_x_m;
    float uwb_y_m;
    bool uwb_fresh;  ///< A UWB fix not yet taken by uwb_read.
} mps2_sensors_t;

typedef struct {
    mps2_uart_t radio;  ///< UART0.
    mps2_uart_t hil;    ///< UART1.
    mps2_sensors_t sensors;
    bool sensors_valid;  ///< False until the first mps2_board_set_sensors().
    float left_duty;     ///< Last motor command, in [-1, 1].
    float right_duty;
} mps2_board_t;

/// Sets up both UARTs and the board state (motors at zero, no sensor data). Returns CS_OK, or CS_ERR_ARGUMENT for
/// a NULL board.
int mps2_board_init(mps2_board_t *board);

/// Fills hal with this port's functions and board as their user pointer. Returns CS_OK, or CS_ERR_ARGUMENT when a
/// pointer is NULL.
int mps2_board_fill_hal(mps2_board_t *board, cs_hal_t *hal);

/// Stores the sensor values the HIL link delivered; later sensor reads return them. Returns CS_OK, or
/// CS_ERR_ARGUMENT when a pointer is NULL or a float is not finite (then nothing changes).
int mps2_board_set_sensors(mps2_board_t *board, const mps2_sensors_t *sensors);

/// Counts and clears the overrun flags of both UARTs and restarts their transmitters (their interrupts move the
/// bytes otherwise; calling it now and then suffices). Returns CS_OK or CS_ERR_ARGUMENT for a NULL board.
int mps2_board_poll(mps2_board_t *board);

/// Sleeps (WFI) until the next interrupt unless either UART already holds received bytes; returns at once then,
/// and for a NULL board. The interrupt's handler has run when it returns.
void mps2_board_wait_input(const mps2_board_t *board);

#endif
