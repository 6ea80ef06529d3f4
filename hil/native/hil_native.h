/// clusterspace HIL native core: the per-tick hot paths of the lockstep loop, called from Python with ctypes
/// (hil/native.py). Every function works on memory the caller supplies (sizes from the *_sizeof functions), keeps no
/// state outside it, never allocates and returns the firmware's error codes (cs_common.h): CS_OK or a count on
/// success, a negative CS_ERR_* on failure, which the Python side reads from the same table (station.constants).
#ifndef HIL_NATIVE_H
#define HIL_NATIVE_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "cs_common.h"

#if defined(__GNUC__)
#define HIL_API __attribute__((visibility("default")))
#else
#define HIL_API
#endif

/// 5: the lockstep engine and the C models (radio, CAN bus, sensors, evasive target); 4: a lockstep table holds
/// CS_MAX_COMMANDED_ROBOTS (32) links, the rows hil_lockstep_send and _collect take (3 held 8); 3: the error codes
/// are the firmware's CS_ERR_* (2 had codes of its own).
#define HIL_NATIVE_ABI_VERSION 5
/// The structs whose layout Python mirrors with ctypes (hil_native_struct_sizes, in this order): hil_radio_config_t,
/// hil_canbus_config_t, hil_sensors_config_t, hil_engine_config_t, hil_engine_outputs_t, cs_lib_options_t.
#define HIL_NATIVE_STRUCTS 6u

#define HIL_PI 3.14159265358979323846  ///< the double nearest pi: Python's math.pi

/// hil/model/targets.py wrap_pi: the angle wrapped to (-pi, pi] as math.remainder(angle, 2 pi) computes it (an
/// exact operation, so libm's gives the same bits), -pi becoming pi.
static inline double hil_wrap_pi(double angle_rad) {
    const double wrapped = remainder(angle_rad, 2.0 * HIL_PI);
    return wrapped == -HIL_PI ? HIL_PI : wrapped;
}

/// Returns HIL_NATIVE_ABI_VERSION of the sources the library was built from.
HIL_API int hil_native_abi_version(void);

/// Writes the sizes of the HIL_NATIVE_STRUCTS mirrored structs into out[0..count). Returns their number, or
/// CS_ERR_ARGUMENT for NULL or count below it.
HIL_API int hil_native_struct_sizes(size_t *out, size_t count);

#endif
