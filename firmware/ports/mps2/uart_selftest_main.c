/* clusterspace mps2 port: main of build/arm/uart_selftest.elf (the UART driver selftest).
 *
 * It brings up the board (UART0 radio, UART1 HIL link, SysTick time) and fills the board's cs_hal_t. The main
 * loop is the port's selftest (the robot application is build/arm/robot.elf, main.c): it greets on both UARTs, then echoes every byte back on the UART it came in on (radio bytes through the cs_hal_t,
 * HIL bytes through the board). tests/firmware/test_qemu_uart.py talks to it over QEMU's TCP serial ports. */
#include <stdint.h>

#include "board.h"
#include "cs_common.h"
#include "uart.h"

#define SELFTEST_CHUNK_BYTES 64u

static const uint8_t g_greeting[] = "clusterspace mps2 selftest\n";

/* The board lives in .bss so `make size` counts it against the RAM budget. */
static mps2_board_t g_board;

/* Each echo takes no more bytes than the transmit queue has room for, so no byte is dropped. */
static size_t echo_room(const mps2_uart_t *uart) {
    size_t room = mps2_uart_tx_free(uart);
    return room < SELFTEST_CHUNK_BYTES ? room : SELFTEST_CHUNK_BYTES;
}

static void echo_hal_radio(const cs_hal_t *hal, const mps2_uart_t *radio) {
    uint8_t chunk[SELFTEST_CHUNK_BYTES];
    int count = hal->radio_read(hal->user, chunk, echo_room(radio));
    if (count > 0) {
        (void)hal->radio_write(hal->user, chunk, (size_t)count); /* fits: count <= the queue's free room */
    }
}

static void echo_uart(mps2_uart_t *uart) {
    uint8_t chunk[SELFTEST_CHUNK_BYTES];
    int count = mps2_uart_read(uart, chunk, echo_room(uart));
    if (count > 0) {
        (void)mps2_uart_write(uart, chunk, (size_t)count); /* fits: count <= the queue's free room */
    }
}

int main(void) {
    cs_hal_t hal;
    if (mps2_board_init(&g_board) != CS_OK || mps2_board_fill_hal(&g_board, &hal) != CS_OK) {
        return 2;
    }
    (void)hal.radio_write(hal.user, g_greeting, sizeof g_greeting - 1u); /* empty queue: fits; the host checks */
    (void)mps2_uart_write(&g_board.hil, g_greeting, sizeof g_greeting - 1u); /* as above */
    for (;;) {
        echo_hal_radio(&hal, &g_board.radio);
        echo_uart(&g_board.hil);
        (void)mps2_board_poll(&g_board); /* fails only for NULL */
        mps2_board_wait_input(&g_board);
    }
}
