/// clusterspace mps2 port: CMSDK APB UART driver, interrupt driven, with fixed-size receive and transmit rings.
///
/// The CMSDK UART holds one byte each way. Its receive interrupt moves each arriving byte into the receive ring
/// (MPS2_UART_RX_RING_BYTES; while the ring is full the byte stays in the hardware, so the sender waits and
/// nothing is lost); its transmit interrupt moves queued bytes (MPS2_UART_TX_QUEUE_BYTES) into the hardware
/// whenever it has room, so the main loop may sleep (mps2_uart_wait_rx(), mps2_uart_wait_tx_free()) instead of
/// polling. QEMU then sleeps too until a byte arrives. mps2_uart_irq_handler() is the handler of the board's UART
/// interrupts (vector table, startup.c). No function allocates; only the two wait functions block.
#ifndef MPS2_UART_H
#define MPS2_UART_H

#include <stddef.h>
#include <stdint.h>

#define MPS2_UART_TX_QUEUE_BYTES 512u
#define MPS2_UART_RX_RING_BYTES 256u  ///< Received bytes held until read; while it is full the sender waits.
#define MPS2_UART_READ_BURST_MAX 64u  ///< At most this many bytes per mps2_uart_read() call.
#define MPS2_UART_COUNT 3u            ///< UART0 .. UART2 of the board can be driven.

typedef struct {
    uintptr_t base;
    uint32_t ctrl;  ///< The CTRL register as last written (read back without a register access).
    uint8_t tx_queue[MPS2_UART_TX_QUEUE_BYTES];
    uint32_t tx_head;  ///< Index of the next byte to send (changed by the interrupt handler).
    uint32_t tx_count;
    uint8_t rx_ring[MPS2_UART_RX_RING_BYTES];
    volatile uint32_t rx_head;  ///< Bytes the interrupt handler has put into the ring since init (free-running).
    volatile uint32_t rx_tail;  ///< Bytes the reader has taken out since init (free-running).
    uint32_t rx_bytes;          ///< Bytes received since init.
    uint32_t tx_bytes;          ///< Bytes handed to the hardware since init.
    uint32_t rx_overruns;       ///< Times the hardware reported a lost received byte.
    uint32_t tx_dropped_bytes;  ///< Bytes refused because the queue was full.
} mps2_uart_t;

/// Sets up the UART at base (MPS2_UART0_BASE ...) with the baud divisor (system clock / baud, >= 16), enables its
/// transmitter, receiver and receive interrupt (NVIC lines of that UART included), and reads DATA once (QEMU 7.2
/// otherwise stalls input for about 1 s). The uart struct must stay in place while the UART runs: its interrupt
/// handler keeps a pointer to it. Returns CS_OK, or CS_ERR_ARGUMENT for a NULL uart, a base that is not a board
/// UART or a divisor below 16 (then nothing changes).
int mps2_uart_init(mps2_uart_t *uart, uintptr_t base, uint32_t baud_divisor);

/// Copies up to capacity received bytes (at most MPS2_UART_READ_BURST_MAX) out of the receive ring without
/// waiting. Returns the count (>= 0), or CS_ERR_ARGUMENT for a NULL uart or a NULL buffer with capacity > 0.
int mps2_uart_read(mps2_uart_t *uart, uint8_t *buffer, size_t capacity);

/// Returns the received bytes waiting in the ring (0 for a NULL uart).
size_t mps2_uart_rx_available(const mps2_uart_t *uart);

/// Queues bytes for sending without waiting and starts sending. Takes all bytes or none: returns length, or
/// CS_ERR_CAPACITY when the queue has less room (the bytes are dropped and counted), or CS_ERR_ARGUMENT for a NULL
/// uart or NULL bytes with length > 0.
int mps2_uart_write(mps2_uart_t *uart, const uint8_t *bytes, size_t length);

/// Returns the free room of the transmit queue in bytes (0 for a NULL uart).
size_t mps2_uart_tx_free(const mps2_uart_t *uart);

/// Counts and clears hardware overrun flags and moves queued bytes into the hardware if it has room (the transmit
/// interrupt does this too). Returns the bytes still queued (>= 0), or CS_ERR_ARGUMENT for a NULL uart.
int mps2_uart_poll(mps2_uart_t *uart);

/// Sleeps (WFI) until the next interrupt unless uart already holds received bytes; returns at once then. The
/// interrupt's handler has run when it returns. Time does not advance while asleep (mps2_sleep_masked()).
/// A NULL uart returns at once.
void mps2_uart_wait_rx(const mps2_uart_t *uart);

/// Sleeps (WFI) until the next interrupt unless the transmit queue has at least length bytes of room; returns at
/// once then. A NULL uart returns at once.
void mps2_uart_wait_tx_free(const mps2_uart_t *uart, size_t length);

/// The UART interrupt handler (RX and TX lines of UART0..UART2): empties the hardware receive buffer into the
/// rings, refills the transmitters from the queues and clears the interrupts.
void mps2_uart_irq_handler(void);

#endif
