/* clusterspace mps2 port: SysTick time and the cycle meter. */
#include "systick.h"

#include <stddef.h>

#define SYSTICK_PERIOD_TICKS ((uint64_t)MPS2_SYST_RELOAD_MAX + 1u)
#define SYSTICK_READ_TRIES 4u
#define SYSTICK_SLEEP_MIN_COUNT 1u
#define SYSTICK_CSR_RUNNING (MPS2_SYST_CSR_CLKSOURCE | MPS2_SYST_CSR_TICKINT | MPS2_SYST_CSR_ENABLE)

typedef struct {
    volatile uint32_t wraps;
    volatile uint32_t paused; /* stopped by mps2_sleep_masked(), restarted by the next time reading */
} systick_state_t;

/* The one SysTick of this core; its interrupt handler has no other way to reach it. */
static systick_state_t g_systick;

void mps2_systick_init(void) {
    MPS2_REG32(MPS2_SYST_CSR) = 0u;
    MPS2_REG32(MPS2_SYST_RVR) = MPS2_SYST_RELOAD_MAX;
    MPS2_REG32(MPS2_SYST_CVR) = 0u; /* any write clears the counter; it reloads on the next tick */
    g_systick.wraps = 0u;
    g_systick.paused = 0u;
    MPS2_REG32(MPS2_SYST_CSR) = SYSTICK_CSR_RUNNING;
}

void mps2_systick_handler(void) {
    g_systick.wraps = g_systick.wraps + 1u;
}

/* The counter runs RELOAD, RELOAD - 1, ..., 1, 0, RELOAD, ...; reaching 0 ends a period and pends the interrupt that
 * counts it. A value of 0 is therefore the start of a period, and a pending interrupt is a wrap not yet counted. */
uint64_t mps2_systick_ticks(void) {
    if (g_systick.paused != 0u) {
        MPS2_REG32(MPS2_SYST_CSR) = SYSTICK_CSR_RUNNING;
        g_systick.paused = 0u;
    }
    uint32_t wraps = 0u;
    uint32_t count = 0u;
    uint32_t pending = 0u;
    for (uint32_t attempt = 0u; attempt < SYSTICK_READ_TRIES; attempt++) {
        wraps = g_systick.wraps;
        count = MPS2_REG32(MPS2_SYST_CVR);
        pending = MPS2_REG32(MPS2_SCB_ICSR) & MPS2_SCB_ICSR_PENDSTSET;
        if (g_systick.wraps == wraps) {
            break;
        }
    }
    uint64_t in_period = (count == 0u) ? 0u : SYSTICK_PERIOD_TICKS - (uint64_t)count;
    uint64_t periods = (uint64_t)wraps + ((pending != 0u) ? 1u : 0u);
    return periods * SYSTICK_PERIOD_TICKS + in_period;
}

uint64_t mps2_time_us(void) {
    return mps2_systick_ticks() / (MPS2_SYSCLK_HZ / 1000000u);
}

void mps2_sleep_masked(void) {
    if (g_systick.paused == 0u && MPS2_REG32(MPS2_SYST_CVR) > SYSTICK_SLEEP_MIN_COUNT) {
        MPS2_REG32(MPS2_SYST_CSR) = SYSTICK_CSR_RUNNING & ~MPS2_SYST_CSR_ENABLE;
        g_systick.paused = 1u;
    }
    __asm__ volatile("dsb\n\twfi\n\tisb" ::: "memory");
}

void mps2_cycle_meter_reset(mps2_cycle_meter_t *meter) {
    if (meter != NULL) {
        meter->start_ticks = 0u;
        meter->total_ticks = 0u;
        meter->sections = 0u;
        meter->running = 0u;
    }
}

void mps2_cycle_meter_start(mps2_cycle_meter_t *meter) {
    if (meter != NULL) {
        meter->running = 1u;
        meter->start_ticks = mps2_systick_ticks();
    }
}

void mps2_cycle_meter_stop(mps2_cycle_meter_t *meter) {
    uint64_t now_ticks = mps2_systick_ticks();
    if (meter != NULL && meter->running != 0u) {
        meter->total_ticks += now_ticks - meter->start_ticks;
        meter->sections++;
        meter->running = 0u;
    }
}

uint64_t mps2_cycle_meter_cycles(const mps2_cycle_meter_t *meter) {
    return (meter != NULL) ? meter->total_ticks * MPS2_CYCLES_PER_TICK : 0u;
}
