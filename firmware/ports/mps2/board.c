/* clusterspace mps2 port: the board's cs_hal_t. */
#include "board.h"

#include "cs_common.h"
#include "mps2_regs.h"
#include "systick.h"

static uint64_t board_time_us(void *user) {
    (void)user;
    return mps2_time_us();
}

static void board_motors_set(void *user, float left_duty, float right_duty) {
    mps2_board_t *board = (mps2_board_t *)user;
    board->left_duty = cs_is_finite_f(left_duty) ? cs_clamp_f(left_duty, -1.0f, 1.0f) : 0.0f;
    board->right_duty = cs_is_finite_f(right_duty) ? cs_clamp_f(right_duty, -1.0f, 1.0f) : 0.0f;
}

/* CS_ERR_ARGUMENT for a NULL output, CS_ERR_STATE before the HIL link delivered sensors, else CS_OK. */
static int board_sensor_status(const mps2_board_t *board, const void *first_out, const void *second_out) {
    if (first_out == NULL || second_out == NULL) {
        return CS_ERR_ARGUMENT;
    }
    return board->sensors_valid ? CS_OK : CS_ERR_STATE;
}

static int board_encoders_read(void *user, int32_t *left_counts, int32_t *right_counts) {
    const mps2_board_t *board = (const mps2_board_t *)user;
    int status = board_sensor_status(board, left_counts, right_counts);
    if (status == CS_OK) {
        *left_counts = board->sensors.left_counts;
        *right_counts = board->sensors.right_counts;
    }
    return status;
}

static int board_gyro_read(void *user, float *rate_z_radps) {
    const mps2_board_t *board = (const mps2_board_t *)user;
    int status = board_sensor_status(board, rate_z_radps, rate_z_radps);
    if (status == CS_OK) {
        *rate_z_radps = board->sensors.gyro_z_radps;
    }
    return status;
}

static int board_compass_read(void *user, float *heading_rad) {
    const mps2_board_t *board = (const mps2_board_t *)user;
    int status = board_sensor_status(board, heading_rad, heading_rad);
    if (status == CS_OK) {
        *heading_rad = board->sensors.compass_rad;
    }
    return status;
}

static int board_uwb_read(void *user, float *x_m, float *y_m) {
    mps2_board_t *board = (mps2_board_t *)user;
    int status = board_sensor_status(board, x_m, y_m);
    if (status == CS_OK && board->sensors.uwb_fresh) {
        *x_m = board->sensors.uwb_x_m;
        *y_m = board->sensors.uwb_y_m;
        board->sensors.uwb_fresh = false;
        status = 1;
    }
    return status;
}

static int board_radio_read(void *user, uint8_t *buffer, size_t capacity) {
    mps2_board_t *board = (mps2_board_t *)user;
    return mps2_uart_read(&board->radio, buffer, capacity);
}

static int board_radio_write(void *user, const uint8_t *bytes, size_t length) {
    mps2_board_t *board = (mps2_board_t *)user;
    int result = mps2_uart_write(&board->radio, bytes, length);
    return (result == CS_ERR_CAPACITY) ? 0 : result;
}

static int board_can_read(void *user, cs_canfd_frame_t *frame) {
    (void)user;
    return (frame == NULL) ? CS_ERR_ARGUMENT : 0;
}

static int board_can_write(void *user, const cs_canfd_frame_t *frame) {
    (void)user;
    return (frame == NULL) ? CS_ERR_ARGUMENT : CS_ERR_STATE;
}

int mps2_board_init(mps2_board_t *board) {
    int result = CS_ERR_ARGUMENT;
    if (board != NULL) {
        board->sensors = (mps2_sensors_t){0};
        board->sensors_valid = false;
        board->left_duty = 0.0f;
        board->right_duty = 0.0f;
        result = mps2_uart_init(&board->radio, MPS2_UART0_BASE, MPS2_UART_BAUD_DIVISOR);
        if (result == CS_OK) {
            result = mps2_uart_init(&board->hil, MPS2_UART1_BASE, MPS2_UART_BAUD_DIVISOR);
        }
    }
    return result;
}

int mps2_board_fill_hal(mps2_board_t *board, cs_hal_t *hal) {
    if (board == NULL || hal == NULL) {
        return CS_ERR_ARGUMENT;
    }
    *hal = (cs_hal_t){
        .user = board,
        .time_us = board_time_us,
        .motors_set = board_motors_set,
        .encoders_read = board_encoders_read,
        .gyro_read = board_gyro_read,
        .compass_read = board_compass_read,
        .uwb_read = board_uwb_read,
        .radio_read = board_radio_read,
        .radio_write = board_radio_write,
        .can_read = board_can_read,
        .can_write = board_can_write,
    };
    return CS_OK;
}

int mps2_board_set_sensors(mps2_board_t *board, const mps2_sensors_t *sensors) {
    if (board == NULL || sensors == NULL) {
        return CS_ERR_ARGUMENT;
    }
    if (!cs_is_finite_f(sensors->gyro_z_radps) || !cs_is_finite_f(sensors->compass_rad) ||
        !cs_is_finite_f(sensors->uwb_x_m) || !cs_is_finite_f(sensors->uwb_y_m)) {
        return CS_ERR_ARGUMENT;
    }
    board->sensors = *sensors;
    board->sensors_valid = true;
    return CS_OK;
}

int mps2_board_poll(mps2_board_t *board) {
    if (board == NULL) {
        return CS_ERR_ARGUMENT;
    }
    (void)mps2_uart_poll(&board->radio); /* fails only for NULL */
    (void)mps2_uart_poll(&board->hil);   /* fails only for NULL */
    return CS_OK;
}

void mps2_board_wait_input(const mps2_board_t *board) {
    if (board != NULL) {
        uint32_t primask = mps2_irq_save();
        if (mps2_uart_rx_available(&board->radio) == 0u && mps2_uart_rx_available(&board->hil) == 0u) {
            mps2_sleep_masked();
        }
        mps2_irq_restore(primask);
    }
}
