"""Every object that owns a thread, a process, a socket or a FIFO stops and joins what it started when closed, and
closing it again is harmless (tests/conftest.py then finds nothing left behind): the CAN bus server and its
python-can client, the station's radio endpoints (TCP server with a station connected, pty), the station's links,
and a real firmware process with its connections."""

from __future__ import annotations

import shutil
import socket
import tempfile
from pathlib import Path

import can
import pytest

from hil.links.canbus import BusServer
from hil.links.radio import PtyEndpoint, TcpEndpoint
from hil.run.firmware import HOST_BINARY, FirmwareOptions, HostFirmware
from station.link import open_link
from station.link.keys import create_key_file


@pytest.fixture
def short_dir():
    path = Path(tempfile.mkdtemp(prefix="cs-close-", dir="/tmp"))  # Unix socket paths are short
    yield path
    shutil.rmtree(path, ignore_errors=True)


def test_bus_server_thread_is_joined_by_close_and_a_second_close_is_harmless(short_dir: Path) -> None:
    server = BusServer(str(short_dir / "bus.sock")).start()
    thread = server._thread  # noqa: SLF001 - the thread this test is about
    assert thread is not None and thread.is_alive()
    client = can.Bus(interface="clusterspace", channel=server.path, fd=True)
    client.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
    client.shutdown()
    client.shutdown()
    server.close()
    assert not thread.is_alive() and not Path(server.path).exists()
    server.close()
    server.stop()


def test_radio_endpoints_close_twice() -> None:
    tcp = TcpEndpoint()
    station = socket.create_connection(("127.0.0.1", tcp.port), timeout=5.0)
    try:
        assert tcp.client_count == 1
        tcp.write(b"hello")
        tcp.close()
        tcp.close()
        assert tcp.read() == b"" and tcp.fileno_list() == []
    finally:
        station.close()
    pty = PtyEndpoint()
    pty.close()
    pty.close()
    assert pty.read() == b"" and pty.fileno_list() == []


def test_station_links_close_twice(short_dir: Path) -> None:
    with BusServer(str(short_dir / "bus.sock")) as server:
        link = open_link(f"can:clusterspace:{server.path}", key=bytes(range(32)))
        link.close()
        link.close()
        assert link.closed
    listener = socket.create_server(("127.0.0.1", 0))
    try:
        port = listener.getsockname()[1]
        link = open_link(f"tcp:127.0.0.1:{port}", key=bytes(range(32)))
        conn, _ = listener.accept()
        conn.close()
        link.close()
        link.close()
    finally:
        listener.close()


def test_a_firmware_process_is_ended_and_waited_for_by_close_and_a_second_close_is_harmless(short_dir: Path) -> None:
    if not HOST_BINARY.is_file():
        pytest.fail(f"{HOST_BINARY} is missing: build it with `make firmware` (make test does)")
    key = short_dir / "link.key"
    create_key_file(key)
    fw = HostFirmware(1, FirmwareOptions(kind="host", link="serial", key_file=key, workdir=short_dir))
    fw.start()
    proc = fw.proc
    assert proc is not None and proc.poll() is None and fw.hil is not None and fw.radio is not None
    fw.close()
    assert proc.returncode is not None and fw.hil is None and fw.radio is None
    fw.close()
    assert not list(short_dir.glob("*.sock"))
