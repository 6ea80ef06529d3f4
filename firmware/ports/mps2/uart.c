/* clusterspace mps2 port: CMSDK APB UART driver (interrupt driven). */
#include "uart.h"

#include "cs_common.h"
#include "mps2_regs.h"
#include "systick.h"

#define UART_REG(uart, offset) MPS2_REG32((uart)->base + (offset))
#define UART_BAUD_DIVISOR_MIN 16u

/* The UARTs being driven, by index (UART0 = 0): the interrupt handler has no other way to reach them. */
static mps2_uart_t *g_uarts[MPS2_UART_COUNT];

static int uart_index(uintptr_t base, uint32_t *index) {
    int found = 0;
    for (uint32_t i = 0u; i < MPS2_UART_COUNT; i++) {
        if (base == MPS2_UART0_BASE + i * MPS2_UART_BASE_STRIDE) {
            *index = i;
            found = 1;
        }
    }
    return found;
}

/* Interrupt handler or interrupts masked: moves the hardware's received byte into the ring. Under QEMU every
 * register access is an exit into the emulator, so this takes one look at STATE and at most one DATA read.
 * A full ring leaves the byte in the hardware and turns the receive interrupt off: the sender then waits (QEMU
 * delivers nothing while the hardware holds a byte) until mps2_uart_read() makes room and turns it on again. */
static void rx_take(mps2_uart_t *uart) {
    uint32_t head = uart->rx_head;
    if (head - uart->rx_tail >= MPS2_UART_RX_RING_BYTES) {
        if ((uart->ctrl & MPS2_UART_CTRL_RXINTEN) != 0u) {
            uart->ctrl &= ~MPS2_UART_CTRL_RXINTEN;
            UART_REG(uart, MPS2_UART_CTRL) = uart->ctrl;
        }
    } else if ((UART_REG(uart, MPS2_UART_STATE) & MPS2_UART_STATE_RXFULL) != 0u) {
        uart->rx_ring[head % MPS2_UART_RX_RING_BYTES] = (uint8_t)(UART_REG(uart, MPS2_UART_DATA) & 0xFFu);
        __asm__ volatile("" ::: "memory"); /* the byte is stored before the reader can see it */
        uart->rx_head = head + 1u;
    }
}

/* Interrupts masked: after the reader made room, turns a receive interrupt that a full ring turned off on again,
 * then takes the byte the hardware held meanwhile (one arriving after that interrupts as usual). */
static void rx_resume(mps2_uart_t *uart) {
    if ((uart->ctrl & MPS2_UART_CTRL_RXINTEN) == 0u) {
        uart->ctrl |= MPS2_UART_CTRL_RXINTEN;
        UART_REG(uart, MPS2_UART_CTRL) = uart->ctrl;
        rx_take(uart);
    }
}

/* Interrupt handler or interrupts masked: fills the transmitter from the queue. The transmit interrupt is on
 * exactly while bytes wait for a busy transmitter; enabling it is followed by a fresh look at TXFULL, so a byte
 * that finished in between is not missed. Each pass sends at least one byte or returns. */
static void tx_refill(mps2_uart_t *uart) {
    uint32_t ctrl = uart->ctrl;
    for (uint32_t pass = 0u; pass <= MPS2_UART_TX_QUEUE_BYTES; pass++) {
        while (uart->tx_count > 0u && (UART_REG(uart, MPS2_UART_STATE) & MPS2_UART_STATE_TXFULL) == 0u) {
            UART_REG(uart, MPS2_UART_DATA) = uart->tx_queue[uart->tx_head];
            uart->tx_head = (uart->tx_head + 1u) % MPS2_UART_TX_QUEUE_BYTES;
            uart->tx_count--;
            uart->tx_bytes++;
        }
        if (uart->tx_count == 0u) {
            if ((ctrl & MPS2_UART_CTRL_TXINTEN) != 0u) {
                uart->ctrl = ctrl & ~MPS2_UART_CTRL_TXINTEN;
                UART_REG(uart, MPS2_UART_CTRL) = uart->ctrl;
            }
            return;
        }
        if ((ctrl & MPS2_UART_CTRL_TXINTEN) == 0u) {
            ctrl |= MPS2_UART_CTRL_TXINTEN;
            uart->ctrl = ctrl;
            UART_REG(uart, MPS2_UART_CTRL) = ctrl;
        }
        if ((UART_REG(uart, MPS2_UART_STATE) & MPS2_UART_STATE_TXFULL) != 0u) {
            return; /* the end of this byte raises the transmit interrupt */
        }
    }
}

/* Clears both interrupts first (a byte arriving later interrupts again), takes the received byte, refills the
 * transmitter when bytes wait for it. */
static void uart_service(mps2_uart_t *uart) {
    UART_REG(uart, MPS2_UART_INTSTATUS) = MPS2_UART_INT_TX | MPS2_UART_INT_RX;
    rx_take(uart);
    if (uart->tx_count > 0u) {
        tx_refill(uart);
    }
}

void mps2_uart_irq_handler(void) {
    uint32_t ipsr;
    __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
    uint32_t irq = (ipsr & 0x1FFu) - MPS2_EXCEPTION_IRQ0;
    uint32_t index = irq / 2u;
    if (index < MPS2_UART_COUNT && g_uarts[index] != NULL) {
        uart_service(g_uarts[index]);
    } else {
        for (uint32_t i = 0u; i < MPS2_UART_COUNT; i++) {
            if (g_uarts[i] != NULL) {
                uart_service(g_uarts[i]);
            }
        }
    }
}

int mps2_uart_init(mps2_uart_t *uart, uintptr_t base, uint32_t baud_divisor) {
    uint32_t index = 0u;
    if (uart == NULL || !uart_index(base, &index) || baud_divisor < UART_BAUD_DIVISOR_MIN) {
        return CS_ERR_ARGUMENT;
    }
    uint32_t primask = mps2_irq_save();
    uart->base = base;
    uart->tx_head = 0u;
    uart->tx_count = 0u;
    uart->rx_head = 0u;
    uart->rx_tail = 0u;
    uart->rx_bytes = 0u;
    uart->tx_bytes = 0u;
    uart->rx_overruns = 0u;
    uart->tx_dropped_bytes = 0u;
    UART_REG(uart, MPS2_UART_CTRL) = 0u;
    UART_REG(uart, MPS2_UART_BAUDDIV) = baud_divisor;
    UART_REG(uart, MPS2_UART_STATE) = MPS2_UART_STATE_TXOVERRUN | MPS2_UART_STATE_RXOVERRUN;
    UART_REG(uart, MPS2_UART_INTSTATUS) = MPS2_UART_INT_TX | MPS2_UART_INT_RX;
    (void)UART_REG(uart, MPS2_UART_DATA); /* a register read that clears the receive flag, not a call */
    g_uarts[index] = uart;
    uart->ctrl = MPS2_UART_CTRL_TXEN | MPS2_UART_CTRL_RXEN | MPS2_UART_CTRL_RXINTEN;
    UART_REG(uart, MPS2_UART_CTRL) = uart->ctrl;
    MPS2_REG32(MPS2_NVIC_ISER0) = (1u << MPS2_UART_IRQ_RX(index)) | (1u << MPS2_UART_IRQ_TX(index));
    mps2_irq_restore(primask);
    return CS_OK;
}

size_t mps2_uart_rx_available(const mps2_uart_t *uart) {
    return (uart != NULL) ? (size_t)(uart->rx_head - uart->rx_tail) : 0u;
}

int mps2_uart_read(mps2_uart_t *uart, uint8_t *buffer, size_t capacity) {
    if (uart == NULL || (buffer == NULL && capacity > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    uint32_t tail = uart->rx_tail;
    size_t count = (size_t)(uart->rx_head - tail);
    size_t limit = capacity < MPS2_UART_READ_BURST_MAX ? capacity : MPS2_UART_READ_BURST_MAX;
    count = count < limit ? count : limit;
    __asm__ volatile("" ::: "memory"); /* the bytes are read after the head that covers them */
    for (size_t i = 0u; i < count; i++) {
        buffer[i] = uart->rx_ring[(tail + (uint32_t)i) % MPS2_UART_RX_RING_BYTES];
    }
    __asm__ volatile("" ::: "memory"); /* and before their room is handed back */
    uart->rx_tail = tail + (uint32_t)count;
    uart->rx_bytes += (uint32_t)count;
    if (count > 0u && (uart->ctrl & MPS2_UART_CTRL_RXINTEN) == 0u) {
        uint32_t primask = mps2_irq_save();
        rx_resume(uart);
        mps2_irq_restore(primask);
    }
    return (int)count;
}

int mps2_uart_poll(mps2_uart_t *uart) {
    if (uart == NULL) {
        return CS_ERR_ARGUMENT;
    }
    uint32_t primask = mps2_irq_save();
    uint32_t state = UART_REG(uart, MPS2_UART_STATE);
    if ((state & MPS2_UART_STATE_RXOVERRUN) != 0u) {
        uart->rx_overruns++;
    }
    if ((state & (MPS2_UART_STATE_RXOVERRUN | MPS2_UART_STATE_TXOVERRUN)) != 0u) {
        UART_REG(uart, MPS2_UART_STATE) = state & (MPS2_UART_STATE_RXOVERRUN | MPS2_UART_STATE_TXOVERRUN);
    }
    tx_refill(uart);
    int queued = (int)uart->tx_count;
    mps2_irq_restore(primask);
    return queued;
}

size_t mps2_uart_tx_free(const mps2_uart_t *uart) {
    return (uart != NULL) ? (size_t)(MPS2_UART_TX_QUEUE_BYTES - uart->tx_count) : 0u;
}

int mps2_uart_write(mps2_uart_t *uart, const uint8_t *bytes, size_t length) {
    if (uart == NULL || (bytes == NULL && length > 0u)) {
        return CS_ERR_ARGUMENT;
    }
    uint32_t primask = mps2_irq_save();
    int result = (int)length;
    if (length > mps2_uart_tx_free(uart)) {
        uart->tx_dropped_bytes += (uint32_t)length;
        result = CS_ERR_CAPACITY;
    } else {
        uint32_t tail = (uart->tx_head + uart->tx_count) % MPS2_UART_TX_QUEUE_BYTES;
        for (size_t index = 0u; index < length; index++) {
            uart->tx_queue[tail] = bytes[index];
            tail = (tail + 1u) % MPS2_UART_TX_QUEUE_BYTES;
        }
        uart->tx_count += (uint32_t)length;
        tx_refill(uart);
    }
    mps2_irq_restore(primask);
    return result;
}

void mps2_uart_wait_rx(const mps2_uart_t *uart) {
    if (uart != NULL) {
        uint32_t primask = mps2_irq_save();
        if (uart->rx_head == uart->rx_tail) {
            mps2_sleep_masked();
        }
        mps2_irq_restore(primask);
    }
}

void mps2_uart_wait_tx_free(const mps2_uart_t *uart, size_t length) {
    if (uart != NULL) {
        uint32_t primask = mps2_irq_save();
        if (mps2_uart_tx_free(uart) < length) {
            mps2_sleep_masked();
        }
        mps2_irq_restore(primask);
    }
}
