"""The clusterspace MAVLink dialect for pymavlink: found where the build put it, without writing into pymavlink.

``load()`` returns the generated module (mavgen's Python output of protocol/clusterspace.xml) and registers it as
``pymavlink.dialects.v20.clusterspace`` and ``...v10.clusterspace`` in this process, so
``mavutil.mavlink_connection(url, dialect="clusterspace")`` works. It looks, in order, in the checkout's
``build/generated/python/`` (``make protocol-generate``, done by every make target that runs Python), in
``build/pip/generated/python/`` (``pip install -e .``) and in the installed package (``pip install .``). Missing
everywhere: ``DialectError``, one line saying how to make it.

For tools in other processes (``mavlogdump.py --dialect clusterspace``, MAVProxy ``--dialect=clusterspace``), and to
generate the dialect with one's own mavgen:

    python -m station.link.dialect install      # copy it into pymavlink's dialects folder (v20 and v10)
    python -m station.link.dialect uninstall    # remove that copy again
    python -m station.link.dialect xml DIR      # write clusterspace.xml and the common.xml it includes into DIR
    python -m station.link.dialect where        # print the module and XML this installation uses
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import sys
from pathlib import Path
from types import ModuleType

from station.constants import find_protocol_dir

__all__ = ["DIALECT", "DialectError", "find_module_file", "install", "load", "uninstall", "write_xml"]

DIALECT = "clusterspace"
_HERE = Path(__file__).resolve().parent
_REPO = _HERE.parents[1]
# Includes of clusterspace.xml, shipped by pymavlink beside its generated dialects.
INCLUDED_XML = ("common.xml", "standard.xml", "minimal.xml")


class DialectError(RuntimeError):
    """The generated dialect module (or pymavlink's folder) cannot be found or written; the message says why."""


def _candidates() -> list[Path]:
    return [_REPO / "build" / "generated" / "python" / f"{DIALECT}.py",
            _REPO / "build" / "pip" / "generated" / "python" / f"{DIALECT}.py",
            _HERE / "_generated" / f"{DIALECT}.py"]


def find_module_file() -> Path:
    """The generated dialect module this installation uses; raises DialectError when there is none."""
    for path in _candidates():
        if path.is_file():
            return path
    raise DialectError("the clusterspace MAVLink dialect is not generated: in a checkout run `make protocol-generate` "
                       "(make test and make demo do), or reinstall the package (pip install .)")


def load() -> ModuleType:
    """The generated dialect, registered for pymavlink in this process (see the module docstring)."""
    name = f"pymavlink.dialects.v20.{DIALECT}"
    module = sys.modules.get(name)
    if module is not None:
        return module
    try:
        path = find_module_file()
    except DialectError as missing:
        try:  # one copied into pymavlink's folder (python -m station.link.dialect install)
            from pymavlink.dialects.v20 import clusterspace as installed
        except ImportError:
            raise missing from None
        return _register(installed)
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise DialectError(f"cannot load the clusterspace dialect from {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise DialectError(f"cannot load the clusterspace dialect from {path}: {exc}") from None
    return _register(module)


def _register(module: ModuleType) -> ModuleType:
    import pymavlink.dialects.v10
    import pymavlink.dialects.v20

    for package in (pymavlink.dialects.v20, pymavlink.dialects.v10):
        sys.modules[f"{package.__name__}.{DIALECT}"] = module
        setattr(package, DIALECT, module)
    return module


def _pymavlink_dialect_dirs() -> list[Path]:
    import pymavlink

    base = Path(pymavlink.__file__).resolve().parent / "dialects"
    return [base / "v20", base / "v10"]


def install() -> list[Path]:
    """Copy the generated module into pymavlink's dialects/v20 and v10 (v10 gets the MAVLink 2 module too: mavutil
    imports dialects.v10.NAME until it has seen a MAVLink 2 packet, and the MAVLink 2 module parses MAVLink 1).
    Returns the files written; raises DialectError when the folder is not writable."""
    source = find_module_file()
    written = []
    for folder in _pymavlink_dialect_dirs():
        target = folder / f"{DIALECT}.py"
        try:
            if target.is_symlink():
                target.unlink()
            shutil.copyfile(source, target)
            for stale in (folder / "__pycache__").glob(f"{DIALECT}.*"):
                stale.unlink()
        except OSError as exc:
            raise DialectError(f"cannot write {target}: {exc.strerror or exc}") from None
        written.append(target)
    return written


def uninstall() -> list[Path]:
    """Remove what ``install`` wrote; returns the files removed."""
    removed = []
    for folder in _pymavlink_dialect_dirs():
        target = folder / f"{DIALECT}.py"
        if target.exists() or target.is_symlink():
            try:
                target.unlink()
            except OSError as exc:
                raise DialectError(f"cannot remove {target}: {exc.strerror or exc}") from None
            removed.append(target)
    return removed


def write_xml(directory: Path) -> Path:
    """Write clusterspace.xml and the XML files it includes (pymavlink's common.xml, standard.xml, minimal.xml) into
    ``directory``, so that any mavgen can generate the dialect from there. Returns the path of clusterspace.xml."""
    directory.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(find_protocol_dir() / f"{DIALECT}.xml", directory / f"{DIALECT}.xml")
    source = _pymavlink_dialect_dirs()[0]
    for name in INCLUDED_XML:
        if not (source / name).is_file():
            raise DialectError(f"pymavlink at {source} has no {name}: install pymavlink 2.4.50 or later")
        shutil.copyfile(source / name, directory / name)
    return directory / f"{DIALECT}.xml"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m station.link.dialect", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("install", help="copy the generated dialect into pymavlink's dialects folder (for mavlogdump, "
                                   "MAVProxy and other processes)")
    sub.add_parser("uninstall", help="remove that copy")
    xml = sub.add_parser("xml", help="write clusterspace.xml and the common.xml it includes into DIR (for mavgen)")
    xml.add_argument("dir", type=Path)
    sub.add_parser("where", help="print the generated module and the XML this installation uses")
    args = parser.parse_args(argv)
    try:
        if args.command == "install":
            for path in install():
                print(f"dialect: wrote {path}")
        elif args.command == "uninstall":
            for path in uninstall():
                print(f"dialect: removed {path}")
        elif args.command == "xml":
            print(f"dialect: wrote {write_xml(args.dir)} (and {', '.join(INCLUDED_XML)})")
        else:
            print(f"module {find_module_file()}\nxml {find_protocol_dir() / (DIALECT + '.xml')}")
    except (DialectError, OSError) as exc:
        print(f"dialect: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
