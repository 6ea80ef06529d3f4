"""MAVLink 2 encode/decode with signing for the clusterspace dialect, matching firmware/core/mav_codec.c.

Receiving: a Parser frames one byte stream and a Verifier applies the signing policy, both counting every drop by
reason. The Parser resynchronises as the firmware's does: a header with unknown incompatibility flags, a message id
outside the dialect or a payload length impossible for its id is dropped at once; a complete frame with a bad CRC,
and the signature block of a frame whose signature does not match its sender's key, are searched again for the next
start byte, so a fake or truncated header never takes the genuine packets after it along (pymavlink's own parser
swallows the length a header claims). Frames are decoded by pymavlink. The Verifier: with a key, a signed packet is
accepted only when its signature matches the key of its sender (the link key, or a key of its own for a source such
as the positioning system), its timestamp increases per (sysid, compid, link id) stream (at most MAX_STREAMS
streams) and a new stream is not older than the receiver's window; an unsigned packet only when its message id is
on the unsigned list. pymavlink's own check is not used: it records a stream's timestamp before checking the
signature, so a forged packet could block a stream.
Sending: Encoder packs and signs with a monotonic 48-bit timestamp in 10 us units.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from station.link.keys import check_key

MAX_STREAMS = 16
TIMESTAMP_MAX = (1 << 48) - 1
MAVLINK_EPOCH_UNIX_S = 1420070400  # 2015-01-01 00:00:00 UTC, the MAVLink signing epoch
IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13
STX_V2 = 0xFD
HEADER_LEN = 10
CRC_LEN = 2
# Reasons a Parser drops bytes (Dropped.reason): "junk" counts bytes outside any frame, the others one frame each.
DROP_REASONS = ("crc", "unknown_msgid", "bad_flags", "bad_length", "bad_signature", "junk")


def dialect() -> ModuleType:
    """The generated clusterspace dialect module (station.link.dialect.load: raises DialectError when missing)."""
    from station.link.dialect import load  # not at import time: `python -m station.link.dialect` imports this package

    return load()


def unix_timestamp_10us() -> int:
    """Signing time now: 10 us units since the MAVLink epoch (2015-01-01 UTC)."""
    return int((time.time() - MAVLINK_EPOCH_UNIX_S) * 100_000)


@dataclass
class RxCounters:
    """Drops by reason, as cs_mav_rx_counters_t (too_old: a new stream older than the receiver's window)."""

    accepted: int = 0
    crc_errors: int = 0
    unknown_msgid: int = 0
    bad_flags: int = 0
    bad_length: int = 0
    unsigned_rejected: int = 0
    bad_signature: int = 0
    replayed: int = 0
    too_old: int = 0
    streams_full: int = 0
    garbage: int = 0  # bytes outside any frame (no start byte)


def default_unsigned_msgids() -> frozenset[int]:
    """Messages accepted unsigned by default: HEARTBEAT only (discovery); everything else must be signed."""
    return frozenset({dialect().MAVLINK_MSG_ID_HEARTBEAT})


class Dropped:
    """What a Parser dropped: reason (one of DROP_REASONS), the bytes, and for "junk" their count."""

    __slots__ = ("data", "reason")

    def __init__(self, reason: str, data: bytes) -> None:
        self.reason = reason
        self.data = data

    def get_type(self) -> str:
        return "BAD_DATA"

    def get_msgbuf(self) -> bytes:
        return self.data


def signature_matches(key: bytes, frame: bytes) -> bool:
    """Whether the signed MAVLink 2 frame carries key's signature (SHA-256 over key + frame, first 6 bytes)."""
    expected = hashlib.sha256(key + frame[:-6]).digest()[:6]
    return hmac.compare_digest(expected, frame[-6:])


def signature_timestamp(msg: Any) -> int | None:
    """The 48-bit signing timestamp (10 us units) of a parsed signed packet, None when it is unsigned."""
    buf = bytes(msg.get_msgbuf())
    if len(buf) < HEADER_LEN + CRC_LEN + SIGNATURE_LEN or buf[0] != STX_V2 or not buf[2] & IFLAG_SIGNED:
        return None
    return int.from_bytes(buf[-12:-6], "little")


class Parser:
    """Frames one byte stream into messages and Dropped records (see the module docstring); no replay policy here.
    The headers dropped again inside a dropped frame's bytes (searched for the next start byte: random payload bytes)
    give no record; frames with a valid header found there are given as any (a CRC error, or the message), except
    that a frame starting in the signature block of a frame whose CRC matched and failing its own CRC gives none: on
    a clean link those bytes are a signature, a start byte and a plausible header in it are chance.

    key_for(sysid) gives the key a signed frame from sysid must carry (None: signatures are not checked here), so
    that the signature block of a frame that fails it is searched again for the next start byte.
    """

    def __init__(self, key_for: Callable[[int], bytes | None] | None = None) -> None:
        d = dialect()
        self._mav = d.MAVLink(None)
        self._max_len = {msgid: cls.unpacker.size for msgid, cls in d.mavlink_map.items()}
        self._key_for = key_for
        self._buf = bytearray()
        self._seen = 0  # bytes of buf already part of a dropped frame: skipped again without counting as junk
        self._verified = 0  # bytes of buf in a frame whose CRC matched: a frame starting there is no CRC error

    def feed(self, data: bytes) -> list[Any]:
        buf = self._buf
        buf += data
        out: list[Any] = []
        pos, end, seen, verified = 0, len(buf), self._seen, self._verified
        while pos < end:  # every pass moves pos forward or breaks
            start = buf.find(STX_V2, pos)
            if start < 0:
                start = end
            if start > max(pos, seen):
                out.append(Dropped("junk", bytes(buf[max(pos, seen):start])))
            pos = start
            if end - pos < HEADER_LEN:
                break
            length, flags = buf[pos + 1], buf[pos + 2]
            msgid = buf[pos + 7] | (buf[pos + 8] << 8) | (buf[pos + 9] << 16)
            longest = self._max_len.get(msgid)
            reason = ("bad_flags" if flags & ~IFLAG_SIGNED else "unknown_msgid" if longest is None
                      else "bad_length" if length == 0 or length > longest else None)
            if reason is not None:  # dropped at once: the next start byte may be inside this header
                if pos >= seen:  # not the random bytes of a dropped frame found again
                    out.append(Dropped(reason, bytes(buf[pos:pos + HEADER_LEN])))
                seen = max(seen, pos + HEADER_LEN)
                pos += 1
                continue
            need = HEADER_LEN + length + CRC_LEN + (SIGNATURE_LEN if flags & IFLAG_SIGNED else 0)
            if end - pos < need:
                break
            frame = bytearray(buf[pos:pos + need])
            try:
                msg = self._mav.decode(frame)
            except Exception:  # pymavlink raises MAVError for a bad CRC, struct.error-based MAVErrors for the rest
                if pos >= verified:  # not a chance start byte in the signature block of a frame whose CRC matched
                    out.append(Dropped("crc", bytes(frame)))
                seen = max(seen, pos + need)
                pos += 1
                continue
            if flags & IFLAG_SIGNED and self._key_for is not None:
                key = self._key_for(buf[pos + 5])
                if key is not None and not signature_matches(key, bytes(frame)):
                    # A truncated packet's "signature" may hold the start of the next genuine packet.
                    out.append(Dropped("bad_signature", bytes(frame)))  # a whole frame: always counted
                    seen = max(seen, pos + need)
                    verified = max(verified, pos + need)
                    pos += need - SIGNATURE_LEN
                    continue
            out.append(msg)
            pos += need
        del buf[:pos]
        self._seen = max(0, seen - pos)
        self._verified = max(0, verified - pos)
        return out


class Verifier:
    """Signing policy of one link (shared by all sources of a CAN link).

    key: the link key (None: no signing, everything framed is taken). source_keys: system id -> the key its
    packets must be signed with instead (the positioning system's own key); their drops are also counted in
    source_counters[sysid]. clock_10us and max_age_10us: a new stream is refused (too_old) when its timestamp is more
    than max_age_10us behind clock_10us() (the receiver's own signing clock; 0: no such check).
    """

    def __init__(
        self,
        key: bytes | None,
        unsigned_msgids: Iterable[int] | None = None,
        new_stream_window_10us: int = 0,
        own_system_id: int | None = None,
        *,
        source_keys: Mapping[int, bytes] | None = None,
        clock_10us: Callable[[], int] | None = None,
        max_age_10us: int = 0,
    ) -> None:
        self._key = None if key is None else check_key(key)
        self._own_sysid = own_system_id
        self._unsigned = default_unsigned_msgids() if unsigned_msgids is None else frozenset(unsigned_msgids)
        self._window = int(new_stream_window_10us)
        self._source_keys = {int(s): check_key(k) for s, k in (source_keys or {}).items()}
        self._clock = clock_10us
        self._max_age = int(max_age_10us)
        self._streams: dict[tuple[int, int, int], int] = {}
        self._newest = 0
        self.counters = RxCounters()
        self.source_counters = {s: RxCounters() for s in self._source_keys}

    def key_for(self, sysid: int) -> bytes | None:
        """The key a signed packet from sysid must carry (None without signing)."""
        if self._key is None:
            return None
        return self._source_keys.get(sysid, self._key)

    def _count(self, field_name: str, sysid: int | None, amount: int = 1) -> None:
        setattr(self.counters, field_name, getattr(self.counters, field_name) + amount)
        source = self.source_counters.get(sysid) if sysid is not None else None
        if source is not None:
            setattr(source, field_name, getattr(source, field_name) + amount)

    def accept(self, msg: Any) -> bool:
        """True when msg (from a Parser) passes the policy; counts every rejection by reason."""
        if msg.get_type() == "BAD_DATA":
            reason = getattr(msg, "reason", "crc")
            if reason == "junk":
                self.counters.garbage += len(msg.data)
            elif reason == "bad_signature":
                self._count("bad_signature", msg.data[5] if len(msg.data) > 5 else None)
            elif reason in ("unknown_msgid", "bad_flags", "bad_length"):
                self._count(reason, None)
            else:
                self.counters.crc_errors += 1
            return False
        sysid = msg.get_srcSystem()
        if msg.get_type() == "UNKNOWN" or msg.get_msgId() < 0:
            self.counters.unknown_msgid += 1
            return False
        if sysid == self._own_sysid:
            # Only this node sends with its system id: a copy heard back is an echo or a replay of its own packet
            # (and a new stream id would otherwise take a replay window slot).
            self._count("replayed", sysid)
            return False
        buf = bytes(msg.get_msgbuf())
        is_signed = buf[0] == STX_V2 and bool(buf[2] & IFLAG_SIGNED)
        ok = True
        if self._key is not None:
            if is_signed:
                ok = self._accept_signed(buf, sysid, msg.get_srcComponent())
            elif msg.get_msgId() not in self._unsigned:
                self._count("unsigned_rejected", sysid)
                ok = False
        if ok:
            self._count("accepted", sysid)
        return ok

    def _accept_signed(self, buf: bytes, sysid: int, compid: int) -> bool:
        key = self.key_for(sysid)
        assert key is not None  # signing is on here
        if not signature_matches(key, buf):
            self._count("bad_signature", sysid)
            return False
        link_id = buf[-SIGNATURE_LEN]
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (sysid, compid, link_id)
        last = self._streams.get(stream)
        if last is not None:
            if ts <= last:
                self._count("replayed", sysid)
                return False
        else:
            if len(self._streams) >= MAX_STREAMS:
                self._count("streams_full", sysid)
                return False
            if self._window > 0 and ts + self._window < self._newest:
                self._count("replayed", sysid)
                return False
            if self._clock is not None and self._max_age > 0 and ts + self._max_age < self._clock():
                self._count("too_old", sysid)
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
