/* clusterspace mps2 port: CMSDK APB UART driver. */
#include "uart.h"

#include "cs_common.h"
#include "mps2_regs.h"

#define UART_REG(uart, offset) MPS2_REG32((uart)->base + (offset))
#define UART_BAUD_DIVISOR_MIN 16u

static int uart_base_valid(uintptr_t base) {
    return base == MPS2_UART0_BASE || base == MPS2_UART1_BASE || base == MPS2_UART2_BASE;
}

int mps2_uart_init(mps2_uart_t *uart, uintptr_t base, uint32_t baud_divisor) {
    int result = CS_ERR_ARGUMENT;
    if (uart != NULL && uart_base_valid(base) && baud_divisor >= UART_BAUD_DIVISOR_MIN) {
        uart->base = base;
        uart->tx_head = 0u;
        uart->tx_count = 0u;
        uart->rx_bytes = 0u;
        uart->tx_bytes = 0u;
        uart->rx_overruns = 0u;
        uart->tx_dropped_bytes = 0u;
        UART_REG(uart, MPS2_UART_CTRL) = 0u;
        UART_REG(uart, MPS2_UART_BAUDDIV) = baud_divisor;
        UART_REG(uart, MPS2_UART_STATE) = MPS2_UART_STATE_TXOVERRUN | MPS2_UART_STATE_RXOVERRUN;
        UART_REG(uart, MPS2_UART_CTRL) = MPS2_UART_CTRL_TXEN | MPS2_UART_CTRL_RXEN;
        (void)UART_REG(uart, MPS2_UART_DATA);
        result = CS_OK;
    }
    return result;
}

int mps2_uart_read(mps2_uart_t *uart, uint8_t *buffer, size_t capacity) {
    if (uart == NULL || (buffer == NULL && capacity > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    size_t count = 0u;
    size_t limit = capacity < MPS2_UART_READ_BURST_MAX ? capacity : MPS2_UART_READ_BURST_MAX;
    while (count < limit && (UART_REG(uart, MPS2_UART_STATE) & MPS2_UART_STATE_RXFULL) != 0u) {
        buffer[count] = (uint8_t)(UART_REG(uart, MPS2_UART_DATA) & 0xFFu);
        count++;
    }
    uart->rx_bytes += (uint32_t)count;
    return (int)count;
}

int mps2_uart_poll(mps2_uart_t *uart) {
    if (uart == NULL) {
        return CS_ERR_ARGUMENT;
    }
    uint32_t state = UART_REG(uart, MPS2_UART_STATE);
    if ((state & MPS2_UART_STATE_RXOVERRUN) != 0u) {
        uart->rx_overruns++;
    }
    if ((state & (MPS2_UART_STATE_RXOVERRUN | MPS2_UART_STATE_TXOVERRUN)) != 0u) {
        UART_REG(uart, MPS2_UART_STATE) = state & (MPS2_UART_STATE_RXOVERRUN | MPS2_UART_STATE_TXOVERRUN);
    }
    uint32_t sent = 0u;
    while (uart->tx_count > 0u && sent < MPS2_UART_TX_QUEUE_BYTES &&
           (UART_REG(uart, MPS2_UART_STATE) & MPS2_UART_STATE_TXFULL) == 0u) {
        UART_REG(uart, MPS2_UART_DATA) = uart->tx_queue[uart->tx_head];
        uart->tx_head = (uart->tx_head + 1u) % MPS2_UART_TX_QUEUE_BYTES;
        uart->tx_count--;
        sent++;
    }
    uart->tx_bytes += sent;
    return (int)uart->tx_count;
}

size_t mps2_uart_tx_free(const mps2_uart_t *uart) {
    return (uart != NULL) ? (size_t)(MPS2_UART_TX_QUEUE_BYTES - uart->tx_count) : 0u;
}

int mps2_uart_write(mps2_uart_t *uart, const uint8_t *bytes, size_t length) {
    if (uart == NULL || (bytes == NULL && length > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    if (length > mps2_uart_tx_free(uart)) {
        uart->tx_dropped_bytes += (uint32_t)length;
        return CS_ERR_CAPACITY;
    }
    uint32_t tail = (uart->tx_head + uart->tx_count) % MPS2_UART_TX_QUEUE_BYTES;
    for (size_t index = 0u; index < length; index++) {
        uart->tx_queue[tail] = bytes[index];
        tail = (tail + 1u) % MPS2_UART_TX_QUEUE_BYTES;
    }
    uart->tx_count += (uint32_t)length;
    (void)mps2_uart_poll(uart);
    return (int)length;
}
