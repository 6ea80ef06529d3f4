"""Link backend over CAN FD through python-can: any interface (socketcan, virtual, the HIL bus plugin
registered under the `can.interface` entry point). Each node's MAVLink bytes are cut into frames as in
station/link/canfd.py (the C twin: firmware/core/canfd_stream.c); frames are reassembled per source node."""

from __future__ import annotations

import errno
from pathlib import Path
from typing import Any

from station.constants import can_priority
from station.link import canfd
from station.link.base import Link, LinkError
from station.link.codec import Encoder, Parser, Verifier, dialect


def priority_for(msgid: int | None) -> int:
    """CAN priority of a message id (protocol/constants.toml [can_priority]; unknown and None: BULK)."""
    message = dialect().mavlink_map.get(msgid) if msgid is not None else None
    return can_priority(message.msgname if message is not None else None)


class CanStreamLink(Link):
    def __init__(self, interface: str, channel: str, encoder: Encoder, verifier: Verifier, *,
                 node_id: int | None = None, tlog: str | Path | None = None, **bus_kwargs: Any) -> None:
        import can  # imported only when this backend is chosen

        self._can = can
        try:
            self._bus = can.Bus(interface=interface, channel=channel, fd=True, **bus_kwargs)
        except OSError as exc:
            if exc.errno == errno.EAFNOSUPPORT:  # the kernel has no AF_CAN
                raise LinkError(f"cannot open CAN interface {interface!r}: this machine has no SocketCAN (the "
                                "kernel refuses AF_CAN sockets); use the HIL's user-space bus, can:clusterspace:PATH"
                                ) from None
            raise LinkError(f"cannot open CAN interface {interface!r} channel {channel!r}: {exc}") from exc
        except Exception as exc:  # python-can raises CanError, ImportError, ValueError by interface
            raise LinkError(f"cannot open CAN interface {interface!r} channel {channel!r}: {exc}") from exc
        self._segmenter = canfd.Segmenter(encoder.system_id if node_id is None else node_id)
        self._reassembler = canfd.Reassembler()
        self._parsers: dict[int, Parser] = {}
        self._key_for = verifier.key_for
        super().__init__(encoder, verifier, tlog)

    def _send_packet(self, packet: bytes, msgid: int | None) -> None:
        for frame in self._segmenter.segment(packet, priority_for(msgid)):
            message = self._can.Message(arbitration_id=frame.arbitration_id, is_extended_id=True, is_fd=True,
                                        bitrate_switch=True, data=frame.data)
            try:
                self._bus.send(message)
            except self._can.CanError as exc:
                raise LinkError(f"CAN send failed: {exc}") from exc

    def _recv_internal(self, timeout_s: float) -> list[Any]:
        out: list[Any] = []
        message = self._bus.recv(timeout=timeout_s)
        while message is not None:  # drain what is queued without waiting, bounded by the bus queue
            if not (message.is_error_frame or message.is_remote_frame):
                chunk = self._reassembler.accept(message.arbitration_id, message.is_extended_id, bytes(message.data))
                if chunk is not None:
                    if chunk.restart or chunk.node_id not in self._parsers:
                        self._parsers[chunk.node_id] = Parser(self._key_for)
                    out += self._parsers[chunk.node_id].feed(chunk.data)
            if len(out) >= 64:
                break
            message = self._bus.recv(timeout=0.0)
        return out

    def _transport_counters(self) -> tuple[int, int]:
        c = self._reassembler.counters
        return c.lost, c.foreign + c.malformed + c.unsynced + c.sources_full

    def _close_internal(self) -> None:
        self._bus.shutdown()
