"""The radio channel of hil.links.radio in C (hil/native/radio_model.c): the same model, the same interface, the
same bytes and counters for the same seed, so that a lockstep run's native engine (hil.run.engine) moves the robots'
bytes per tick without Python while the station, the rogue node and the spoofers push and receive through this
object at their own pace.

``NativeRadioChannel(config, endpoints, rng)`` takes over the generator's stream: it starts from ``rng``'s PCG64
state and draws what ``RadioChannel`` would draw from it (uniform doubles only), so do not draw from ``rng``
afterwards. Bounds of the C model beside the reference's (hil/native/radio_model.h): each endpoint queues at most
``tx_buffer_bytes / 8 + 64`` packets (a push beyond is a ``RuntimeError``) and each receiver keeps ``inbox_bytes``
of delivered and in-flight bytes (default: 4 s of the channel's bytes, at least 16 KiB; beyond that a packet is
dropped for that receiver and counted in ``inbox_overflow``: the reference keeps everything, which differs only for
a receiver that does not read for seconds, such as a killed station).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Sequence

import numpy as np

from hil import native
from hil.links.radio import RadioConfig, RadioCounters

COUNTER_FIELDS = 10
MIN_INBOX_BYTES = 16384
INBOX_SECONDS = 4.0


def pcg64_words(rng: np.random.Generator) -> tuple[int, int, int, int]:
    """The generator's PCG64 state as the C side's four 64-bit words (state high, low, increment high, low)."""
    state = rng.bit_generator.state
    if state.get("bit_generator") != "PCG64":
        raise ValueError(f"the native models draw numpy's PCG64 stream, got {state.get('bit_generator')}")
    mask = (1 << 64) - 1
    s, inc = state["state"]["state"], state["state"]["inc"]
    return s >> 64, s & mask, inc >> 64, inc & mask


def default_inbox_bytes(config: RadioConfig) -> int:
    """A receiver's inbox: INBOX_SECONDS of the channel's bytes, at least MIN_INBOX_BYTES and two packets."""
    per_s = config.baud / config.bits_per_byte
    return int(max(MIN_INBOX_BYTES, 2 * config.max_packet_bytes, math.ceil(INBOX_SECONDS * per_s)))


class NativeRadioChannel:
    """RadioChannel's interface on the C model (see the module docstring); ``handle`` is the C object's address."""

    def __init__(self, config: RadioConfig, endpoints: Sequence[str], rng: np.random.Generator,
                 inbox_bytes: int | None = None) -> None:
        names = list(endpoints)
        if len(names) < 2 or len(set(names)) != len(names):
            raise ValueError(f"endpoints must be two or more unique names, got {names}")
        self.config = config
        self.endpoints = tuple(names)
        self._index = {name: i for i, name in enumerate(names)}
        self._lib = native.load()
        self.inbox_bytes = default_inbox_bytes(config) if inbox_bytes is None else int(inbox_bytes)
        cfg = native.RadioConfig(
            endpoints=len(names), baud=config.baud, bits_per_byte=config.bits_per_byte, latency_s=config.latency_s,
            turnaround_s=config.turnaround_s, packet_loss_prob=config.packet_loss_prob,
            byte_loss_prob=config.byte_loss_prob, byte_corrupt_prob=config.byte_corrupt_prob,
            tx_buffer_bytes=config.tx_buffer_bytes, max_packet_bytes=config.max_packet_bytes,
            star=1 if config.topology == "star" else 0, inbox_bytes=self.inbox_bytes)
        cfg.rng_words[:] = pcg64_words(rng)
        size = self._lib.hil_radio_sizeof(ctypes.byref(cfg))
        if size == 0:
            raise ValueError(f"the native radio model cannot hold {config} with {len(names)} endpoints (at most "
                             "256 endpoints, 4096-byte packets, 16 MiB buffers)")
        self._mem = native.memory(size)
        self.handle = native.address(self._mem)
        native.check(self._lib.hil_radio_init(self.handle, size, ctypes.byref(cfg)), "hil_radio_init")
        self._out = np.zeros(self.inbox_bytes, dtype=np.uint8)
        self._out_p = native.address(self._out)
        self._counters = np.zeros(COUNTER_FIELDS)
        self._counters_p = native.double_pointer(self._counters)

    def index(self, name: str) -> int:
        """The C model's index of an endpoint; ValueError for an unknown name."""
        try:
            return self._index[name]
        except KeyError:
            raise ValueError(f"unknown radio endpoint {name!r} (known: {', '.join(self.endpoints)})") from None

    def _time_error(self, t_s: float) -> ValueError:
        return ValueError(f"time must be finite and never decrease: got {t_s}")

    def push(self, sender: str, data: bytes, t_s: float) -> int:
        """As RadioChannel.push: queue data from sender at t_s; the bytes queued (the rest overflowed)."""
        data = bytes(data)
        rc = self._lib.hil_radio_push(self.handle, self.index(sender), data, len(data), float(t_s))
        if rc == native.ERRORS["ARGUMENT"].code:
            raise self._time_error(t_s)
        return native.check(rc, f"radio push from {sender}")

    def receive(self, receiver: str, t_s: float) -> bytes:
        """As RadioChannel.receive: the bytes delivered to receiver by t_s and not yet returned."""
        index = self.index(receiver)
        chunks = []
        for _ in range(64):
            n = self._lib.hil_radio_receive(self.handle, index, float(t_s), self._out_p, self.inbox_bytes)
            if n < 0:
                raise self._time_error(t_s)
            chunks.append(self._out[:n].tobytes())
            if n < self.inbox_bytes:
                break
        return b"".join(chunks)

    def advance(self, t_s: float) -> None:
        """As RadioChannel.advance."""
        if self._lib.hil_radio_advance(self.handle, float(t_s)) != 0:
            raise self._time_error(t_s)

    def set_packet_loss(self, prob: float | None) -> None:
        """As RadioChannel.set_packet_loss (None: the configured probability again)."""
        if prob is not None and not (isinstance(prob, int | float) and 0.0 <= prob <= 1.0):
            raise ValueError(f"packet loss probability must be a number in [0, 1], got {prob!r}")
        self._lib.hil_radio_set_packet_loss(self.handle, -1.0 if prob is None else float(prob))

    def utilization(self, t_s: float | None = None) -> float:
        """As RadioChannel.utilization."""
        return float(self._lib.hil_radio_utilization(self.handle, math.nan if t_s is None else float(t_s)))

    def queued_bytes(self, sender: str) -> int:
        """As RadioChannel.queued_bytes."""
        return int(self._lib.hil_radio_queued_bytes(self.handle, self.index(sender)))

    @property
    def counters(self) -> RadioCounters:
        """RadioCounters now (a fresh copy each time)."""
        self._lib.hil_radio_counters(self.handle, self._counters_p)
        c = self._counters.tolist()
        return RadioCounters(int(c[0]), int(c[1]), int(c[2]), int(c[3]), int(c[4]), int(c[5]), int(c[6]), int(c[7]),
                             c[8])

    @property
    def inbox_overflow(self) -> int:
        """Packets dropped for a receiver whose inbox was full (the C model's bound; see the module docstring)."""
        self._lib.hil_radio_counters(self.handle, self._counters_p)
        return int(self._counters[9])


__all__ = ["NativeRadioChannel", "default_inbox_bytes", "pcg64_words"]
