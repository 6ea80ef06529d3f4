/// clusterspace HIL native core: the per-tick hot paths of the lockstep loop, called from Python with ctypes
/// (hil/native.py). Every function works on memory the caller supplies (sizes from the *_sizeof functions), keeps no
/// state outside it, never allocates and returns the firmware's error codes (cs_common.h): CS_OK or a count on
/// success, a negative CS_ERR_* on failure, which the Python side reads from the same table (station.constants).
#ifndef HIL_NATIVE_H
#define HIL_NATIVE_H

#include <stddef.h>
#include <stdint.h>

#include "cs_common.h"

#if defined(__GNUC__)
#define HIL_API __attribute__((visibility("default")))
#else
#define HIL_API
#endif

/// 3: the error codes are the firmware's CS_ERR_* (2 had codes of its own).
#define HIL_NATIVE_ABI_VERSION 3

/// Returns HIL_NATIVE_ABI_VERSION of the sources the library was built from.
HIL_API int hil_native_abi_version(void);

#endif
