"""The HIL's native core (build/hil/libhilnative.so, sources in hil/native/), loaded with ctypes.

The library holds the lockstep loop's hot path: the engine that runs whole ticks (hil/native/engine.h), its models
(radio, CAN bus, sensors, evasive target: the C twins of hil.links and hil.model, which stay their references) and
the HIL link's framing. It links the firmware library (build/hil/libcsrobot.so, firmware/ports/lib: the firmware
core stepped in-process), whose cs_lib_* functions it exports through the same handle. ``load()`` opens it and
declares the signatures of its functions; a missing or stale library is a ``NativeLibraryError`` that says how to
build it, never a ctypes traceback. The ctypes structs below mirror the C ones (``load`` checks their sizes).
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

import numpy as np

from hil import artifacts
from station.constants import ERRORS

LIBRARY_ENV = "CLUSTERSPACE_HIL_NATIVE"  # another build of the library (make test runs one under ASan and UBSan)
ABI_VERSION = 5  # hil_native_abi_version() of the sources this module was written against
LIB_ABI_VERSION = 1  # cs_lib_abi_version() of firmware/ports/lib/robot_lib.h

_c_double_p = ctypes.POINTER(ctypes.c_double)
_c_int_p = ctypes.POINTER(ctypes.c_int)
_c_u8_p = ctypes.POINTER(ctypes.c_uint8)
_c_i64_p = ctypes.POINTER(ctypes.c_int64)
_c_size_p = ctypes.POINTER(ctypes.c_size_t)
_c_vp = ctypes.c_void_p
_c_int = ctypes.c_int
_c_double = ctypes.c_double
_c_size = ctypes.c_size_t

MAX_NODES = 256  # HIL_CANBUS_MAX_NODES


class RadioConfig(ctypes.Structure):
    """hil_radio_config_t (hil/native/radio_model.h)."""

    _fields_ = [("endpoints", _c_int), ("baud", _c_int), ("bits_per_byte", _c_int), ("latency_s", _c_double),
                ("turnaround_s", _c_double), ("packet_loss_prob", _c_double), ("byte_loss_prob", _c_double),
                ("byte_corrupt_prob", _c_double), ("tx_buffer_bytes", _c_int), ("max_packet_bytes", _c_int),
                ("star", _c_int), ("inbox_bytes", _c_int), ("rng_words", ctypes.c_uint64 * 4)]


class CanBusConfig(ctypes.Structure):
    """hil_canbus_config_t (hil/native/canbus_model.h)."""

    _fields_ = [("nodes", _c_int), ("bitrate", _c_int), ("data_bitrate", _c_int), ("queue_frames", _c_int),
                ("inbox_frames", _c_int), ("log_fd", _c_int), ("name_rank", _c_int * MAX_NODES)]


class SensorsConfig(ctypes.Structure):
    """hil_sensors_config_t (hil/native/sensors_model.h)."""

    _fields_ = [("robots", _c_int), ("has_target", _c_int), ("plan_polls", _c_int),
                ("encoder_counts_per_rev", _c_int), ("world_counts_per_rev", _c_int),
                ("gyro_walk_radps_per_sqrt_s", _c_double), ("gyro_noise_std_radps", _c_double),
                ("compass_offset_rad", _c_double), ("compass_noise_std_rad", _c_double),
                ("uwb_latency_us", ctypes.c_int64), ("uwb_sigma_m", _c_double), ("uwb_dropout_prob", _c_double),
                ("uwb_outlier_prob", _c_double), ("uwb_outlier_sigma_m", _c_double)]


class EngineConfig(ctypes.Structure):
    """hil_engine_config_t (hil/native/engine.h)."""

    _fields_ = [("abi", _c_int), ("robots", _c_int), ("tick_us", ctypes.c_int64), ("n_sub", _c_int),
                ("h_s", _c_double), ("decay_n", _c_double), ("weights", _c_double_p), ("sub_offsets_us", _c_double_p),
                ("max_wheel_speed_radps", _c_double), ("wheel_radius_m", _c_double), ("track_width_m", _c_double),
                ("initial_poses", _c_double_p), ("target_kind", _c_int), ("target_xy", _c_double * 2),
                ("target_state", _c_double * 4), ("target_params", _c_double * 4), ("target_plan_steps", _c_int),
                ("obstacles", _c_int), ("obstacle_xy", _c_double_p), ("pairs", _c_int), ("pair_a", _c_double_p),
                ("pair_b", _c_double_p), ("pair_limit_m", _c_double_p), ("pair_avoid_m", _c_double_p),
                ("pair_group", _c_int_p), ("link", _c_int), ("radio", _c_vp), ("canbus", _c_vp),
                ("radio_inbox_bytes", _c_int), ("can_inbox_frames", _c_int), ("endpoint", _c_int_p),
                ("sensors", _c_vp), ("output_ticks", _c_int), ("max_fixes_per_tick", _c_int),
                ("timeout_ms", _c_int)]


class EngineOutputs(ctypes.Structure):
    """hil_engine_outputs_t (hil/native/engine.h)."""

    _fields_ = [("counts", _c_i64_p), ("records", _c_double_p), ("fixes", _c_double_p), ("contacts", _c_double_p),
                ("violations", _c_double_p), ("failsafes", _c_double_p), ("capacity", ctypes.c_int64 * 5),
                ("monitor", _c_double_p), ("robot_outputs", _c_double_p), ("timing", _c_double_p),
                ("state", _c_double_p)]


class ParamDef(ctypes.Structure):
    """cs_param_def_t (firmware/core/params.h): one row of the firmware's parameter table."""

    _fields_ = [("name", ctypes.c_char_p), ("min", ctypes.c_float), ("max", ctypes.c_float),
                ("default_value", ctypes.c_float)]


class LibOptions(ctypes.Structure):
    """cs_lib_options_t (firmware/ports/lib/robot_lib.h)."""

    _fields_ = [("robot_id", ctypes.c_uint8), ("key", _c_u8_p), ("use_radio", ctypes.c_bool),
                ("use_can", ctypes.c_bool), ("sign_base_10us", ctypes.c_uint64), ("boot_nonce", ctypes.c_uint32)]


_STRUCTS = (RadioConfig, CanBusConfig, SensorsConfig, EngineConfig, EngineOutputs, LibOptions)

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
    "hil_native_struct_sizes": (_c_int, [_c_size_p, _c_size]),
    "hil_pcg64_doubles": (_c_int, [ctypes.POINTER(ctypes.c_uint64), _c_double_p, _c_size]),
    "hil_radio_sizeof": (_c_size, [ctypes.POINTER(RadioConfig)]),
    "hil_radio_init": (_c_int, [_c_vp, _c_size, ctypes.POINTER(RadioConfig)]),
    "hil_radio_push": (_c_int, [_c_vp, _c_int, ctypes.c_char_p, _c_size, _c_double]),
    "hil_radio_receive": (_c_int, [_c_vp, _c_int, _c_double, _c_vp, _c_size]),
    "hil_radio_advance": (_c_int, [_c_vp, _c_double]),
    "hil_radio_set_packet_loss": (_c_int, [_c_vp, _c_double]),
    "hil_radio_counters": (_c_int, [_c_vp, _c_double_p]),
    "hil_radio_utilization": (_c_double, [_c_vp, _c_double]),
    "hil_radio_queued_bytes": (_c_int, [_c_vp, _c_int]),
    "hil_canbus_sizeof": (_c_size, [ctypes.POINTER(CanBusConfig)]),
    "hil_canbus_init": (_c_int, [_c_vp, _c_size, ctypes.POINTER(CanBusConfig)]),
    "hil_canbus_push": (_c_int, [_c_vp, _c_int, ctypes.c_char_p, _c_size, _c_double]),
    "hil_canbus_receive": (_c_int, [_c_vp, _c_int, _c_double, _c_vp, _c_vp, _c_size]),
    "hil_canbus_advance": (_c_int, [_c_vp, _c_double]),
    "hil_canbus_counters": (_c_int, [_c_vp, _c_double_p, _c_double_p]),
    "hil_canbus_utilization": (_c_double, [_c_vp]),
    "hil_canbus_flush": (_c_int, [_c_vp]),
    "hil_sensors_sizeof": (_c_size, [ctypes.POINTER(SensorsConfig)]),
    "hil_sensors_init": (_c_int, [_c_vp, _c_size, ctypes.POINTER(SensorsConfig), _c_double_p]),
    "hil_sensors_plan": (_c_int, [_c_vp, _c_int, _c_vp, _c_double_p, _c_double_p, _c_double_p]),
    "hil_sensors_planned": (_c_int, [_c_vp]),
    "hil_sensors_poll_arrays": (_c_int, [_c_vp, ctypes.c_int64, _c_double_p, _c_double_p, _c_double_p, _c_double,
                                         _c_double, _c_double, _c_double, _c_i64_p, _c_double_p, _c_double_p,
                                         _c_double_p, ctypes.POINTER(ctypes.c_uint32)]),
    "hil_sensors_counters": (_c_int, [_c_vp, _c_double_p, _c_double_p]),
    "hil_evasive_advance_substeps": (_c_int, [_c_double_p, _c_double_p, _c_double, _c_double_p, _c_int, _c_double_p,
                                              _c_int, _c_double_p]),
    "hil_engine_config_sizeof": (_c_size, []),
    "hil_engine_sizeof": (_c_size, [ctypes.POINTER(EngineConfig)]),
    "hil_engine_init": (_c_int, [_c_vp, _c_size, ctypes.POINTER(EngineConfig)]),
    "hil_engine_outputs": (_c_int, [_c_vp, ctypes.POINTER(EngineOutputs)]),
    "hil_engine_attach_fds": (_c_int, [_c_vp, _c_int, _c_int, _c_int, _c_int, _c_int, _c_int]),
    "hil_engine_attach_lib": (_c_int, [_c_vp, _c_int, _c_vp]),
    "hil_engine_detach": (_c_int, [_c_vp, _c_int]),
    "hil_engine_attach_duties": (_c_int, [_c_vp, _c_int, _c_double, _c_double]),
    "hil_engine_block_fixes": (_c_int, [_c_vp, ctypes.c_uint64, _c_int]),
    "hil_engine_plan_target": (_c_int, [_c_vp, _c_int, _c_double_p, _c_double_p]),
    "hil_engine_target_planned": (_c_int, [_c_vp]),
    "hil_engine_begin_tick": (_c_int, [_c_vp]),
    "hil_engine_collect": (_c_int, [_c_vp]),
    "hil_engine_step_world": (_c_int, [_c_vp]),
    "hil_engine_advance": (_c_int, [_c_vp, _c_int]),
    "hil_engine_finish": (_c_int, [_c_vp]),
    "hil_engine_error": (_c_int, [_c_vp, _c_int_p, _c_int_p, _c_i64_p]),
    "hil_engine_delivered": (_c_int, [_c_vp, _c_int, ctypes.POINTER(_c_u8_p), ctypes.POINTER(_c_u8_p), _c_size_p]),
    "hil_engine_sent": (_c_int, [_c_vp, _c_int, ctypes.POINTER(_c_u8_p), ctypes.POINTER(_c_u8_p), _c_size_p]),
    "hil_engine_world": (_c_int, [_c_vp, _c_double_p, _c_double_p, _c_double_p]),
    "cs_lib_abi_version": (_c_int, []),
    "cs_params_def": (ctypes.POINTER(ParamDef), [_c_size]),
    "cs_lib_robot_sizeof": (_c_size, []),
    "cs_lib_robot_init": (_c_int, [_c_vp, ctypes.POINTER(LibOptions)]),
    "cs_lib_robot_step": (_c_int, [_c_vp, ctypes.c_char_p, _c_size, ctypes.c_char_p, _c_size, _c_vp, _c_vp, _c_size]),
}


MAX_FIRMWARE_PARAMS = 256  # a bound on the table's rows read (it has CS_PARAM_COUNT)


def firmware_params(lib: ctypes.CDLL | None = None) -> dict[str, tuple[float, float, float]]:
    """The firmware's parameter table (firmware/core/params.c, read out of the firmware library through
    cs_params_def): name -> (min, max, default) as the firmware holds them (float32 values)."""
    lib = load() if lib is None else lib
    table = {}
    for index in range(MAX_FIRMWARE_PARAMS):
        row = lib.cs_params_def(index)
        if not row:
            break
        d = row.contents
        table[d.name.decode()] = (d.min, d.max, d.default_value)
    return table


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
    if lib.hil_native_abi_version() != ABI_VERSION or lib.cs_lib_abi_version() != LIB_ABI_VERSION:
        raise NativeLibraryError(f"{path} is ABI {lib.hil_native_abi_version()} (firmware library "
                                 f"{lib.cs_lib_abi_version()}), this code needs {ABI_VERSION} ({LIB_ABI_VERSION}): "
                                 "rebuild it with `make firmware`")
    sizes = (ctypes.c_size_t * len(_STRUCTS))()
    lib.hil_native_struct_sizes(sizes, len(_STRUCTS))
    for struct, size in zip(_STRUCTS, sizes, strict=True):
        if ctypes.sizeof(struct) != size:
            raise NativeLibraryError(f"{path}: {struct.__name__} is {size} bytes in C, {ctypes.sizeof(struct)} here: "
                                     "rebuild it with `make firmware`")
    return lib


def double_pointer(array: object) -> object:
    """A ``double *`` to a C-contiguous float64 numpy array's data (the caller keeps the array alive)."""
    return array.ctypes.data_as(_c_double_p)  # type: ignore[attr-defined]


def int_pointer(array: object) -> object:
    """An ``int *`` to a C-contiguous int32 (C int) numpy array's data (the caller keeps the array alive)."""
    return array.ctypes.data_as(_c_int_p)  # type: ignore[attr-defined]


def memory(size: int) -> np.ndarray:
    """Zeroed caller memory of size bytes for a native object (calloc'd by numpy: pages it never touches cost
    nothing); keep the array alive as long as the object, and pass ``address(array)``."""
    return np.zeros(max(int(size), 1), dtype=np.uint8)


def address(array: np.ndarray) -> int:
    """The address of a numpy array's first byte, for a ``void *`` argument."""
    return int(array.ctypes.data)


def check(code: int, what: str) -> int:
    """code when it is >= 0, else RuntimeError naming what failed with the C error's name (a broken invariant of
    the caller: user mistakes are refused with ValueError before anything reaches C)."""
    if code < 0:
        names = {e.code: name for name, e in ERRORS.items()}
        raise RuntimeError(f"{what} failed with CS_ERR_{names.get(code, code)}")
    return code
