"""Sweeps on Ray: a Ray head started here on loopback (two CPUs, no dashboard), the same small sweep run locally and
as Ray tasks, the same report for every trial (wall-clock fields aside); every Ray server listens on loopback only,
and ending the head by its PID ends all of Ray's processes."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from hil.sweep.driver import comparable
from tests.hil.sweep_support import REPO, alive, descendants, wait_for, write_small_sweep

pytest.importorskip("ray", reason="Ray is an optional extra (pip install .[ray]); make setup installs it")

LOOPBACK = {"0100007F", "00000000000000000000000001000000", "0000000000000000FFFF00000100007F"}  # /proc/net/tcp*


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ray_env(token: str) -> dict[str, str]:
    """Ray on one machine, on loopback: without RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 Ray on Linux replaces
    127.0.0.1 by the machine's outward address and binds its servers there."""
    return {**os.environ, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0",
            "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": token}


@pytest.fixture(scope="module")
def ray_head() -> Iterator[tuple[str, dict[str, str], subprocess.Popen[bytes]]]:
    temp = Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))  # short: Ray's socket paths must fit in 107 bytes
    env = ray_env(secrets.token_hex(32))
    port = _free_port()
    log = (temp / "head.log").open("wb")
    head = subprocess.Popen(
        [str(Path(sys.executable).with_name("ray")), "start", "--head", "--block", "--node-ip-address=127.0.0.1",
         f"--port={port}", f"--dashboard-agent-listen-port={_free_port()}", "--num-cpus=2", "--include-dashboard=false",
         "--disable-usage-stats", f"--temp-dir={temp}", "--object-store-memory=80000000"],
        stdout=log, stderr=subprocess.STDOUT, env=env, cwd=REPO)
    try:
        wait_for(lambda: b"Ray runtime started" in (temp / "head.log").read_bytes() or head.poll() is not None,
                 120, "the Ray head to start")
        assert head.poll() is None, (temp / "head.log").read_text()[-2000:]
        yield f"127.0.0.1:{port}", env, head
    finally:
        below = descendants(head.pid)
        head.send_signal(signal.SIGTERM)  # ray start --block ends every process it started
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait(timeout=10)
        log.close()
        wait_for(lambda: not alive(below), 30, "Ray's processes to end")
        shutil.rmtree(temp, ignore_errors=True)


def _listening(pids: list[int]) -> list[tuple[int, str]]:
    """(pid, local address in hex) of every TCP socket in LISTEN state these processes hold."""
    inodes: dict[str, int] = {}
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("socket:["):
                    inodes[target[8:-1]] = pid
        except OSError:
            continue
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:
                out.append((inodes[fields[9]], fields[1].split(":")[0]))
    return out


@pytest.mark.slow
def test_the_same_trials_on_ray_give_the_same_reports_as_local_workers(ray_head, tmp_path: Path) -> None:
    address, env, head = ray_head
    sweep = write_small_sweep(tmp_path / "small.toml")
    runs = {}
    for name, extra in (("local", []), ("ray", ["--ray", address])):
        out = tmp_path / name
        res = subprocess.run([sys.executable, "-m", "hil", "sweep", str(sweep), "--out", str(out), "--quiet", *extra],
                             capture_output=True, text=True, timeout=600, env=env, cwd=REPO)
        assert res.returncode == 0, res.stdout + res.stderr
        assert "4 to run on " + ("Ray cluster at 127.0.0.1:" if extra else "2 local worker") in res.stdout
        runs[name] = out
    ids = sorted(p.name for p in (runs["local"] / "trials").iterdir())
    assert ids == sorted(p.name for p in (runs["ray"] / "trials").iterdir()) and len(ids) == 4
    for tid in ids:
        local = json.loads((runs["local"] / "trials" / tid / "report.json").read_text())
        remote = json.loads((runs["ray"] / "trials" / tid / "report.json").read_text())
        assert comparable(local) == comparable(remote), tid
        assert local["wall_time_s"] > 0 and remote["wall_time_s"] > 0
    summaries = [json.loads((runs[n] / "summary.json").read_text()) for n in ("local", "ray")]
    assert [p["metrics"] for p in summaries[0]["points"]] == [p["metrics"] for p in summaries[1]["points"]]
    sockets = _listening([head.pid, *descendants(head.pid)])
    assert sockets and all(addr in LOOPBACK for _, addr in sockets), sockets


@pytest.mark.slow
def test_an_unreachable_ray_cluster_is_one_line(tmp_path: Path) -> None:
    sweep = write_small_sweep(tmp_path / "small.toml", seeds=1)
    res = subprocess.run([sys.executable, "-m", "hil", "sweep", str(sweep), "--out", str(tmp_path / "out"),
                          "--ray", f"127.0.0.1:{_free_port()}", "--quiet"],
                         capture_output=True, text=True, timeout=300, env=ray_env(secrets.token_hex(32)), cwd=REPO)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "cannot connect to the Ray cluster at 127.0.0.1:" in res.stderr
