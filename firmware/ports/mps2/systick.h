/// clusterspace mps2 port: time from SysTick, and a cycle meter for code sections.
///
/// SysTick counts down from 2^24 - 1 at the system clock (MPS2_SYSCLK_HZ, 25 MHz) and its interrupt counts the
/// wraps, so time is 64-bit and never wraps in practice. Under QEMU's `-icount shift=0` the guest executes exactly
/// one instruction per virtual nanosecond, so one SysTick tick is MPS2_CYCLES_PER_TICK (40) instructions and every
/// reading is repeatable run after run. This port counts one instruction as one cycle (the Cortex-M4 issues about
/// one instruction per cycle; loads, divides and taken branches take more on silicon).
/// Readings are correct while the SysTick interrupt can run (interrupts enabled, not called from a handler of
/// equal or higher priority for longer than one wrap, 0.67 s).
#ifndef MPS2_SYSTICK_H
#define MPS2_SYSTICK_H

#include <stdint.h>

#include "mps2_regs.h"

#define MPS2_ICOUNT_NS_PER_INSTRUCTION 1u  ///< QEMU `-icount shift=0`: 2^0 ns per instruction.
#define MPS2_CYCLES_PER_TICK (1000000000u / MPS2_SYSCLK_HZ / MPS2_ICOUNT_NS_PER_INSTRUCTION)

/// Starts SysTick (system clock, full 24-bit reload, wrap interrupt) and sets time to zero. Called by the reset
/// handler before main(); calling it again restarts time at zero.
void mps2_systick_init(void);

/// SysTick exception handler (vector 15): counts one wrap.
void mps2_systick_handler(void);

/// Returns SysTick ticks since mps2_systick_init(), monotonic; restarts SysTick if a sleep stopped it. Does not
/// block.
uint64_t mps2_systick_ticks(void);

/// Returns microseconds since mps2_systick_init(), monotonic (ticks / 25). Does not block.
uint64_t mps2_time_us(void);

/// Masks interrupts (PRIMASK = 1) and returns the previous PRIMASK for mps2_irq_restore(). Does not block.
static inline uint32_t mps2_irq_save(void) {
    uint32_t primask;
    __asm__ volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

/// Restores PRIMASK as mps2_irq_save() returned it; interrupts pending meanwhile run now if it unmasks.
static inline void mps2_irq_restore(uint32_t primask) {
    __asm__ volatile("msr primask, %0" ::"r"(primask) : "memory");
}

/// Called with interrupts masked (mps2_irq_save()): sleeps (WFI) until an interrupt is pending, which wakes the
/// core although PRIMASK masks it; its handler runs when the caller restores PRIMASK. It stops SysTick first, and
/// the next reading of time (mps2_systick_ticks(), mps2_time_us(), the cycle meter) starts it again, so guest
/// time counts executed instructions only and stands still across any number of sleeps in a row: under
/// `-icount shift=0,align=off,sleep=off` QEMU then neither advances guest time nor warps it to the next SysTick
/// wrap while the core sleeps, and guest time stays a pure function of the executed code (on silicon, keep SysTick
/// running instead). SysTick about to wrap (count <= 1) is left running, so no wrap is lost or counted twice.
void mps2_sleep_masked(void);

/// Accumulates the cycles spent between start and stop over any number of sections.
typedef struct {
    uint64_t start_ticks;
    uint64_t total_ticks;
    uint32_t sections;  ///< Completed start/stop pairs.
    uint8_t running;
} mps2_cycle_meter_t;

/// Sets the meter to zero cycles and zero sections, not running.
void mps2_cycle_meter_reset(mps2_cycle_meter_t *meter);

/// Marks the start of a section. A start while running restarts the section.
void mps2_cycle_meter_start(mps2_cycle_meter_t *meter);

/// Ends the section and adds its length. A stop while not running changes nothing.
void mps2_cycle_meter_stop(mps2_cycle_meter_t *meter);

/// Returns the cycles of all completed sections (a multiple of MPS2_CYCLES_PER_TICK; each section is rounded to
/// whole ticks, so measure a section of many calls to resolve a short function).
uint64_t mps2_cycle_meter_cycles(const mps2_cycle_meter_t *meter);

#endif
