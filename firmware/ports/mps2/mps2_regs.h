/// clusterspace mps2 port: register addresses of the Arm MPS2 AN386 board (Cortex-M4F) as QEMU's `mps2-an386`
/// models it. Only files in firmware/ports/mps2 include this header; nothing else touches these addresses.
#ifndef MPS2_REGS_H
#define MPS2_REGS_H

#include <stdint.h>

#define MPS2_REG32(addr) (*(volatile uint32_t *)(uintptr_t)(addr))

/* Clocks: the FPGA system clock drives the CPU and SysTick (CLKSOURCE = 1). */
#define MPS2_SYSCLK_HZ 25000000u

/* CMSDK APB UARTs (one-byte buffers each way). */
#define MPS2_UART0_BASE 0x40004000u
#define MPS2_UART1_BASE 0x40005000u
#define MPS2_UART2_BASE 0x40006000u
#define MPS2_UART_DATA 0x000u
#define MPS2_UART_STATE 0x004u
#define MPS2_UART_CTRL 0x008u
#define MPS2_UART_INTSTATUS 0x00Cu
#define MPS2_UART_BAUDDIV 0x010u
#define MPS2_UART_STATE_TXFULL 0x01u
#define MPS2_UART_STATE_RXFULL 0x02u
#define MPS2_UART_STATE_TXOVERRUN 0x04u
#define MPS2_UART_STATE_RXOVERRUN 0x08u
#define MPS2_UART_CTRL_TXEN 0x01u
#define MPS2_UART_CTRL_RXEN 0x02u
#define MPS2_UART_CTRL_TXINTEN 0x04u
#define MPS2_UART_CTRL_RXINTEN 0x08u
#define MPS2_UART_INT_TX 0x01u  ///< INTSTATUS / INTCLEAR (write one to clear): a byte left the transmitter.
#define MPS2_UART_INT_RX 0x02u  ///< A byte arrived.
#define MPS2_UART_BASE_STRIDE 0x1000u
/* QEMU's mps2-an386 wires UART n's receive interrupt to IRQ 2n and its transmit interrupt to IRQ 2n + 1. */
#define MPS2_UART_IRQ_RX(index) (2u * (index))
#define MPS2_UART_IRQ_TX(index) (2u * (index) + 1u)

/* System control space. */
#define MPS2_NVIC_ISER0 0xE000E100u  ///< Write one to enable IRQ n (bit n, n < 32).
#define MPS2_EXCEPTION_IRQ0 16u      ///< IPSR exception number of IRQ 0.
#define MPS2_SYST_CSR 0xE000E010u
#define MPS2_SYST_RVR 0xE000E014u
#define MPS2_SYST_CVR 0xE000E018u
#define MPS2_SYST_CSR_ENABLE 0x1u
#define MPS2_SYST_CSR_TICKINT 0x2u
#define MPS2_SYST_CSR_CLKSOURCE 0x4u
#define MPS2_SYST_RELOAD_MAX 0x00FFFFFFu

#define MPS2_SCB_ICSR 0xE000ED04u
#define MPS2_SCB_ICSR_PENDSTSET 0x04000000u
#define MPS2_SCB_VTOR 0xE000ED08u
#define MPS2_SCB_CCR 0xE000ED14u
#define MPS2_SCB_SHCSR 0xE000ED24u
#define MPS2_SCB_CFSR 0xE000ED28u
#define MPS2_SCB_HFSR 0xE000ED2Cu
#define MPS2_SCB_MMFAR 0xE000ED34u
#define MPS2_SCB_BFAR 0xE000ED38u
#define MPS2_SCB_CPACR 0xE000ED88u
#define MPS2_MPU_CTRL 0xE000ED94u
#define MPS2_MPU_RNR 0xE000ED98u
#define MPS2_MPU_RBAR 0xE000ED9Cu
#define MPS2_MPU_RASR 0xE000EDA0u
#define MPS2_MPU_CTRL_ENABLE 0x1u
#define MPS2_MPU_CTRL_PRIVDEFENA 0x4u
#define MPS2_MPU_RASR_XN 0x10000000u
#define MPS2_MPU_RASR_ENABLE 0x1u
#define MPS2_MPU_RASR_SIZE_256MB (27u << 1)  ///< Region size 2^(27 + 1) bytes; access permission 0 = no access.
#define MPS2_BELOW_RAM_BASE 0x10000000u       ///< 256 MiB just below RAM: nothing of the board lives there.
#define MPS2_SCB_CFSR_MSTKERR 0x10u
#define MPS2_SCB_CFSR_MMARVALID 0x80u
#define MPS2_SCB_CCR_DIV_0_TRP 0x10u
#define MPS2_SCB_SHCSR_FAULTS_ENA 0x00070000u  ///< MEMFAULTENA | BUSFAULTENA | USGFAULTENA.
#define MPS2_SCB_CPACR_CP10_CP11_FULL 0x00F00000u

#endif
