"""Link backend over a plain MAVLink byte stream, through any pymavlink mavutil connection string:
a serial device (/dev/ttyUSB0, a pty path; `,BAUD` or baud=), tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT,
udpout:HOST:PORT. A radio modem or a ground station plugs in unchanged."""

from __future__ import annotations

import select
from pathlib import Path
from typing import Any

from station.link.base import Link, LinkClosed, LinkError
from station.link.codec import Encoder, Parser, Verifier

READ_CHUNK_BYTES = 4096


class MavlinkStreamLink(Link):
    def __init__(self, url: str, encoder: Encoder, verifier: Verifier, *, baud: int = 57600,
                 tlog: str | Path | None = None) -> None:
        from pymavlink import mavutil  # imported only when this backend is chosen

        try:
            self._conn = mavutil.mavlink_connection(
                url, baud=baud, dialect="clusterspace", source_system=encoder.system_id,
                source_component=encoder.component_id, autoreconnect=False,
            )
        except Exception as exc:  # mavutil raises many kinds (OSError, SerialException, ValueError)
            raise LinkError(f"cannot open {url!r}: {exc}") from exc
        port = getattr(self._conn, "port", None)
        if hasattr(port, "reset_input_buffer"):
            # A serial device or pty holds what arrived while nobody had it open (seconds of old telemetry on a
            # pty): drop it, the station acts on fresh messages only.
            port.reset_input_buffer()
        self._parser = Parser(verifier.key_for)
        self.url = url
        super().__init__(encoder, verifier, tlog)

    def _send_packet(self, packet: bytes, msgid: int | None) -> None:
        try:
            self._conn.write(packet)
        except OSError as exc:
            raise LinkClosed(f"{self.url}: write failed: {exc}") from exc

    def _recv_internal(self, timeout_s: float) -> list[Any]:
        fd = getattr(self._conn, "fd", None)
        if fd is not None:
            ready, _, _ = select.select([fd], [], [], timeout_s)
            if not ready:
                return []
        try:
            data = self._conn.recv(READ_CHUNK_BYTES)
        except OSError as exc:
            raise LinkClosed(f"{self.url}: read failed: {exc}") from exc
        if not data:
            return []
        return self._parser.feed(bytes(data) if not isinstance(data, str) else data.encode("latin-1"))

    def _close_internal(self) -> None:
        self._conn.close()
