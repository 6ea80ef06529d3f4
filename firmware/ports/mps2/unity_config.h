/* clusterspace mps2 port: Unity configuration for the Cortex-M4 (included by Unity with UNITY_INCLUDE_CONFIG_H).
 * Output goes to the semihosting console; single-precision floats only (no UNITY_INCLUDE_DOUBLE), 64-bit ints on. */
#ifndef MPS2_UNITY_CONFIG_H
#define MPS2_UNITY_CONFIG_H

#include "semihost.h"

#define UNITY_OUTPUT_CHAR(a) mps2_console_putc(a)
#define UNITY_OUTPUT_FLUSH() mps2_console_flush()
#define UNITY_SUPPORT_64

#endif
