"""What an installed package relies on: the dialect found without writing into pymavlink, the XML a user's own mavgen
can read, and setup.py's build step (dialect, native core, host firmware) working from the sources alone."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from hil import native
from station.link import dialect

REPO = Path(__file__).resolve().parents[1]


def test_the_dialect_loads_for_mavutil_in_process() -> None:
    from pymavlink import mavutil

    module = dialect.load()
    assert module.MAVLINK_MSG_ID_CS_ROBOT_STATE == 42100
    mavutil.set_dialect("clusterspace")
    assert mavutil.mavlink is module
    assert Path(module.__file__).resolve() == dialect.find_module_file().resolve()


def test_a_users_own_mavgen_generates_c_and_python_from_the_shipped_xml(tmp_path: Path) -> None:
    xml = dialect.write_xml(tmp_path / "xml")
    assert sorted(p.name for p in xml.parent.iterdir()) == ["clusterspace.xml", "common.xml", "minimal.xml",
                                                             "standard.xml"]
    mavgen = [sys.executable, "-m", "pymavlink.tools.mavgen", "--wire-protocol=2.0"]
    subprocess.run([*mavgen, "--lang=C", "-o", str(tmp_path / "c"), str(xml)], check=True, capture_output=True,
                   timeout=300)
    assert (tmp_path / "c" / "clusterspace" / "mavlink_msg_cs_robot_state.h").is_file()
    subprocess.run([*mavgen, "--lang=Python3", "-o", str(tmp_path / "cs.py"), str(xml)], check=True,
                   capture_output=True, timeout=300)
    assert "CS_SYSTEM_ID_STATION = 255" in (tmp_path / "cs.py").read_text()


def test_the_command_line_names_what_it_wrote_and_refuses_an_unwritable_dir(tmp_path: Path) -> None:
    ok = subprocess.run([sys.executable, "-m", "station.link.dialect", "where"], capture_output=True, text=True,
                        timeout=60, cwd=tmp_path)
    assert ok.returncode == 0 and "clusterspace.py" in ok.stdout and "clusterspace.xml" in ok.stdout
    blocker = tmp_path / "file"
    blocker.write_text("")
    bad = subprocess.run([sys.executable, "-m", "station.link.dialect", "xml", str(blocker / "sub")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_the_build_step_of_setup_py_makes_a_working_dialect_native_core_and_firmware(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("clusterspace_setup", REPO / "setup.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # not __main__: setup() is not called
    out = tmp_path / "pkg"
    module.build_artifacts(out / "clusterspace.py", out / "libhilnative.so", out / "robot", out / "protocol")
    assert sorted(p.name for p in (out / "protocol").iterdir()) == ["clusterspace.xml", "constants.toml"]
    assert "class MAVLink_cs_target_fix_message" in (out / "clusterspace.py").read_text()
    assert (out / "libcsrobot.so").is_file()  # the firmware library, found beside the native core that links it
    lib = native.load(out / "libhilnative.so")
    assert lib.hil_native_abi_version() == native.ABI_VERSION and lib.cs_lib_abi_version() == native.LIB_ABI_VERSION
    helped = subprocess.run([str(out / "robot"), "--help"], capture_output=True, text=True, timeout=30)
    assert helped.returncode == 0 and "--hil" in helped.stdout + helped.stderr
