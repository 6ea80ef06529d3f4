"""Station link layer: MAVLink 2 (signed by default) over a byte stream (pymavlink mavutil) or CAN FD (python-can).

    from station.link import open_link
    with open_link("tcp:127.0.0.1:5760", key_file="station.key", system_id=255) as link:
        link.send(msg); reply = link.recv(timeout_s=0.5)

Backends are imported only when chosen: URLs "can:<python-can interface>:<channel>" (e.g. "can:virtual:chan0")
pick CAN, anything else is a mavutil connection string.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from station.constants import STATION_COMPONENT_ID, STATION_SYSTEM_ID
from station.link.base import Link, LinkClosed, LinkCounters, LinkError, LinkTimeout
from station.link.codec import Encoder, Verifier, unix_timestamp_10us
from station.link.keys import load_key_file
from station.link.url import check_url

__all__ = ["Link", "LinkClosed", "LinkCounters", "LinkError", "LinkTimeout", "open_link"]



def open_link(
    url: str,
    *,
    key: bytes | None = None,
    key_file: str | Path | None = None,
    signing: bool = True,
    system_id: int = STATION_SYSTEM_ID,
    component_id: int = STATION_COMPONENT_ID,
    link_id: int = 0,
    unsigned_msgids: Iterable[int] | None = None,
    new_stream_window_10us: int = 0,
    clock_10us: Callable[[], int] = unix_timestamp_10us,
    source_keys: Mapping[int, bytes] | None = None,
    new_stream_max_age_10us: int = 0,
    tlog: str | Path | None = None,
    baud: int = 57600,
    **backend_kwargs: Any,
) -> Link:
    """Open a link. Signing is on by default and then needs key (32 bytes) or key_file (mode 0600).

    unsigned_msgids: ids accepted unsigned (default: HEARTBEAT only). source_keys: system id -> the key that
    sender signs with instead of the link key (the positioning system's). new_stream_max_age_10us: refuse a new
    signed stream more than this far behind clock_10us() (0: off). tlog: append every sent and accepted packet to
    this .tlog file. Raises ValueError for bad arguments, LinkError when the transport cannot open.
    """
    check_url(url)  # one line with the fix for a URL no transport takes (station.link.url)
    if key is not None and key_file is not None:
        raise ValueError("give key or key_file, not both")
    if key_file is not None:
        key = load_key_file(key_file)
    if signing and key is None:
        raise ValueError("signing is on by default: give key= or key_file= (or signing=False for an unsigned link)")
    if not signing:
        key = None
    encoder = Encoder(system_id, component_id, key=key, link_id=link_id, clock_10us=clock_10us)
    verifier = Verifier(key, unsigned_msgids, new_stream_window_10us, own_system_id=system_id,
                        source_keys=source_keys if key is not None else None, clock_10us=clock_10us,
                        max_age_10us=new_stream_max_age_10us)
    if url.startswith("can:"):
        parts = url.split(":", 2)
        from station.link.can_stream import CanStreamLink

        return CanStreamLink(parts[1], parts[2], encoder, verifier, tlog=tlog, **backend_kwargs)
    from station.link.mavlink_stream import MavlinkStreamLink

    return MavlinkStreamLink(url, encoder, verifier, baud=baud, tlog=tlog)
