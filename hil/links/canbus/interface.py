"""python-can interface for the user-space CAN FD bus: ``can.Bus(interface="clusterspace", channel=PATH, fd=True)``.

Registered under the ``can.interface`` entry-point group in pyproject.toml. Frames go on the wire as Linux
``struct canfd_frame`` (FD messages, FDF flag set) or ``struct can_frame`` (classic messages).
"""

from __future__ import annotations

import select
import socket
import time
from collections import deque
from typing import Any

import can

from hil.links.canbus.frames import CANFD_MTU, MalformedFrameError, decode, encode


class ClusterspaceBus(can.BusABC):
    """A client of a ``hil.links.canbus.BusServer`` at the Unix socket path ``channel``.

    ``fd=True`` allows sending CAN FD messages (receiving them always works). ``receive_own_messages=True`` returns
    each sent message once from ``recv`` as well (``is_rx`` False). Filters are applied in software by python-can.
    Raises ``can.CanInitializationError`` when no bus server listens at ``channel``.
    """

    def __init__(self, channel: str, can_filters: can.typechecking.CanFilters | None = None, fd: bool = True,
                 receive_own_messages: bool = False, **kwargs: Any) -> None:
        if not isinstance(channel, str) or not channel:
            raise can.CanInitializationError(f"channel must be the bus socket path, got {channel!r}")
        self.channel = channel
        self.channel_info = f"clusterspace user-space CAN bus at {channel}"
        self._fd = bool(fd)
        self._can_protocol = can.CanProtocol.CAN_FD if self._fd else can.CanProtocol.CAN_20
        self._receive_own = bool(receive_own_messages)
        self._own: deque[can.Message] = deque()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            sock.connect(channel)
        except OSError as exc:
            sock.close()
            raise can.CanInitializationError(f"no clusterspace CAN bus server at {channel}: {exc.strerror}") from None
        sock.setblocking(False)
        self._sock = sock
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    def fileno(self) -> int:
        return self._sock.fileno()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send one message; raises ``can.CanOperationError`` for a message the bus cannot carry or on timeout."""
        if msg.is_error_frame:
            raise can.CanOperationError("error frames cannot be sent on the clusterspace bus")
        if msg.is_fd and not self._fd:
            raise can.CanOperationError("CAN FD message on a bus opened with fd=False")
        try:
            remote = msg.is_remote_frame
            raw = encode(msg.arbitration_id, b"" if remote else bytes(msg.data or b""), is_extended=msg.is_extended_id,
                         is_fd=msg.is_fd, brs=msg.bitrate_switch, esi=msg.error_state_indicator, is_remote=remote,
                         remote_len=msg.dlc if remote else 0)
        except MalformedFrameError as exc:
            raise can.CanOperationError(str(exc)) from None
        _, writable, _ = select.select([], [self._sock], [], timeout)
        if not writable:
            raise can.CanOperationError(f"send timed out after {timeout} s")
        try:
            self._sock.send(raw)
        except OSError as exc:
            raise can.CanOperationError(f"send failed: {exc}") from None
        if self._receive_own:
            own = msg.__copy__()
            own.timestamp = time.time()
            own.is_rx = False
            own.channel = self.channel
            self._own.append(own)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._own:
            return self._own.popleft(), False
        readable, _, _ = select.select([self._sock], [], [], timeout)
        if not readable:
            return None, False
        try:
            raw = self._sock.recv(CANFD_MTU + 1)
        except BlockingIOError:
            return None, False
        except OSError as exc:
            raise can.CanOperationError(f"receive failed: {exc}") from None
        if not raw:
            raise can.CanOperationError(f"the bus server at {self.channel} closed the connection")
        try:
            frame = decode(raw)
        except MalformedFrameError:
            return None, False
        msg = can.Message(timestamp=time.time(), arbitration_id=frame.can_id, is_extended_id=frame.is_extended,
                          is_remote_frame=frame.is_remote, is_fd=frame.is_fd, bitrate_switch=frame.brs,
                          error_state_indicator=frame.esi, dlc=len(frame.data) if not frame.is_remote else frame.raw[4],
                          data=frame.data, channel=self.channel, is_rx=True)
        return msg, False

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        self._sock.close()
