"""The user-space CAN FD bus of the HIL harness (this kernel has no SocketCAN).

A bus is a Unix SOCK_SEQPACKET socket at a filesystem path; every datagram is one Linux ``struct canfd_frame``
(72 bytes) or ``struct can_frame`` (16 bytes). ``BusServer`` relays each frame to every other client;
``hil.links.canbus.interface.ClusterspaceBus`` is the python-can interface ``can.Bus(interface="clusterspace",
channel=PATH, fd=True)``; firmware joins with plain connect()/read()/write() on the same path.
"""

from hil.links.canbus.frames import Frame, MalformedFrameError, candump_line, decode, encode, frame_time_s
from hil.links.canbus.server import BusCounters, BusServer

__all__ = [
    "BusCounters", "BusServer", "Frame", "MalformedFrameError", "candump_line", "decode", "encode", "frame_time_s",
]
