"""Checks a link URL before any transport opens it, so a mistake is one line naming it, not a parser's exception.

pymavlink reads anything with a colon and no known scheme as a UDP listening address (``127.0.0.1:5760`` quietly
listens on UDP and hears nothing; ``bogus:foo`` fails with "invalid literal for int()"). Here a URL is one of:

- ``can:INTERFACE:CHANNEL`` (python-can),
- ``SCHEME:HOST:PORT`` with SCHEME one of ``NETWORK_SCHEMES`` (pymavlink's),
- ``unix:PATH`` or ``uds:PATH`` (a Unix socket),
- a serial device or pseudo-terminal path (``/dev/ttyUSB0``, ``/dev/pts/7``, ``COM3``) with an optional ``,BAUD``.
"""

from __future__ import annotations

import re

__all__ = ["NETWORK_SCHEMES", "check_url"]

NETWORK_SCHEMES = ("tcp", "tcpin", "udp", "udpin", "udpout", "udpbcast", "ws", "wss", "wsserver")
SOCKET_SCHEMES = ("unix", "uds")
_HOST_PORT = re.compile(r"^(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(?P<port>[^:]*)$")
_LOG_SUFFIXES = (".tlog", ".bin", ".log", ".px4log", ".csv")


def check_url(url: str) -> None:
    """Raise ValueError (one line, with the fix) unless ``url`` is one of the forms in the module docstring."""
    if not isinstance(url, str) or not url.strip():
        raise ValueError("is empty: give e.g. tcp:127.0.0.1:5760, /dev/ttyUSB0,57600 or can:clusterspace:PATH")
    if url.lower().endswith(_LOG_SUFFIXES):
        raise ValueError("is a log file, not a link (read logs with mavlogdump.py --dialect clusterspace FILE)")
    scheme, sep, rest = url.partition(":")
    if not sep or url.startswith(("/", ".")) or re.fullmatch(r"COM\d+(,\d+)?", url):
        _check_device(url)
        return
    if scheme == "can":
        if rest.count(":") < 1 or not all(rest.split(":", 1)):
            raise ValueError("must be can:INTERFACE:CHANNEL, e.g. can:clusterspace:/tmp/bus.sock or can:socketcan:can0")
        return
    if scheme in SOCKET_SCHEMES:
        if not rest:
            raise ValueError(f"must be {scheme}:PATH (a Unix socket)")
        return
    if scheme in NETWORK_SCHEMES:
        _check_host_port(scheme, rest)
        return
    m = _HOST_PORT.match(url)
    if m is not None and m.group("port").isdigit():
        raise ValueError(f"has no scheme: write tcp:{url} for a TCP server (or udpin:{url} / udpout:{url} for UDP)")
    known = ", ".join((*NETWORK_SCHEMES, *SOCKET_SCHEMES, "can"))
    raise ValueError(f"unknown scheme {scheme!r} (known: {known}; or a serial device path such as /dev/ttyUSB0,57600)")


def _check_host_port(scheme: str, rest: str) -> None:
    m = _HOST_PORT.match(rest)
    example = f"{scheme}:127.0.0.1:5760"
    if m is None:
        raise ValueError(f"must be {scheme}:HOST:PORT, e.g. {example}")
    port = m.group("port")
    if not port.isdigit() or not 0 <= int(port) <= 65535 or (int(port) == 0 and scheme not in ("tcpin", "udpin")):
        raise ValueError(f"port must be a number 1..65535, got {port!r} (e.g. {example})")


def _check_device(url: str) -> None:
    device, sep, baud = url.partition(",")
    if not device:
        raise ValueError("has no device path before the baud rate")
    if sep and not (baud.isdigit() and int(baud) > 0):
        raise ValueError(f"baud rate must be a whole number > 0, got {baud!r} (e.g. {device},57600)")
