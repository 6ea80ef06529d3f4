"""The robots' firmware: in-process (the firmware library, ``build/hil/libcsrobot.so``), or as processes, the host
binary (``build/host/robot``) or QEMU running ``build/arm/robot.elf``.

- lib (the default of ``hil run``): one ``cs_lib_robot_t`` per robot in this process's memory (firmware/ports/lib),
  the same firmware core and lockstep step the binaries run, stepped by the HIL's native engine with in-memory I/O;
  what the host binary gets on its command line (id, key file, signing time base, boot nonce) it gets as options.

As processes, each robot has a lockstep HIL link and either a radio byte stream or a CAN connection
(docs/lockstep.md):

- host: the HIL listens (Unix stream socket for the HIL link, loopback TCP for the radio, a Unix SOCK_SEQPACKET
  socket per robot for CAN) and passes the addresses on the command line; the firmware connects.
- qemu (``qemu_links="fifo"``, the default): the HIL link and the radio each over two FIFOs in the workdir that the
  image reads and writes through semihosting (``--hil-fifos IN OUT --radio-fifos IN OUT``: one call per message or
  radio packet, no UART); or (``qemu_links="uart"``) UART0 = radio and UART1 = HIL link, each as
  ``-serial tcp:127.0.0.1:PORT,server=on,wait=on,nodelay=on`` (QEMU listens, the HIL connects); no CAN (the mps2
  port has no CAN controller).

The HIL's end of the lockstep link is ``hil_read_fd``/``hil_write_fd``, of the radio ``radio_read_fd``/
``radio_write_fd``: a socket's descriptor twice, or the read end of the firmware's OUT FIFO and the write end of its
IN FIFO (all non-blocking, owned by the Firmware).

Every wait is bounded; every process is ended by its PID (``close``), also when starting fails.
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import os
import select
import signal
import socket
import subprocess
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil import artifacts, native
from station.constants import FIRMWARE_MAX_SPIN_US
from station.link.keys import KeyFileError, load_key_file
from station.validation import check_choice, check_number

HOST_BINARY = artifacts.find(artifacts.HOST_FIRMWARE)
ARM_IMAGE = artifacts.find(artifacts.ARM_IMAGE)
QEMU_COMMAND = ("qemu-system-arm", "-M", "mps2-an386", "-nographic", "-monitor", "none",
                "-semihosting-config", "enable=on,target=native", "-icount", "shift=0,align=off,sleep=off")
QEMU_LINKS = ("fifo", "uart")
FIRMWARE_KINDS = ("lib", "host", "qemu")
PROCESS_KINDS = ("host", "qemu")  # firmware kinds that run as processes (the real binaries and their links)
LINK_KINDS = ("serial", "can")
QEMU_CMDLINE_MAX = 1023  # CMDLINE_BYTES - 1 in firmware/ports/mps2/main.c: the kernel path, a space, the -append text
CONNECT_TIMEOUT_S = 10.0
STOP_TIMEOUT_S = 5.0
START_ATTEMPTS = 3
LET_OUT_S = 1.0  # a failed start: how long the guest may take from one FIFO open to the next
DEFAULT_SPIN_US = 2000  # lockstep runs: longer than a whole lockstep step takes here (~150 us of wall time)
MAX_SPIN_US = FIRMWARE_MAX_SPIN_US  # the host firmware's bound of --spin-us (protocol/constants.toml)
SOCKET_BUFFER_BYTES = 1 << 20
PR_SET_PDEATHSIG = 1  # prctl(2) option: signal to this process when its parent dies


class FirmwareError(RuntimeError):
    """A firmware process failed to start, exited, or broke the lockstep protocol; the message says which robot."""


@dataclass(frozen=True)
class FirmwareOptions:
    """How to start the robots: ``kind`` "lib", "host" or "qemu", ``link`` "serial" or "can", the signing key file;
    ``qemu_links``: the QEMU image's HIL link and radio, "fifo" (semihosting on FIFOs) or "uart" (UART1, UART0)."""

    kind: str
    link: str
    key_file: Path
    workdir: Path
    binary: Path = HOST_BINARY
    image: Path = ARM_IMAGE
    sign_base_10us: int | None = None  # signing time at simulated time 0 (the station's time base), 10 us units
    qemu_links: str = "fifo"
    spin_us: int = 0  # host firmware: poll for the next lockstep step this long before sleeping (--spin-us)
    # Lockstep runs are reproducible: each boot gets the --boot-nonce boot_nonce(nonce_seed, robot, boot) instead of
    # the firmware's random one (None: random, as on a robot).
    nonce_seed: int | None = None

    def __post_init__(self) -> None:
        check_spin_us(self.spin_us, "spin_us")
        check_choice("qemu_links", self.qemu_links, QEMU_LINKS)
        if self.sign_base_10us is not None:
            check_number("sign_base_10us", self.sign_base_10us, minimum=0, maximum=(1 << 48) - 1, integer=True)
        check_choice("firmware", self.kind, FIRMWARE_KINDS)
        check_choice("link", self.link, LINK_KINDS)
        if self.kind == "qemu" and self.link == "can":
            raise ValueError("--link can needs --firmware host: the mps2 board has no CAN controller")


def boot_nonce(seed: int, robot_id: int, boot: int) -> int:
    """The reproducible boot nonce of a robot's boot-th start in a run of seed (never 0)."""
    digest = hashlib.sha256(f"clusterspace boot nonce {seed} {robot_id} {boot}".encode()).digest()
    return int.from_bytes(digest[:4], "little") or 1


def check_spin_us(value: object, name: str) -> None:
    """Raise ValueError naming ``name`` unless value is a whole number 0..MAX_SPIN_US (the firmware's --spin-us)."""
    check_number(name, value, minimum=0, maximum=MAX_SPIN_US, integer=True)


def stop_process(proc: subprocess.Popen[bytes]) -> None:
    """End one process by its PID: SIGTERM, then SIGKILL when it does not exit within STOP_TIMEOUT_S."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=STOP_TIMEOUT_S)


def _tune(sock: socket.socket) -> socket.socket:
    sock.setblocking(False)
    for opt in (socket.SO_SNDBUF, socket.SO_RCVBUF):
        sock.setsockopt(socket.SOL_SOCKET, opt, SOCKET_BUFFER_BYTES)
    if sock.family in (socket.AF_INET, socket.AF_INET6):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock


class Firmware(ABC):
    """One robot's firmware process and its connections (non-blocking sockets, owned here)."""

    def __init__(self, robot_id: int, log_path: Path, boot: int = 0) -> None:
        self.robot_id = robot_id
        self.boot = boot  # how many times this robot was started before in the run
        self.log_path = log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.hil: socket.socket | None = None
        self.radio: socket.socket | None = None
        self.can: socket.socket | None = None
        self._listeners: list[socket.socket] = []
        self._paths: list[Path] = []
        self._fifo_fds: list[int] = []  # descriptors of FIFO ends, closed with the connections
        self._hil_fifos: tuple[int, int] | None = None  # (read fd, write fd) when the HIL link is a FIFO pair
        self._radio_fifos: tuple[int, int] | None = None  # the same for the radio

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def _fds(self, fifos: tuple[int, int] | None, sock: socket.socket | None, what: str) -> tuple[int, int]:
        """A link's (read fd, write fd): its FIFO pair, or its socket's descriptor twice."""
        if fifos is not None:
            return fifos
        if sock is None:
            raise FirmwareError(f"robot {self.robot_id}: the {what} is not connected")
        return sock.fileno(), sock.fileno()

    @property
    def hil_read_fd(self) -> int:
        """The non-blocking descriptor the firmware's CS_HIL_ACTUATORS arrive on (owned here: do not close)."""
        return self._fds(self._hil_fifos, self.hil, "HIL link")[0]

    @property
    def hil_write_fd(self) -> int:
        """The non-blocking descriptor the firmware's CS_HIL_SENSORS go to (the read one for a socket)."""
        return self._fds(self._hil_fifos, self.hil, "HIL link")[1]

    @property
    def radio_read_fd(self) -> int:
        """The non-blocking descriptor the firmware's radio bytes arrive on (owned here: do not close)."""
        return self._fds(self._radio_fifos, self.radio, "radio")[0]

    @property
    def radio_write_fd(self) -> int:
        """The non-blocking descriptor the radio bytes for the firmware go to (the read one for a socket)."""
        return self._fds(self._radio_fifos, self.radio, "radio")[1]

    @abstractmethod
    def start(self) -> None:
        """Start the process and connect every link; raises FirmwareError (the process is ended then)."""

    def log_tail(self, lines: int = 5) -> str:
        try:
            text = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(text[-lines:])

    def check_alive(self) -> None:
        """Raise FirmwareError when the process has exited."""
        if self.proc is not None and self.proc.poll() is not None:
            raise FirmwareError(f"robot {self.robot_id} firmware exited with status {self.proc.returncode}: "
                                f"{self.log_tail() or 'no output'}")

    def close(self) -> None:
        """Close the connections and end the process by its PID; safe to call twice."""
        for sock in (self.hil, self.radio, self.can, *self._listeners):
            if sock is not None:
                sock.close()
        self.hil = self.radio = self.can = None
        self._listeners = []
        for fd in self._fifo_fds:  # before the process ends: a guest waiting on its IN FIFO sees its end
            os.close(fd)
        self._fifo_fds = []
        self._hil_fifos = self._radio_fifos = None
        if self.proc is not None:
            stop_process(self.proc)
        for path in self._paths:
            path.unlink(missing_ok=True)
        self._paths = []


def _accept(listener: socket.socket, fw: Firmware, what: str, deadline: float) -> socket.socket:
    for _ in range(100_000):
        fw.check_alive()
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        readable, _, _ = select.select([listener], [], [], min(remaining, 0.05))
        if readable:
            conn, _ = listener.accept()
            return _tune(conn)
    raise FirmwareError(f"robot {fw.robot_id} firmware did not connect its {what} link within "
                        f"{CONNECT_TIMEOUT_S:g} s: {fw.log_tail() or 'no output'}")


class HostFirmware(Firmware):
    """``build/host/robot --id N --hil unix:PATH --radio tcp:127.0.0.1:PORT | --can unix:PATH --key-file F``."""

    def __init__(self, robot_id: int, options: FirmwareOptions, boot: int = 0) -> None:
        super().__init__(robot_id, options.workdir / f"robot{robot_id}.log", boot)
        self.options = options

    def command(self, hil_path: Path, radio_port: int | None, can_path: Path | None) -> list[str]:
        o = self.options
        cmd = [str(o.binary), "--id", str(self.robot_id), "--hil", f"unix:{hil_path}", "--key-file", str(o.key_file)]
        cmd += ["--radio", f"tcp:127.0.0.1:{radio_port}"] if radio_port is not None else ["--radio", "none"]
        if can_path is not None:
            cmd += ["--can", f"unix:{can_path}"]
        if o.sign_base_10us is not None:
            cmd += ["--sign-base-10us", str(o.sign_base_10us)]
        if o.spin_us > 0:
            cmd += ["--spin-us", str(o.spin_us)]
        if o.nonce_seed is not None:
            cmd += ["--boot-nonce", str(boot_nonce(o.nonce_seed, self.robot_id, self.boot))]
        return cmd

    def start(self) -> None:
        o = self.options
        if not o.binary.is_file():
            raise FirmwareError(f"no host firmware at {o.binary}: build it with `make firmware` in a checkout (pip "
                                "install builds it when a C compiler is there: install gcc and reinstall)")
        hil_path = o.workdir / f"hil{self.robot_id}.sock"
        hil_l = self._unix_listener(hil_path, socket.SOCK_STREAM)
        radio_l = can_l = None
        radio_port = None
        can_path = None
        if o.link == "serial":
            radio_l = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listeners.append(radio_l)
            radio_l.bind(("127.0.0.1", 0))
            radio_l.listen(1)
            radio_port = radio_l.getsockname()[1]
        else:
            can_path = o.workdir / f"can{self.robot_id}.sock"
            can_l = self._unix_listener(can_path, socket.SOCK_SEQPACKET)
        with self.log_path.open("wb") as log:
            self.proc = subprocess.Popen(self.command(hil_path, radio_port, can_path), stdin=subprocess.DEVNULL,
                                         stdout=log, stderr=subprocess.STDOUT, cwd=o.workdir)
        try:
            deadline = time.monotonic() + CONNECT_TIMEOUT_S
            self.hil = _accept(hil_l, self, "HIL", deadline)
            if radio_l is not None:
                self.radio = _accept(radio_l, self, "radio", deadline)
            if can_l is not None:
                self.can = _accept(can_l, self, "CAN", deadline)
        except BaseException:
            self.close()
            raise
        for sock in self._listeners:
            sock.close()
        self._listeners = []

    def _unix_listener(self, path: Path, kind: int) -> socket.socket:
        path.unlink(missing_ok=True)
        sock = socket.socket(socket.AF_UNIX, kind)
        self._listeners.append(sock)
        sock.bind(str(path))
        sock.listen(1)
        self._paths.append(path)
        return sock


def _die_with_parent() -> None:
    """In the child before exec: SIGKILL when the HIL process dies. The guest sleeps while it waits for the HIL and
    its guest time stands still meanwhile, so without the HIL it would wait forever; a guest inside a semihosting
    call that blocks (opening its IN FIFO) holds QEMU's big lock, so QEMU could not act on a SIGTERM."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def free_loopback_ports(count: int) -> list[int]:
    """Distinct free ports on 127.0.0.1 (bound together, then released for QEMU to bind)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_STREAM) for _ in range(count)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


class QemuFirmware(Firmware):
    """QEMU mps2-an386 with robot.elf: the HIL link and the radio on a FIFO pair each (``qemu_links="fifo"``), or on
    UART1 and UART0 (``"uart"``, TCP servers in QEMU that the HIL connects to).

    The robot id, the key file and the FIFO paths reach the image as its semihosting command line (``-append "--id N
    --key-file F --hil-fifos IN OUT --radio-fifos IN OUT"``; the image reads the key file through semihosting). FIFO
    start-up without a deadlock: the HIL opens both OUTs' read ends (non-blocking) before QEMU starts; the guest
    opens both OUTs, then the HIL's IN, then the radio's IN, each of which blocks until a writer comes; the HIL
    retries opening each IN's write end in that order (non-blocking: ENXIO while it has no reader) until the guest
    waits in that open, and so has opened everything before it.
    """

    def __init__(self, robot_id: int, options: FirmwareOptions, boot: int = 0) -> None:
        super().__init__(robot_id, options.workdir / f"robot{robot_id}-qemu.log", boot)
        self.options = options

    def fifo_paths(self) -> tuple[Path, Path]:
        """(IN, OUT) of the HIL link: the HIL writes CS_HIL_SENSORS into IN and reads CS_HIL_ACTUATORS from OUT."""
        workdir = self.options.workdir
        return workdir / f"hil{self.robot_id}-in.fifo", workdir / f"hil{self.robot_id}-out.fifo"

    def radio_fifo_paths(self) -> tuple[Path, Path]:
        """(IN, OUT) of the radio: the HIL writes the bytes its radio model delivers into IN, reads the robot's from
        OUT."""
        workdir = self.options.workdir
        return workdir / f"radio{self.robot_id}-in.fifo", workdir / f"radio{self.robot_id}-out.fifo"

    def command(self, ports: list[int]) -> list[str]:
        """QEMU's command line: the FIFO pairs (no ports), or a radio port and a HIL port (UART0, UART1)."""
        o = self.options
        append = f"--id {self.robot_id} --key-file {o.key_file}"
        if o.sign_base_10us is not None:
            append += f" --sign-base-10us {o.sign_base_10us}"
        if o.nonce_seed is not None:
            append += f" --boot-nonce {boot_nonce(o.nonce_seed, self.robot_id, self.boot)}"
        if o.qemu_links == "fifo":
            (hil_in, hil_out), (radio_in, radio_out) = self.fifo_paths(), self.radio_fifo_paths()
            append += f" --hil-fifos {hil_in} {hil_out} --radio-fifos {radio_in} {radio_out}"
        spaced = [str(p) for p in (o.key_file, o.workdir) if any(c.isspace() for c in str(p))]
        if spaced:  # the image splits its options at spaces (only the kernel path before them may hold some)
            raise FirmwareError(f"robot {self.robot_id}: QEMU firmware needs a key file and work directory without "
                                f"spaces in their paths, got {spaced[0]!r}")
        if len(f"{o.image} {append}") > QEMU_CMDLINE_MAX:
            raise FirmwareError(f"robot {self.robot_id}: the image's command line would exceed {QEMU_CMDLINE_MAX} "
                                f"characters (shorter paths for the image, key file and workdir): {append!r}")
        cmd = [*QEMU_COMMAND, "-kernel", str(o.image), "-append", append]
        for port in ports:
            cmd += ["-serial", f"tcp:127.0.0.1:{port},server=on,wait=on,nodelay=on"]
        if o.qemu_links == "fifo":
            cmd += ["-serial", "null", "-serial", "null"]  # UART0 and UART1 unused
        return cmd

    def start(self) -> None:
        o = self.options
        if not o.image.is_file():
            raise FirmwareError(f"no firmware image at {o.image}: build it with `make firmware-arm`")
        fifo = o.qemu_links == "fifo"
        last = ""
        for _ in range(START_ATTEMPTS):
            ports = [] if fifo else free_loopback_ports(2)
            try:
                hil_read, radio_read = self._make_fifos() if fifo else (-1, -1)
                cmd = self.command(ports)
            except BaseException:
                self.close()
                raise
            with self.log_path.open("wb") as log:
                self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log,
                                             stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
            try:
                deadline = time.monotonic() + CONNECT_TIMEOUT_S
                if fifo:  # the guest's order: the HIL's IN, then the radio's
                    self._hil_fifos = (hil_read, self._open_fifo_writer(self.fifo_paths()[0], deadline))
                    self._radio_fifos = (radio_read, self._open_fifo_writer(self.radio_fifo_paths()[0], deadline))
                else:
                    self.radio = self._connect(ports[0], deadline)
                    self.hil = self._connect(ports[1], deadline)
                return
            except FirmwareError as exc:
                last = str(exc)
                self.close()
            except BaseException:
                self.close()
                raise
        raise FirmwareError(f"robot {self.robot_id}: QEMU did not start after {START_ATTEMPTS} attempts: {last}")

    def _make_fifos(self) -> tuple[int, int]:
        """Create (anew) both pairs' IN and OUT FIFOs and open the OUTs' read ends; returns (HIL's, radio's)."""
        for path in (*self.fifo_paths(), *self.radio_fifo_paths()):
            path.unlink(missing_ok=True)
            os.mkfifo(path, 0o600)
            self._paths.append(path)
        fds = []
        for path in (self.fifo_paths()[1], self.radio_fifo_paths()[1]):
            fds.append(os.open(path, os.O_RDONLY | os.O_NONBLOCK))
            self._fifo_fds.append(fds[-1])
        return fds[0], fds[1]

    def _open_fifo_writer(self, path: Path, deadline: float) -> int:
        """Open the write end of the IN FIFO at path once the guest waits in its open of it (ENXIO until then)."""
        for _ in range(100_000):
            self.check_alive()
            if time.monotonic() > deadline:
                break
            try:
                fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError as exc:
                if exc.errno != errno.ENXIO:
                    raise FirmwareError(f"robot {self.robot_id}: cannot open {path}: {exc}") from exc
                time.sleep(0.005)
                continue
            self._fifo_fds.append(fd)
            return fd
        raise FirmwareError(f"robot {self.robot_id}: QEMU did not open its FIFO {path} within "
                            f"{CONNECT_TIMEOUT_S:g} s: {self.log_tail() or 'no output'}")

    def close(self) -> None:
        """As Firmware.close; a guest still waiting in its open of an IN (a failed start) is let out of it first, as
        QEMU acts on no signal but SIGKILL meanwhile: it then reads the end of the HIL's IN and exits with status
        1."""
        if self._fifo_fds and self._radio_fifos is None and self.proc is not None and self.proc.poll() is None:
            self._let_guest_out()
        super().close()

    def _let_guest_out(self) -> None:
        """Open the write end of each IN the HIL does not hold yet, in the guest's order: an IN without a reader
        (ENXIO) ends this unless the HIL holds an earlier IN (the guest is then past that open and reaches the next
        at once: retried for up to LET_OUT_S while QEMU runs)."""
        held = self._hil_fifos is not None  # the only IN writer start() may hold here is the HIL's
        deadline = time.monotonic() + LET_OUT_S
        for path in (self.radio_fifo_paths()[0],) if held else (self.fifo_paths()[0], self.radio_fifo_paths()[0]):
            for _ in range(100_000):
                try:
                    self._fifo_fds.append(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
                    held = True
                    break
                except OSError:
                    assert self.proc is not None
                    if not held or time.monotonic() > deadline or self.proc.poll() is not None:
                        return  # no reader: the guest is not inside that open (and will not reach it soon)
                    time.sleep(0.001)

    def _connect(self, port: int, deadline: float) -> socket.socket:
        for _ in range(100_000):
            self.check_alive()
            if time.monotonic() > deadline:
                break
            try:
                sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
            except OSError:
                time.sleep(0.02)
                continue
            return _tune(sock)
        raise FirmwareError(f"robot {self.robot_id}: QEMU serial port {port} did not accept within "
                            f"{CONNECT_TIMEOUT_S:g} s: {self.log_tail() or 'no output'}")


class LibFirmware(Firmware):
    """The robot's firmware in-process: a ``cs_lib_robot_t`` of the firmware library (firmware/ports/lib/robot_lib.h)
    in memory this object owns (``handle``), initialised by ``start`` as a fresh boot with the host binary's options:
    the id, the key from the key file, the transports of the link, the signing time base and the boot nonce
    (``boot_nonce`` of the run's seed, or a random one). No process, no sockets: the native engine steps it."""

    def __init__(self, robot_id: int, options: FirmwareOptions, boot: int = 0) -> None:
        super().__init__(robot_id, options.workdir / f"robot{robot_id}.log", boot)
        self.options = options
        self._mem: Any = None
        self._key: Any = None
        self.handle = 0

    def start(self) -> None:
        o = self.options
        try:
            key = load_key_file(o.key_file)
        except KeyFileError as exc:
            raise FirmwareError(f"robot {self.robot_id}: {exc}") from None
        nonce = boot_nonce(o.nonce_seed, self.robot_id, self.boot) if o.nonce_seed is not None else \
            int.from_bytes(os.urandom(4), "little") or 1
        lib = native.load()
        self._mem = native.memory(lib.cs_lib_robot_sizeof())
        self._key = (ctypes.c_uint8 * len(key)).from_buffer_copy(key)
        opts = native.LibOptions(robot_id=self.robot_id, key=ctypes.cast(self._key, ctypes.POINTER(ctypes.c_uint8)),
                                 use_radio=o.link == "serial", use_can=o.link == "can",
                                 sign_base_10us=o.sign_base_10us or 0, boot_nonce=nonce)
        self.handle = native.address(self._mem)
        if lib.cs_lib_robot_init(self.handle, ctypes.byref(opts)) != 0:
            raise FirmwareError(f"robot {self.robot_id}: the firmware library refused its options")
        ctypes.memset(self._key, 0, len(key))  # the library keeps its own copy

    def close(self) -> None:
        """Forget the instance (its memory goes with this object); safe to call twice."""
        self._mem = None
        self.handle = 0
        super().close()


def start_firmware(options: FirmwareOptions, robot_ids: list[int], boot: int = 0) -> list[Firmware]:
    """Start one firmware per robot id (all connected on return), the robots' boot-th start in the run; on any
    failure every started one is ended."""
    classes: dict[str, type[Firmware]] = {"lib": LibFirmware, "host": HostFirmware, "qemu": QemuFirmware}
    cls = classes[options.kind]
    started: list[Firmware] = []
    try:
        for rid in robot_ids:
            fw = cls(rid, options, boot)  # type: ignore[call-arg]
            started.append(fw)
            fw.start()
    except BaseException:
        for fw in started:
            fw.close()
        raise
    return started


def read_available(fd: int, limit: int = 1 << 20) -> bytes:
    """Every byte readable now on a non-blocking descriptor (a stream socket or a FIFO's read end; b"" if none);
    raises ConnectionResetError at the end of the stream (the peer closed it, or a FIFO has no writer)."""
    chunks = []
    total = 0
    for _ in range(256):
        try:
            chunk = os.read(fd, 65536)
        except (BlockingIOError, InterruptedError):
            break
        if not chunk:
            raise ConnectionResetError("peer closed the connection")
        chunks.append(chunk)
        total += len(chunk)
        if total >= limit or len(chunk) < 65536:
            break
    return b"".join(chunks)


def write_all(fd: int, data: bytes, timeout_s: float) -> None:
    """Write all of ``data`` to a non-blocking descriptor (a stream socket, a FIFO's write end, or one datagram to
    a SOCK_SEQPACKET socket), waiting at most ``timeout_s`` for room; TimeoutError then, OSError when the peer is
    gone."""
    try:  # the common case: room for all of it at once
        sent = os.write(fd, data)
    except (BlockingIOError, InterruptedError):
        sent = 0
    if sent == len(data):
        return
    view = memoryview(data)[sent:]
    deadline = time.monotonic() + timeout_s
    for _ in range(100_000):
        if not view:
            return
        try:
            view = view[os.write(fd, view):]
            continue
        except (BlockingIOError, InterruptedError):
            pass
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        select.select([], [fd], [], remaining)
    raise TimeoutError(f"could not write {len(view)} bytes within {timeout_s:g} s")


__all__ = ["ARM_IMAGE", "DEFAULT_SPIN_US", "FIRMWARE_KINDS", "HOST_BINARY", "LINK_KINDS", "MAX_SPIN_US",
           "PROCESS_KINDS", "QEMU_LINKS", "Firmware", "FirmwareError", "FirmwareOptions", "HostFirmware",
           "LibFirmware", "QemuFirmware", "boot_nonce",
           "check_spin_us", "free_loopback_ports", "read_available", "start_firmware", "stop_process", "write_all"]
