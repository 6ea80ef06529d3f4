"""The HIL's native core (build/hil/libhilnative.so, sources in hil/native/), loaded with ctypes.

The library holds the lockstep loop's per-tick hot paths; the Python classes that use it (``hil.links.lockstep``,
``hil.model.world``) keep their interfaces. ``load()`` opens it and declares the signatures of its functions; a missing
or stale library is a ``NativeLibraryError`` that says how to build it, never a ctypes traceback.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

from hil import artifacts

LIBRARY_ENV = "CLUSTERSPACE_HIL_NATIVE"  # another build of the library (make test runs one under ASan and UBSan)
ABI_VERSION = 3  # hil_native_abi_version() of the sources this module was written against

_c_double_p = ctypes.POINTER(ctypes.c_double)
_c_int_p = ctypes.POINTER(ctypes.c_int)

# name: (restype, argtypes)
_SIGNATURES: dict[str, tuple[object, list[object]]] = {
    "hil_native_abi_version": (ctypes.c_int, []),
    "hil_lockstep_sizeof": (ctypes.c_size_t, []),
    "hil_lockstep_init": (ctypes.c_int, [ctypes.c_void_p]),
    "hil_lockstep_attach": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int]),
    "hil_lockstep_detach": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int]),
    "hil_lockstep_encode": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, _c_double_p, ctypes.c_char_p,
                                           ctypes.c_size_t]),
    "hil_lockstep_feed": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t,
                                         _c_double_p, ctypes.c_size_t]),
    "hil_lockstep_counters": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_uint32)]),
    "hil_lockstep_send": (ctypes.c_int, [ctypes.c_void_p, _c_double_p, ctypes.c_int, _c_int_p]),
    "hil_lockstep_collect": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_uint64, ctypes.c_int, _c_double_p,
                                            _c_int_p]),
    "hil_world_substeps": (ctypes.c_int, [ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double, _c_double_p,
                                          ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                          _c_double_p, _c_double_p, _c_double_p, _c_double_p, _c_double_p,
                                          _c_double_p, _c_double_p, _c_double_p, _c_double_p]),
    "hil_world_contacts": (ctypes.c_int, [ctypes.c_int, ctypes.c_int, _c_double_p, _c_double_p, ctypes.c_int,
                                          _c_double_p, _c_double_p, _c_double_p, _c_double_p, _c_double_p,
                                          _c_double_p, ctypes.c_int]),
}


class NativeLibraryError(RuntimeError):
    """The native library is missing, cannot be loaded, or is older than this Python code."""


def load(path: Path | None = None) -> ctypes.CDLL:
    """Open the library (``path``, else $CLUSTERSPACE_HIL_NATIVE, else the first built one, hil.artifacts) and declare
    its functions; raises NativeLibraryError with the fix when it cannot."""
    if path is None:
        override = os.environ.get(LIBRARY_ENV)
        path = Path(override) if override else artifacts.find(artifacts.NATIVE_LIBRARY)
    if not path.is_file():
        raise NativeLibraryError(f"no HIL native library at {path}: build it with `make firmware` in a checkout (pip "
                                 "install builds it when a C compiler is there: install gcc and reinstall)")
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeLibraryError(f"cannot load {path}: {exc}; rebuild it with `make firmware`") from None
    for name, (restype, argtypes) in _SIGNATURES.items():
        try:
            fn = getattr(lib, name)
        except AttributeError:
            raise NativeLibraryError(f"{path} has no {name}: it is stale, rebuild it with `make firmware`") from None
        fn.restype = restype
        fn.argtypes = argtypes
    if lib.hil_native_abi_version() != ABI_VERSION:
        raise NativeLibraryError(f"{path} is ABI {lib.hil_native_abi_version()}, this code needs {ABI_VERSION}: "
                                 "rebuild it with `make firmware`")
    return lib


def double_pointer(array: object) -> object:
    """A ``double *`` to a C-contiguous float64 numpy array's data (the caller keeps the array alive)."""
    return array.ctypes.data_as(_c_double_p)  # type: ignore[attr-defined]
