/* clusterspace mps2 port: main of build/arm/probe.elf, which shows the port's startup, fault and time handling.
 *
 * QEMU's -append text picks one probe (tests/firmware/test_qemu_faults.py runs each):
 *   exit N               return N from main (the exit status must come back through semihosting)
 *   divide-by-zero       integer division by zero (trapped: CCR.DIV_0_TRP)
 *   stack-overflow       bounded recursion deeper than the stack (the MPU region below RAM catches it)
 *   undefined            an undefined instruction
 *   unexpected-irq       pends an interrupt that nothing handles
 *   time                 reads SysTick around two counter wraps: monotonic, and time_us == ticks / 25
 *   stack                prints the stack use of a small workload and exits 0
 *   unity-failure        runs one failing Unity test (Unity's own exit status, 1, must come back)
 * Faults must print "mps2: FAULT" and exit with MPS2_FAULT_EXIT_STATUS. Unknown probes exit 2. */
#include <stdint.h>
#include <string.h>

#include "cs_common.h"
#include "mps2_regs.h"
#include "semihost.h"
#include "startup.h"
#include "systick.h"
#include "unity.h"

#define PROBE_CMDLINE_BYTES 160u
#define PROBE_RECURSION_FRAME_BYTES 512u
#define PROBE_RECURSION_DEPTH 64u /* 32 KiB: twice the whole RAM */
#define PROBE_TIME_WRAPS 2u
#define PROBE_TIME_WINDOW_TICKS 2000u
#define PROBE_TIME_MAX_READS 100000u
#define PROBE_NVIC_ISPR0 0xE000E200u
#define PROBE_NVIC_ISER0 0xE000E100u
#define PROBE_UNUSED_IRQ 31u /* IRQ 0..5 belong to the UARTs */

typedef struct {
    volatile uint32_t divisor;
    volatile uint32_t sink;
} probe_t;

static uint32_t probe_recurse(probe_t *probe, uint32_t depth) {
    volatile uint8_t frame[PROBE_RECURSION_FRAME_BYTES];
    frame[0] = (uint8_t)depth;
    frame[PROBE_RECURSION_FRAME_BYTES - 1u] = (uint8_t)depth;
    /* Bounded recursion on purpose: this probe exists to overflow the stack. */
    uint32_t below = (depth > 0u) ? probe_recurse(probe, depth - 1u) : 0u;
    return below + frame[0] + frame[PROBE_RECURSION_FRAME_BYTES - 1u];
}

static void probe_spin(uint32_t iterations) {
    if (iterations > 0u) {
        __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(iterations) : : "cc");
    }
}

/* Reads time densely from PROBE_TIME_WINDOW_TICKS before each of PROBE_TIME_WRAPS counter wraps to as long after
 * it, and spins without reading in between (reads are slow to emulate; a plain loop is not). */
static int probe_time(void) {
    const uint64_t period = (uint64_t)MPS2_SYST_RELOAD_MAX + 1u;
    uint64_t previous = mps2_systick_ticks();
    uint32_t reads = 0u;
    uint32_t backwards = 0u;
    uint32_t mismatched = 0u;
    for (uint32_t wrap = 1u; wrap <= PROBE_TIME_WRAPS; wrap++) {
        uint64_t boundary = (previous / period + 1u) * period;
        if (boundary - previous > 2u * PROBE_TIME_WINDOW_TICKS) {
            /* Two instructions per iteration, MPS2_CYCLES_PER_TICK instructions per tick. */
            probe_spin((uint32_t)((boundary - previous - PROBE_TIME_WINDOW_TICKS) * MPS2_CYCLES_PER_TICK / 2u));
        }
        for (uint32_t pass = 0u; pass < PROBE_TIME_MAX_READS; pass++) {
            uint64_t ticks = mps2_systick_ticks();
            uint64_t time_us = mps2_time_us();
            uint64_t after = mps2_systick_ticks();
            backwards += (ticks < previous || after < ticks) ? 1u : 0u;
            mismatched += (time_us < ticks / 25u || time_us > after / 25u) ? 1u : 0u;
            previous = after;
            reads++;
            if (after > boundary + PROBE_TIME_WINDOW_TICKS) {
                break;
            }
        }
    }
    uint64_t end_ticks = mps2_systick_ticks();
    mps2_console_puts("probe time: reads ");
    mps2_console_put_u64(reads);
    mps2_console_puts(" backwards ");
    mps2_console_put_u64(backwards);
    mps2_console_puts(" mismatched ");
    mps2_console_put_u64(mismatched);
    mps2_console_puts(" wraps ");
    mps2_console_put_u64(end_ticks / period);
    mps2_console_putc('\n');
    return (backwards == 0u && mismatched == 0u && end_ticks / period >= PROBE_TIME_WRAPS) ? 0 : 1;
}

void setUp(void) {}
void tearDown(void) {}

static void probe_failing_test(void) {
    TEST_ASSERT_EQUAL_INT_MESSAGE(1, 2, "this failure is the probe's purpose");
}

static int probe_unity_failure(void) {
    UNITY_BEGIN();
    RUN_TEST(probe_failing_test);
    return UNITY_END();
}

static int probe_exit_status(const char *digits) {
    int status = 0;
    for (uint32_t index = 0u; index < 3u && digits[index] >= '0' && digits[index] <= '9'; index++) {
        status = status * 10 + (digits[index] - '0');
    }
    return status;
}

int main(void) {
    char cmdline[PROBE_CMDLINE_BYTES];
    probe_t probe = {0u, 0u};
    if (mps2_semihost_cmdline(cmdline, sizeof cmdline) < 0) {
        mps2_console_puts("probe: no command line\n");
        return 2;
    }
    const char *space = strchr(cmdline, ' ');
    const char *name = (space != NULL) ? space + 1 : cmdline;
    mps2_console_puts("probe: ");
    mps2_console_puts(name);
    mps2_console_putc('\n');
    int status = 2;
    if (strncmp(name, "exit ", 5u) == 0) {
        status = probe_exit_status(name + 5);
    } else if (strcmp(name, "divide-by-zero") == 0) {
        probe.sink = 100u / probe.divisor;
        status = 0;
    } else if (strcmp(name, "stack-overflow") == 0) {
        probe.sink = probe_recurse(&probe, PROBE_RECURSION_DEPTH);
        status = 0;
    } else if (strcmp(name, "undefined") == 0) {
        __asm__ volatile("udf #0");
        status = 0;
    } else if (strcmp(name, "unexpected-irq") == 0) {
        MPS2_REG32(PROBE_NVIC_ISER0) = 1u << PROBE_UNUSED_IRQ;
        MPS2_REG32(PROBE_NVIC_ISPR0) = 1u << PROBE_UNUSED_IRQ;
        __asm__ volatile("dsb\n\tisb" ::: "memory");
        status = 0;
    } else if (strcmp(name, "unity-failure") == 0) {
        status = probe_unity_failure();
    } else if (strcmp(name, "time") == 0) {
        status = probe_time();
    } else if (strcmp(name, "stack") == 0) {
        probe.sink = probe_recurse(&probe, 2u);
        mps2_console_puts("probe stack: used ");
        mps2_console_put_u64(mps2_stack_used_bytes());
        mps2_console_puts(" of ");
        mps2_console_put_u64(mps2_stack_size_bytes());
        mps2_console_putc('\n');
        status = 0;
    } else {
        mps2_console_puts("probe: unknown probe\n");
    }
    return status;
}
