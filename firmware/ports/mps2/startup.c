/* clusterspace mps2 port: vector table, reset handler, fault handlers. */
#include <stddef.h>
#include <stdint.h>

#include "mps2_regs.h"
#include "semihost.h"
#include "startup.h"
#include "systick.h"
#include "uart.h"

#define STACK_FILL_WORD 0xA5A5C3C3u
#define STACK_FILL_MARGIN_WORDS 16u
#define MPS2_IRQ_COUNT 48u
#define MPS2_VECTOR_TABLE_ADDRESS 0x00000000u

/* Linker script symbols (mps2.ld). */
extern uint32_t __data_load[];
extern uint32_t __data_start[];
extern uint32_t __data_end[];
extern uint32_t __bss_start[];
extern uint32_t __bss_end[];
extern uint32_t __stack_bottom[];
extern uint32_t __stack_top[];

int main(void);
void mps2_reset_handler(void) __attribute__((noreturn));
void mps2_fault_entry(void) __attribute__((naked, noreturn));
void mps2_fault_report(const uint32_t *frame, uint32_t exc_return) __attribute__((noreturn, used));

typedef void (*vector_t)(void);

#define FAULT4 mps2_fault_entry, mps2_fault_entry, mps2_fault_entry, mps2_fault_entry
#define FAULT16 FAULT4, FAULT4, FAULT4, FAULT4

/* The vector table after the initial stack pointer (the linker script puts __stack_top first). Every fault and
 * interrupt that is not handled here reports and exits. */
__attribute__((section(".vectors"), used)) static const vector_t g_vectors[15u + MPS2_IRQ_COUNT] = {
    mps2_reset_handler,
    mps2_fault_entry, /* NMI */
    mps2_fault_entry, /* HardFault */
    mps2_fault_entry, /* MemManage */
    mps2_fault_entry, /* BusFault */
    mps2_fault_entry, /* UsageFault */
    mps2_fault_entry, mps2_fault_entry, mps2_fault_entry, mps2_fault_entry,
    mps2_fault_entry, /* SVCall */
    mps2_fault_entry, /* DebugMonitor */
    mps2_fault_entry,
    mps2_fault_entry, /* PendSV */
    mps2_systick_handler,
    /* The board's 48 interrupts: IRQ 0..5 are the receive and transmit interrupts of UART0..UART2. */
    mps2_uart_irq_handler, mps2_uart_irq_handler, mps2_uart_irq_handler,
    mps2_uart_irq_handler, mps2_uart_irq_handler, mps2_uart_irq_handler,
    mps2_fault_entry, mps2_fault_entry, mps2_fault_entry, mps2_fault_entry, mps2_fault_entry, mps2_fault_entry,
    mps2_fault_entry, mps2_fault_entry, mps2_fault_entry, mps2_fault_entry,
    FAULT16, FAULT16,
};

/* Words between two linker symbols, computed on addresses (the symbols are distinct objects to C). */
static size_t words_between(const uint32_t *low, const uint32_t *high) {
    uintptr_t low_address = (uintptr_t)low;
    uintptr_t high_address = (uintptr_t)high;
    return (high_address > low_address) ? (size_t)((high_address - low_address) / sizeof(uint32_t)) : 0u;
}

static int address_below_ram(uint32_t address) {
    return address >= MPS2_BELOW_RAM_BASE && address < (uint32_t)(uintptr_t)__stack_bottom;
}

/* MPU region 0: no access, execute never, to the 256 MiB below RAM, where an overflowing stack goes first;
 * everything else keeps the default memory map. */
static void stack_guard_enable(void) {
    MPS2_REG32(MPS2_MPU_RNR) = 0u;
    MPS2_REG32(MPS2_MPU_RBAR) = MPS2_BELOW_RAM_BASE;
    MPS2_REG32(MPS2_MPU_RASR) = MPS2_MPU_RASR_XN | MPS2_MPU_RASR_SIZE_256MB | MPS2_MPU_RASR_ENABLE;
    MPS2_REG32(MPS2_MPU_CTRL) = MPS2_MPU_CTRL_PRIVDEFENA | MPS2_MPU_CTRL_ENABLE;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
}

static void stack_fill(void) {
    uint32_t *sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    size_t words = words_between(__stack_bottom, sp);
    words = (words > STACK_FILL_MARGIN_WORDS) ? words - STACK_FILL_MARGIN_WORDS : 0u;
    for (size_t index = 0u; index < words; index++) {
        __stack_bottom[index] = STACK_FILL_WORD;
    }
}

size_t mps2_stack_used_bytes(void) {
    size_t words = words_between(__stack_bottom, __stack_top);
    size_t untouched = 0u;
    while (untouched < words && __stack_bottom[untouched] == STACK_FILL_WORD) {
        untouched++;
    }
    return (words - untouched) * sizeof(uint32_t);
}

size_t mps2_stack_size_bytes(void) {
    return words_between(__stack_bottom, __stack_top) * sizeof(uint32_t);
}

void mps2_reset_handler(void) {
    /* FPU first: with -mfloat-abi=hard the compiler may use s-registers anywhere after this point. */
    MPS2_REG32(MPS2_SCB_CPACR) |= MPS2_SCB_CPACR_CP10_CP11_FULL;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    MPS2_REG32(MPS2_SCB_VTOR) = MPS2_VECTOR_TABLE_ADDRESS;

    size_t data_words = words_between(__data_start, __data_end);
    for (size_t index = 0u; index < data_words; index++) {
        __data_start[index] = __data_load[index];
    }
    size_t bss_words = words_between(__bss_start, __bss_end);
    for (size_t index = 0u; index < bss_words; index++) {
        __bss_start[index] = 0u;
    }
    stack_fill();
    stack_guard_enable();

    MPS2_REG32(MPS2_SCB_SHCSR) |= MPS2_SCB_SHCSR_FAULTS_ENA;
    MPS2_REG32(MPS2_SCB_CCR) |= MPS2_SCB_CCR_DIV_0_TRP;
    mps2_systick_init();

    int status = main();
    if (mps2_stack_used_bytes() >= mps2_stack_size_bytes()) {
        mps2_console_puts("\nmps2: FAULT stack overflow (the whole stack was used)\n");
        status = MPS2_FAULT_EXIT_STATUS;
    }
    mps2_exit(status);
}

/* Runs on a fresh stack (the overflowed one may be unusable), then reports. */
void mps2_fault_entry(void) {
    __asm__ volatile(
        "mrs r0, msp\n\t"
        "mov r1, lr\n\t"
        "ldr r2, =__stack_top\n\t"
        "mov sp, r2\n\t"
        "b mps2_fault_report\n\t");
}

static int address_in_stack(const uint32_t *frame) {
    uintptr_t address = (uintptr_t)frame;
    return address >= (uintptr_t)__stack_bottom && address + 32u <= (uintptr_t)__stack_top && (address & 3u) == 0u;
}

void mps2_fault_report(const uint32_t *frame, uint32_t exc_return) {
    uint32_t ipsr;
    __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
    (void)exc_return;
    mps2_console_flush();
    mps2_console_puts("\nmps2: FAULT exception ");
    mps2_console_put_u64(ipsr & 0x1FFu);
    mps2_console_puts(" CFSR=");
    mps2_console_put_hex32(MPS2_REG32(MPS2_SCB_CFSR));
    mps2_console_puts(" HFSR=");
    mps2_console_put_hex32(MPS2_REG32(MPS2_SCB_HFSR));
    mps2_console_puts(" BFAR=");
    mps2_console_put_hex32(MPS2_REG32(MPS2_SCB_BFAR));
    uint32_t cfsr = MPS2_REG32(MPS2_SCB_CFSR);
    if ((cfsr & MPS2_SCB_CFSR_MSTKERR) != 0u ||
        ((cfsr & MPS2_SCB_CFSR_MMARVALID) != 0u && address_below_ram(MPS2_REG32(MPS2_SCB_MMFAR)))) {
        mps2_console_puts(" stack overflow");
    }
    if (address_in_stack(frame)) {
        mps2_console_puts(" PC=");
        mps2_console_put_hex32(frame[6]);
        mps2_console_puts(" LR=");
        mps2_console_put_hex32(frame[5]);
    } else {
        mps2_console_puts(" frame outside the stack, SP=");
        mps2_console_put_hex32((uint32_t)(uintptr_t)frame);
    }
    mps2_console_putc('\n');
    mps2_exit(MPS2_FAULT_EXIT_STATUS);
}
