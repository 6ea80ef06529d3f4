/// clusterspace firmware: definitions shared by every core module, the ports and the HIL's native core.
///
/// Error convention, the one for all C in the project (libcanard's): a function that can fail returns int, >= 0 on
/// success (CS_OK or a count) and a negative CS_ERR_* code on failure; a function that cannot fail returns void.
/// The codes are one table, protocol/constants.toml [errors] (each name, code and meaning), generated into
/// cs_constants.h (included here) as CS_ERR_<NAME> and read by the HIL's Python for the native core's answers.
/// -1 is never returned: it is everyone's generic error, so a -1 seen anywhere is a bug. Arguments are checked at
/// the top. A return code is used or, where it cannot matter, cast to (void) with a comment saying why.
/// All floating point is single precision (Cortex-M4F).
#ifndef CS_COMMON_H
#define CS_COMMON_H

#include <limits.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "cs_constants.h"

#define CS_OK 0

/// CS_STATIC_ASSERT(condition, message): a compile-time check of an invariant such as "this bitmask has a bit for
/// every parameter". C11's _Static_assert; in C99 (libcanard's fallback) a typedef of an array whose size is -1 when
/// the condition is false. File scope in .c files only: the C99 form names its typedef after the line.
#if defined(__STDC_VERSION__) && __STDC_VERSION__ >= 201112L
#define CS_STATIC_ASSERT(condition, message) _Static_assert(condition, message)
#else
#define CS_STATIC_ASSERT(condition, message) CS_STATIC_ASSERT_AT_LINE_(condition, __LINE__)
#define CS_STATIC_ASSERT_AT_LINE_(condition, line) CS_STATIC_ASSERT_NAMED_(condition, line)
#define CS_STATIC_ASSERT_NAMED_(condition, line) typedef char cs_static_assert_line_##line[(condition) ? 1 : -1]
#endif

/// The number of bits of an unsigned integer member of a struct type, for CS_STATIC_ASSERT on bitmask widths.
#define CS_MEMBER_BITS(type, member) (sizeof(((type *)0)->member) * CHAR_BIT)

#define CS_PI_F 3.14159265358979323846f
#define CS_TWO_PI_F 6.28318530717958647692f

/// Wraps an angle in radians to (-pi, pi]. Input that is not finite or beyond +-1e9 rad is returned unchanged.
static inline float cs_wrap_pi_rad(float angle_rad) {
    if (!(angle_rad == angle_rad) || angle_rad > 1e9f || angle_rad < -1e9f) {
        return angle_rad;
    }
    /* Bounded: one division instead of a loop, then at most one correction each way. */
    float turns = angle_rad / CS_TWO_PI_F;
    float whole = (float)(int32_t)turns;
    float wrapped = angle_rad - whole * CS_TWO_PI_F;
    if (wrapped > CS_PI_F) {
        wrapped -= CS_TWO_PI_F;
    }
    if (wrapped <= -CS_PI_F) {
        wrapped += CS_TWO_PI_F;
    }
    return wrapped;
}

/// Limits value to [lo, hi]; lo <= hi is the caller's duty.
static inline float cs_clamp_f(float value, float lo, float hi) {
    return value < lo ? lo : (value > hi ? hi : value);
}

/// True when value is neither NaN nor infinite (no libm dependency, so it is usable in every port).
static inline bool cs_is_finite_f(float value) {
    return (value == value) && (value <= 3.402823466e38f) && (value >= -3.402823466e38f);
}

/// Parses text as a decimal whole number of at most 20 digits, no sign or spaces, into *out when it is <= max.
/// Returns CS_OK, or CS_ERR_ARGUMENT (*out untouched) for NULL, an empty string, a non-digit or a value above max.
static inline int cs_parse_u64_dec(const char *text, uint64_t max, uint64_t *out) {
    if (text == NULL || out == NULL || text[0] == '\0') {
        return CS_ERR_ARGUMENT;
    }
    uint64_t value = 0u;
    for (size_t i = 0; text[i] != '\0'; i++) { /* bounded: returns after 20 digits at most */
        if (i >= 20u || text[i] < '0' || text[i] > '9') {
            return CS_ERR_ARGUMENT;
        }
        const uint64_t digit = (uint64_t)(text[i] - '0');
        if (digit > max || value > (max - digit) / 10u) { /* digit > max first: max - digit must not wrap */
            return CS_ERR_ARGUMENT;
        }
        value = value * 10u + digit;
    }
    *out = value;
    return CS_OK;
}

#endif
