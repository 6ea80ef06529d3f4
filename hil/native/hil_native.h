/// clusterspace HIL native core: the per-tick hot paths of the lockstep loop, called from Python with ctypes
/// (hil/native.py). Every function works on memory the caller supplies (sizes from the *_sizeof functions), keeps no
/// state outside it, never allocates and returns a negative HIL_ERR_* code on failure.
#ifndef HIL_NATIVE_H
#define HIL_NATIVE_H

#include <stddef.h>
#include <stdint.h>

#if defined(__GNUC__)
#define HIL_API __attribute__((visibility("default")))
#else
#define HIL_API
#endif

#define HIL_NATIVE_ABI_VERSION 2

#define HIL_OK 0
#define HIL_ERR_ARGUMENT (-1)  ///< NULL pointer, robot index out of range, detached robot, bad value.
#define HIL_ERR_TIMEOUT (-2)   ///< A bounded wait ended before the firmware answered.
#define HIL_ERR_CLOSED (-3)    ///< The firmware closed its HIL link.
#define HIL_ERR_IO (-4)        ///< A read or write failed (errno tells why).
#define HIL_ERR_PROTOCOL (-5)  ///< The firmware answered for another simulated time.
#define HIL_ERR_CAPACITY (-6)  ///< An output buffer is too small.

/// Returns HIL_NATIVE_ABI_VERSION of the sources the library was built from.
HIL_API int hil_native_abi_version(void);

#endif
