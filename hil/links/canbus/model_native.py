"""The CAN FD bus model of hil.links.canbus.model in C (hil/native/canbus_model.c): the same arbitration, frame times,
deliveries and candump lines for the same calls, so that a lockstep run's native engine (hil.run.engine) moves the
robots' frames per tick without Python; the station, the rogue and the spoofers push and receive through this
object. The log is written by the C side to the file's descriptor (it flushes the TextIO first), in blocks and at
``flush()``. Bounds (hil/native/canbus_model.h): ``queue_frames`` queued per node (a push beyond is a RuntimeError)
and ``inbox_frames`` delivered and not taken per node (the oldest dropped beyond: only a node that stops reading).
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import TextIO

import numpy as np

from hil import native
from hil.links.canbus.model import CanModelCounters

DATAGRAM_BYTES = 72
QUEUE_FRAMES = 2048
INBOX_FRAMES = 4096


class NativeCanBusModel:
    """CanBusModel's interface on the C model (see the module docstring); ``handle`` is the C object's address."""

    def __init__(self, nodes: Sequence[str], bitrate: int, data_bitrate: int, log: TextIO | None = None,
                 queue_frames: int = QUEUE_FRAMES, inbox_frames: int = INBOX_FRAMES) -> None:
        names = list(nodes)
        if len(names) < 2 or len(set(names)) != len(names):
            raise ValueError(f"nodes must be two or more unique names, got {names}")
        if bitrate <= 0 or data_bitrate <= 0:
            raise ValueError(f"bitrates must be > 0, got {bitrate} and {data_bitrate}")
        if len(names) > native.MAX_NODES:
            raise ValueError(f"the native CAN model holds at most {native.MAX_NODES} nodes, got {len(names)}")
        self.nodes = tuple(names)
        self.bitrate = int(bitrate)
        self.data_bitrate = int(data_bitrate)
        self.inbox_frames = int(inbox_frames)
        self._index = {name: i for i, name in enumerate(names)}
        self._lib = native.load()
        self._log = log
        if log is not None:
            log.flush()  # what the TextIO holds goes first; from now on the C side writes to its descriptor
        cfg = native.CanBusConfig(nodes=len(names), bitrate=self.bitrate, data_bitrate=self.data_bitrate,
                                  queue_frames=int(queue_frames), inbox_frames=self.inbox_frames,
                                  log_fd=log.fileno() if log is not None else -1)
        for rank, name in enumerate(sorted(names)):  # ties in arbitration go to the name that sorts first
            cfg.name_rank[self._index[name]] = rank
        size = self._lib.hil_canbus_sizeof(ctypes.byref(cfg))
        if size == 0:
            raise ValueError(f"the native CAN model cannot hold {len(names)} nodes at {bitrate}/{data_bitrate} bit/s")
        self._mem = native.memory(size)
        self.handle = native.address(self._mem)
        native.check(self._lib.hil_canbus_init(self.handle, size, ctypes.byref(cfg)), "hil_canbus_init")
        self._out = np.zeros((self.inbox_frames, DATAGRAM_BYTES), dtype=np.uint8)
        self._lengths = np.zeros(self.inbox_frames, dtype=np.uint8)
        self._counters = np.zeros(5)
        self._sent = np.zeros(len(names))

    def index(self, name: str) -> int:
        """The C model's index of a node; ValueError for an unknown name."""
        try:
            return self._index[name]
        except KeyError:
            raise ValueError(f"unknown CAN node {name!r} (known: {', '.join(self.nodes)})") from None

    def push(self, sender: str, raw: bytes, t_s: float) -> bool:
        """As CanBusModel.push: queue one datagram; False (counted) when it is not a valid frame."""
        raw = bytes(raw)
        rc = self._lib.hil_canbus_push(self.handle, self.index(sender), raw, len(raw), float(t_s))
        if rc == native.ERRORS["ARGUMENT"].code:
            raise ValueError(f"time must never decrease: got {t_s}")
        return bool(native.check(rc, f"CAN push from {sender}"))

    def receive(self, node: str, t_s: float) -> list[bytes]:
        """As CanBusModel.receive: the datagrams delivered to node by t_s and not yet returned, in bus order."""
        index = self.index(node)
        out: list[bytes] = []
        for _ in range(64):
            n = self._lib.hil_canbus_receive(self.handle, index, float(t_s), native.address(self._out),
                                             native.address(self._lengths), self.inbox_frames)
            if n < 0:
                raise ValueError(f"time must never decrease: got {t_s}")
            out += [self._out[i, :self._lengths[i]].tobytes() for i in range(n)]
            if n < self.inbox_frames:
                break
        return out

    def advance(self, t_s: float) -> None:
        """As CanBusModel.advance."""
        rc = self._lib.hil_canbus_advance(self.handle, float(t_s))
        if rc == native.ERRORS["ARGUMENT"].code:
            raise ValueError(f"time must never decrease: got {t_s}")
        native.check(rc, "CAN bus log write")

    def utilization(self) -> float:
        """As CanBusModel.utilization."""
        return float(self._lib.hil_canbus_utilization(self.handle))

    def flush(self) -> None:
        """Write the log lines the C side still holds."""
        native.check(self._lib.hil_canbus_flush(self.handle), "CAN bus log write")

    @property
    def counters(self) -> CanModelCounters:
        """CanModelCounters now (a fresh copy each time)."""
        self._lib.hil_canbus_counters(self.handle, native.double_pointer(self._counters),
                                      native.double_pointer(self._sent))
        c = self._counters.tolist()
        return CanModelCounters(int(c[0]), int(c[1]), int(c[2]), c[3],
                                {name: int(v) for name, v in zip(self.nodes, self._sent.tolist(), strict=True)})

    @property
    def inbox_overflow(self) -> int:
        """Frames dropped for a node whose inbox was full (the C model's bound)."""
        self._lib.hil_canbus_counters(self.handle, native.double_pointer(self._counters), None)
        return int(self._counters[4])


__all__ = ["NativeCanBusModel"]
