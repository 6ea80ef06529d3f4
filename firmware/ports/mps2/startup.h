/// clusterspace mps2 port: reset, vector table and fault reporting for the Cortex-M4F of `mps2-an386`.
///
/// The reset handler turns the FPU on (CP10/CP11 full access in CPACR) before any float instruction, copies .data
/// from flash, zeroes .bss, fills the stack with a known pattern, enables the MemManage, BusFault and UsageFault
/// handlers and divide-by-zero traps, calls main() and ends the program with main's return value through
/// semihosting. Every fault or unexpected interrupt prints its name and fault registers and exits with status
/// MPS2_FAULT_EXIT_STATUS. The stack starts at the bottom of RAM and the 256 MiB below RAM are an MPU no-access
/// region, so a stack overflow faults at once and is reported as one; a program that returns from main() having
/// used its whole stack is reported the same way.
#ifndef MPS2_STARTUP_H
#define MPS2_STARTUP_H

#include <stddef.h>

#define MPS2_FAULT_EXIT_STATUS 3  ///< Exit status of any fault or unexpected interrupt (tests exit 0 or 1).

/// Returns the deepest stack use so far in bytes, found from the fill pattern (an upper bound of the true use by
/// at most 4 bytes). Never fails; does not block.
size_t mps2_stack_used_bytes(void);

/// Returns the stack size in bytes (the linker script's __stack_size).
size_t mps2_stack_size_bytes(void);

#endif
