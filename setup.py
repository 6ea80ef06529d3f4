"""Packaging of clusterspace (metadata in pyproject.toml): the build step that makes ``pip install .`` and
``pip install -e .`` give a working station, HIL and CAN interface without ``make``.

At build time it generates what the packages load at run time, from the same sources ``make`` uses:
- the MAVLink dialect (mavgen of protocol/clusterspace.xml, pymavlink is a build requirement) for station.link.dialect;
- build/generated/c/cs_constants.h's twin, for the C below (protocol/tools/gen_constants.py);
- the firmware library (firmware/core/*.c with firmware/ports/lib/robot_lib.c: libcsrobot.so), the HIL's native
  core beside it (hil/native/*.c, libhilnative.so, which links the library and finds it beside itself) and the host
  firmware (firmware/core/*.c with firmware/ports/host/*.c), compiled with the system's C compiler (gcc, else cc);
  without one the build says so and the HIL names the missing file when it starts.

A wheel gets them inside its packages (station/_generated/, station/protocol/, hil/_generated/); an editable install
writes them into build/pip/ of the checkout, beside make's build/ (which is looked at first, see hil/artifacts.py).
The Makefile's own editable install sets CLUSTERSPACE_SKIP_BUILD_STEP=1: make builds these itself.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
SKIP_ENV = "CLUSTERSPACE_SKIP_BUILD_STEP"
C_FLAGS = ["-std=c99", "-O2", "-Wall", "-Ifirmware/core", "-Ifirmware/hal"]
INCLUDED_XML = ("common.xml", "standard.xml", "minimal.xml")
ROBOT_LIBRARY = "libcsrobot.so"  # the firmware library, beside the native core that links it


def _log(text: str) -> None:
    print(f"clusterspace build: {text}", file=sys.stderr, flush=True)


def _run(cmd: list[str], what: str) -> None:
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(
                              [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])})
    if done.returncode != 0:
        raise RuntimeError(f"{what} failed ({' '.join(cmd[:3])} ...):\n{done.stdout}{done.stderr}")


def _generate_dialect(gen: Path) -> None:
    """mavgen C and Python of protocol/clusterspace.xml into gen/c and gen/python, cs_constants.h into gen/c."""
    import pymavlink

    xml = gen / "xml"
    xml.mkdir(parents=True)
    shutil.copyfile(ROOT / "protocol" / "clusterspace.xml", xml / "clusterspace.xml")
    for name in INCLUDED_XML:
        shutil.copyfile(Path(pymavlink.__file__).parent / "dialects" / "v20" / name, xml / name)
    mavgen = [sys.executable, "-m", "pymavlink.tools.mavgen", "--wire-protocol=2.0", "--strict-units"]
    _run([*mavgen, "--lang=C", "-o", str(gen / "c"), str(xml / "clusterspace.xml")], "mavgen C")
    (gen / "python").mkdir()
    _run([*mavgen, "--lang=Python3", "-o", str(gen / "python" / "clusterspace.py"), str(xml / "clusterspace.xml")],
         "mavgen Python")
    _run([sys.executable, "protocol/tools/gen_constants.py", "--out", str(gen / "c" / "cs_constants.h")],
         "gen_constants")


def _compile(gen: Path, library: Path, firmware: Path) -> None:
    """The HIL native core and the host firmware; skipped with a message when there is no C compiler."""
    cc = shutil.which(os.environ.get("CC", "")) or shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        _log("no C compiler (gcc or cc): the HIL's native core and host firmware are not built; install gcc and "
             "reinstall to run the HIL")
        return
    include = [f"-I{gen / 'c'}"]
    library.parent.mkdir(parents=True, exist_ok=True)
    firmware.parent.mkdir(parents=True, exist_ok=True)
    core = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "firmware" / "core").glob("*.c"))
    robot_library = library.parent / ROBOT_LIBRARY
    _run([cc, *C_FLAGS, *include, "-Ifirmware/ports/lib", "-fPIC", "-shared", *core, "firmware/ports/lib/robot_lib.c",
          "-lm", "-o", str(robot_library)], "compiling the firmware library")
    native = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "hil" / "native").glob("*.c"))
    _run([cc, *C_FLAGS, *include, "-Ifirmware/ports/lib", "-Ihil/native", "-fPIC", "-fvisibility=hidden",
          "-D_POSIX_C_SOURCE=200809L", "-shared", *native, f"-L{library.parent}", "-lcsrobot", "-Wl,-rpath,$ORIGIN",
          "-lm", "-o", str(library)], "compiling the HIL native core")
    _run([cc, *C_FLAGS, *include, "-Ifirmware/ports/host", "-D_XOPEN_SOURCE=700", "-D_DEFAULT_SOURCE",
          "firmware/ports/host/main.c", "firmware/ports/host/host_io.c", *core, "-lm", "-o", str(firmware)],
         "compiling the host firmware")
    _log(f"built {robot_library}, {library} and {firmware}")


def build_artifacts(dialect: Path, library: Path, firmware: Path, protocol: Path | None) -> None:
    """Generate the dialect module at ``dialect``, compile the library and firmware, copy the protocol files into
    ``protocol`` (None: the checkout's protocol/ is used)."""
    with tempfile.TemporaryDirectory(prefix="clusterspace-build-") as tmp:
        gen = Path(tmp)
        _generate_dialect(gen)
        dialect.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(gen / "python" / "clusterspace.py", dialect)
        if protocol is not None:
            protocol.mkdir(parents=True, exist_ok=True)
            for name in ("clusterspace.xml", "constants.toml"):
                shutil.copyfile(ROOT / "protocol" / name, protocol / name)
        _compile(gen, library, firmware)


class BuildPyWithGenerated(build_py):
    """build_py, then the generated files (see the module docstring)."""

    def run(self) -> None:
        super().run()
        if os.environ.get(SKIP_ENV):
            return
        if getattr(self, "editable_mode", False):
            out = ROOT / "build" / "pip"
            build_artifacts(out / "generated" / "python" / "clusterspace.py", out / "hil" / "libhilnative.so",
                            out / "host" / "robot", None)
        else:
            lib = Path(self.build_lib)
            build_artifacts(lib / "station" / "link" / "_generated" / "clusterspace.py",
                            lib / "hil" / "_generated" / "libhilnative.so", lib / "hil" / "_generated" / "robot",
                            lib / "station" / "protocol")


if __name__ == "__main__":  # setuptools runs this file as __main__; tests import it for build_artifacts
    setup(cmdclass={"build_py": BuildPyWithGenerated})
