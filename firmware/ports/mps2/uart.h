/// clusterspace mps2 port: CMSDK APB UART driver, polled, with a fixed-size transmit queue.
///
/// The CMSDK UART holds one byte each way. Reads take the received bytes the hardware holds right now; writes copy
/// into the queue (MPS2_UART_TX_QUEUE_BYTES) and mps2_uart_poll() moves queued bytes into the hardware whenever it
/// has room, so neither ever waits. No function allocates or blocks.
#ifndef MPS2_UART_H
#define MPS2_UART_H

#include <stddef.h>
#include <stdint.h>

#define MPS2_UART_TX_QUEUE_BYTES 512u
#define MPS2_UART_READ_BURST_MAX 64u  ///< At most this many bytes per mps2_uart_read() call.

typedef struct {
    uintptr_t base;
    uint8_t tx_queue[MPS2_UART_TX_QUEUE_BYTES];
    uint32_t tx_head;  ///< Index of the next byte to send.
    uint32_t tx_count;
    uint32_t rx_bytes;          ///< Bytes received since init.
    uint32_t tx_bytes;          ///< Bytes handed to the hardware since init.
    uint32_t rx_overruns;       ///< Times the hardware reported a lost received byte.
    uint32_t tx_dropped_bytes;  ///< Bytes refused because the queue was full.
} mps2_uart_t;

/// Sets up the UART at base (MPS2_UART0_BASE ...) with the baud divisor (system clock / baud, >= 16), enables its
/// transmitter and receiver without interrupts, and reads DATA once (QEMU 7.2 otherwise stalls input for about
/// 1 s). Returns CS_OK, or CS_ERR_ARGUMENT for a NULL uart, a base that is not a board UART or a divisor below 16.
int mps2_uart_init(mps2_uart_t *uart, uintptr_t base, uint32_t baud_divisor);

/// Copies up to capacity received bytes into buffer without waiting. Returns the count (>= 0), or CS_ERR_ARGUMENT
/// for a NULL uart or a NULL buffer with capacity > 0.
int mps2_uart_read(mps2_uart_t *uart, uint8_t *buffer, size_t capacity);

/// Queues bytes for sending without waiting and starts sending. Takes all bytes or none: returns length, or
/// CS_ERR_CAPACITY when the queue has less room (the bytes are dropped and counted), or CS_ERR_ARGUMENT for a NULL
/// uart or NULL bytes with length > 0.
int mps2_uart_write(mps2_uart_t *uart, const uint8_t *bytes, size_t length);

/// Returns the free room of the transmit queue in bytes (0 for a NULL uart).
size_t mps2_uart_tx_free(const mps2_uart_t *uart);

/// Moves queued bytes into the hardware while it has room and clears overrun flags (counting them). Returns the
/// bytes still queued (>= 0), or CS_ERR_ARGUMENT for a NULL uart.
int mps2_uart_poll(mps2_uart_t *uart);

#endif
