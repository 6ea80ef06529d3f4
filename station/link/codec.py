"""MAVLink 2 encode/decode with signing for the clusterspace dialect, matching firmware/core/mav_codec.c.

Receiving: a Parser frames one byte stream (pymavlink's parser, CRC checked, signing off inside pymavlink) and a
Verifier applies the signing policy with counters per reason: with a key, a signed packet is accepted only when
its signature matches and its timestamp increases per (sysid, compid, link id) stream (at most MAX_STREAMS
streams); an unsigned packet only when its message id is on the unsigned list. pymavlink's own check is not used:
it records a stream's timestamp before checking the signature, so a forged packet could block a stream.
Sending: Encoder packs and signs with a monotonic 48-bit timestamp in 10 us units.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from station.link.keys import check_key

MAX_STREAMS = 16
TIMESTAMP_MAX = (1 << 48) - 1
MAVLINK_EPOCH_UNIX_S = 1420070400  # 2015-01-01 00:00:00 UTC, the MAVLink signing epoch
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13


def dialect() -> ModuleType:
    """The generated clusterspace dialect module (station.link.dialect.load: raises DialectError when missing)."""
    from station.link.dialect import load  # not at import time: `python -m station.link.dialect` imports this package

    return load()


def unix_timestamp_10us() -> int:
    """Signing time now: 10 us units since the MAVLink epoch (2015-01-01 UTC)."""
    return int((time.time() - MAVLINK_EPOCH_UNIX_S) * 100_000)


@dataclass
class RxCounters:
    accepted: int = 0
    crc_errors: int = 0
    unsigned_rejected: int = 0
    bad_signature: int = 0
    replayed: int = 0
    streams_full: int = 0
    garbage: int = 0  # bytes or frames that are not MAVLink at all (bad prefix, bad length, bad flags)


def default_unsigned_msgids() -> frozenset[int]:
    """Messages accepted unsigned by default: HEARTBEAT only (discovery); everything else must be signed."""
    return frozenset({dialect().MAVLINK_MSG_ID_HEARTBEAT})


class Parser:
    """Frames one byte stream into messages (or bad-data records); no signing policy here."""

    def __init__(self) -> None:
        mav = dialect().MAVLink(None)
        mav.robust_parsing = True
        self._mav = mav

    def feed(self, data: bytes) -> list[Any]:
        out = self._mav.parse_buffer(data)
        return list(out) if out else []


class Verifier:
    """Signing policy of one link (shared by all sources of a CAN link)."""

    def __init__(
        self,
        key: bytes | None,
        unsigned_msgids: Iterable[int] | None = None,
        new_stream_window_10us: int = 0,
        own_system_id: int | None = None,
    ) -> None:
        self._key = None if key is None else check_key(key)
        self._own_sysid = own_system_id
        self._unsigned = default_unsigned_msgids() if unsigned_msgids is None else frozenset(unsigned_msgids)
        self._window = int(new_stream_window_10us)
        self._streams: dict[tuple[int, int, int], int] = {}
        self._newest = 0
        self.counters = RxCounters()

    def accept(self, msg: Any) -> bool:
        """True when msg (from a Parser) passes the policy; counts every rejection by reason."""
        if msg.get_type() == "BAD_DATA":
            if "CRC" in str(getattr(msg, "reason", "")):
                self.counters.crc_errors += 1
            else:
                self.counters.garbage += 1
            return False
        if msg.get_type() == "UNKNOWN" or msg.get_msgId() < 0:
            self.counters.crc_errors += 1  # as the C parser: no CRC extra for an unknown id
            return False
        if msg.get_srcSystem() == self._own_sysid:
            # Only this node sends with its system id: a copy heard back is an echo or a replay of its own packet
            # (and a new stream id would otherwise take a replay window slot).
            self.counters.replayed += 1
            return False
        buf = bytes(msg.get_msgbuf())
        is_signed = buf[0] == 0xFD and bool(buf[2] & IFLAG_SIGNED)
        ok = True
        if self._key is not None:
            if is_signed:
                ok = self._accept_signed(buf, msg.get_srcSystem(), msg.get_srcComponent())
            elif msg.get_msgId() not in self._unsigned:
                self.counters.unsigned_rejected += 1
                ok = False
        if ok:
            self.counters.accepted += 1
        return ok

    def _accept_signed(self, buf: bytes, sysid: int, compid: int) -> bool:
        expected = hashlib.sha256(self._key + buf[:-6]).digest()[:6]  # type: ignore[operator]
        if not hmac.compare_digest(expected, buf[-6:]):
            self.counters.bad_signature += 1
            return False
        link_id = buf[-SIGNATURE_LEN]
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (sysid, compid, link_id)
        last = self._streams.get(stream)
        if last is not None:
            if ts <= last:
                self.counters.replayed += 1
                return False
        else:
            if len(self._streams) >= MAX_STREAMS:
                self.counters.streams_full += 1
                return False
            if self._window > 0 and ts + self._window < self._newest:
                self.counters.replayed += 1
                return False
        self._streams[stream] = ts
        self._newest = max(self._newest, ts)
        return True


@dataclass
class Encoder:
    """Packs messages of one sender (system id, component id, link id) and signs them when a key is given."""

    system_id: int
    component_id: int
    key: bytes | None = None
    link_id: int = 0
    first_seq: int = 0
    clock_10us: Callable[[], int] = unix_timestamp_10us
    _mav: Any = field(init=False, repr=False)
    _last_ts: int | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        for name, value, hi in (("system_id", self.system_id, 255), ("component_id", self.component_id, 255),
                                ("link_id", self.link_id, 255), ("first_seq", self.first_seq, 255)):
            if not 0 <= value <= hi:
                raise ValueError(f"{name} must be 0..{hi}, got {value}")
        self._mav = dialect().MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        self._mav.seq = self.first_seq
        if self.key is not None:
            self._mav.signing.secret_key = check_key(self.key)
            self._mav.signing.link_id = self.link_id
            self._mav.signing.sign_outgoing = True

    @property
    def signing(self) -> bool:
        return self.key is not None

    def encode(self, msg: Any, timestamp_10us: int | None = None) -> bytes:
        """MAVLink 2 bytes of msg; a timestamp not above the previous one is raised to previous + 1."""
        if self.signing:
            ts = self.clock_10us() if timestamp_10us is None else int(timestamp_10us)
            if self._last_ts is not None and ts <= self._last_ts:
                ts = self._last_ts + 1
            if not 0 <= ts <= TIMESTAMP_MAX:
                raise ValueError(f"signing timestamp must be 0..2^48-1 (10 us units), got {ts}")
            self._mav.signing.timestamp = ts
            self._last_ts = ts
        data = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        return data
