"""The mps2 port's UART driver in QEMU: build/arm/uart_selftest.elf greets and echoes on UART0
(the radio, through the cs_hal_t) and UART1 (the HIL link), over QEMU's TCP serial ports on loopback."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from tests.firmware import qemu_support as q

pytestmark = pytest.mark.slow  # real firmware runs, QEMU or real time: left out of make test-fast

GREETING = b"clusterspace mps2 selftest\n"
IO_TIMEOUT_S = 10.0


@pytest.fixture(scope="module")
def robot_image() -> Path:
    q.build_images()
    return q.UART_SELFTEST_ELF


def take_greeting(uart: socket.socket) -> None:
    assert q.read_exactly(uart, len(GREETING), IO_TIMEOUT_S) == GREETING


def assert_echoed(qemu: q.SerialQemu, uart: socket.socket, payload: bytes) -> None:
    uart.sendall(payload)
    assert q.read_exactly(uart, len(payload), IO_TIMEOUT_S) == payload, qemu.log()


def test_both_uarts_greet_first(robot_image: Path, tmp_path: Path) -> None:
    with q.serial_qemu(robot_image, 2, tmp_path) as qemu:
        for uart in qemu.uarts:
            assert q.read_exactly(uart, len(GREETING), IO_TIMEOUT_S) == GREETING, qemu.log()


def test_radio_uart_echoes_every_byte_value(robot_image: Path, tmp_path: Path) -> None:
    payload = bytes(range(256)) * 2
    with q.serial_qemu(robot_image, 2, tmp_path) as qemu:
        take_greeting(qemu.uarts[0])
        assert_echoed(qemu, qemu.uarts[0], payload)


def test_each_uart_echoes_only_its_own_bytes(robot_image: Path, tmp_path: Path) -> None:
    radio_bytes = b"radio:" + bytes(range(0, 256, 3))
    hil_bytes = b"hil-link:" + bytes(range(255, 0, -5))
    with q.serial_qemu(robot_image, 2, tmp_path) as qemu:
        radio, hil = qemu.uarts
        take_greeting(radio)
        take_greeting(hil)
        radio.sendall(radio_bytes)
        hil.sendall(hil_bytes)
        assert q.read_exactly(radio, len(radio_bytes), IO_TIMEOUT_S) == radio_bytes
        assert q.read_exactly(hil, len(hil_bytes), IO_TIMEOUT_S) == hil_bytes
        # Nothing else arrives afterwards on either UART.
        assert q.read_exactly(radio, 1, 0.3) == b""
        assert q.read_exactly(hil, 1, 0.3) == b""


def test_long_stream_larger_than_transmit_queue_is_echoed_without_loss(robot_image: Path, tmp_path: Path) -> None:
    payload = bytes((index * 7 + 3) % 256 for index in range(4096))
    with q.serial_qemu(robot_image, 2, tmp_path) as qemu:
        take_greeting(qemu.uarts[1])
        assert_echoed(qemu, qemu.uarts[1], payload)


def test_qemu_is_gone_after_the_block(robot_image: Path, tmp_path: Path) -> None:
    with q.serial_qemu(robot_image, 2, tmp_path) as qemu:
        proc = qemu.proc
        assert proc.poll() is None
    assert proc.poll() is not None
