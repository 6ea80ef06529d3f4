/* clusterspace mps2 port: main of build/arm/bench_cycles.elf (`make bench-fw-cycles`).
 *
 * Under QEMU's -icount shift=0 it prints the cycles per call of each workload, measured with the SysTick cycle
 * meter over many calls, less the cost of the same loop calling an empty function. A calibration line comes first:
 * a loop of two instructions per iteration must measure 2.00 cycles per iteration, or the numbers below mean
 * nothing (wrong -icount setting or clock). Exit status 0, or 1 when the calibration is off by more than 1 %.
 * The robot's control tick joins the workload table once the robot application is merged. */
#include <stdint.h>

#include "cs_common.h"
#include "semihost.h"
#include "systick.h"

#define BENCH_CALLS 20000u
#define CALIBRATION_ITERATIONS 500000u

typedef struct {
    float sink;
    uint32_t calls;
} bench_context_t;

typedef struct {
    const char *name;
    void (*run)(bench_context_t *context, uint32_t index);
} bench_workload_t;

static void workload_empty(bench_context_t *context, uint32_t index) {
    (void)index;
    context->calls++;
}

/* Angles from about -3000 rad to +3000 rad in uneven steps, so both correction branches run. */
static void workload_wrap_pi(bench_context_t *context, uint32_t index) {
    float angle_rad = (float)(int32_t)(index * 2654435761u % 600000u) * 0.01f - 3000.0f;
    context->sink += cs_wrap_pi_rad(angle_rad);
    context->calls++;
}

static const bench_workload_t g_workloads[] = {
    {"cs_wrap_pi_rad", workload_wrap_pi},
};

static uint64_t measure_cycles(void (*run)(bench_context_t *, uint32_t), bench_context_t *context) {
    mps2_cycle_meter_t meter;
    mps2_cycle_meter_reset(&meter);
    /* A volatile function pointer keeps every workload behind the same indirect call as the empty baseline. */
    void (*volatile call)(bench_context_t *, uint32_t) = run;
    mps2_cycle_meter_start(&meter);
    for (uint32_t index = 0u; index < BENCH_CALLS; index++) {
        call(context, index);
    }
    mps2_cycle_meter_stop(&meter);
    return mps2_cycle_meter_cycles(&meter);
}

static uint64_t calibration_cycles(void) {
    mps2_cycle_meter_t meter;
    uint32_t remaining = CALIBRATION_ITERATIONS;
    mps2_cycle_meter_reset(&meter);
    mps2_cycle_meter_start(&meter);
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(remaining) : : "cc");
    mps2_cycle_meter_stop(&meter);
    return mps2_cycle_meter_cycles(&meter);
}

int main(void) {
    int status = 0;
    uint64_t calibration = calibration_cycles();
    uint64_t expected = 2u * CALIBRATION_ITERATIONS;
    uint64_t error = calibration > expected ? calibration - expected : expected - calibration;
    mps2_console_puts("bench-fw-cycles: calibration: 2-instruction loop measures ");
    mps2_console_put_ratio(calibration, CALIBRATION_ITERATIONS);
    mps2_console_puts(" cycles/iteration (expect 2.00)\n");
    if (error * 100u > expected) {
        mps2_console_puts("bench-fw-cycles: calibration off by more than 1 %: run QEMU with -icount shift=0\n");
        status = 1;
    }

    bench_context_t context = {0.0f, 0u};
    uint64_t baseline = measure_cycles(workload_empty, &context);
    for (size_t w = 0u; w < sizeof g_workloads / sizeof g_workloads[0]; w++) {
        uint64_t total = measure_cycles(g_workloads[w].run, &context);
        uint64_t net = total > baseline ? total - baseline : 0u;
        mps2_console_puts("bench-fw-cycles: ");
        mps2_console_puts(g_workloads[w].name);
        mps2_console_puts(": ");
        mps2_console_put_ratio(net, BENCH_CALLS);
        mps2_console_puts(" cycles/call over ");
        mps2_console_put_u64(BENCH_CALLS);
        mps2_console_puts(" calls (loop and call overhead ");
        mps2_console_put_ratio(baseline, BENCH_CALLS);
        mps2_console_puts(" subtracted)\n");
    }
    if (!cs_is_finite_f(context.sink) || context.calls != BENCH_CALLS * (1u + sizeof g_workloads / sizeof g_workloads[0])) {
        mps2_console_puts("bench-fw-cycles: workload results lost\n");
        status = 1;
    }
    return status;
}
