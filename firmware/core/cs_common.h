/// clusterspace firmware: definitions shared by every core module.
/// Error convention (libcanard style): functions that can fail return int, negative on error, >= 0 on success
/// (often a count). Functions that cannot fail return void. All floating point is single precision (Cortex-M4F).
#ifndef CS_COMMON_H
#define CS_COMMON_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define CS_OK 0
#define CS_ERR_ARGUMENT (-2)   ///< A pointer was NULL or a value was out of range or not finite.
#define CS_ERR_CAPACITY (-3)   ///< A fixed-size buffer or table is full.
#define CS_ERR_STATE (-4)      ///< The call is not valid in the module's present state.
#define CS_ERR_NOT_FOUND (-5)  ///< No such name, id or entry.
#define CS_ERR_REJECTED (-6)   ///< Input was well-formed but refused (bad signature, replay, policy).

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
        if (value > (max - digit) / 10u) {
            return CS_ERR_ARGUMENT;
        }
        value = value * 10u + digit;
    }
    *out = value;
    return CS_OK;
}

#endif
