"""Where the built files the HIL runs are found: the native core, the host firmware and the QEMU image.

A checkout's ``make`` builds them into ``build/``, ``pip install -e .`` into ``build/pip/`` and ``pip install .`` into
the package itself (``hil/_generated/``); ``find`` takes the first that exists, in that order.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["ARM_IMAGE", "HOST_FIRMWARE", "NATIVE_LIBRARY", "PACKAGED_DIR", "REPO", "candidates", "find"]

REPO = Path(__file__).resolve().parents[1]
PACKAGED_DIR = Path(__file__).resolve().parent / "_generated"
# Paths relative to a build directory (build/ or build/pip/); the package keeps only the file names.
NATIVE_LIBRARY = "hil/libhilnative.so"
HOST_FIRMWARE = "host/robot"
ARM_IMAGE = "arm/robot.elf"


def candidates(relative: str) -> list[Path]:
    """Where ``relative`` (one of the names above) may be, in the order ``find`` looks."""
    return [REPO / "build" / relative, REPO / "build" / "pip" / relative, PACKAGED_DIR / Path(relative).name]


def find(relative: str) -> Path:
    """The first of ``candidates(relative)`` that exists, else the first (the path ``make`` builds, for messages)."""
    paths = candidates(relative)
    return next((p for p in paths if p.is_file()), paths[0])
