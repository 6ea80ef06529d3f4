"""The session-wide leak check (tests/conftest.py) fails a test that leaves a thread, a child process, a listening
socket or a FIFO behind, and passes one that stops and joins, kills and waits, closes."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

CONFTEST = Path(__file__).with_name("conftest.py")

LEAKY = '''
import os, socket, subprocess, sys, threading, time

import pytest

_stop = threading.Event()
_kept = []


def test_thread_left_running():
    threading.Thread(target=_stop.wait, name="forgotten", daemon=True).start()


def test_child_never_waited_for():
    _kept.append(subprocess.Popen([sys.executable, "-c", "pass"]))  # exits, but stays a zombie: nobody waits


def test_listening_socket_left_open():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    _kept.append(s)


def test_fifo_left_open(tmp_path):
    path = tmp_path / "f.fifo"
    os.mkfifo(path)
    _kept.append(os.open(path, os.O_RDONLY | os.O_NONBLOCK))


@pytest.fixture(scope="module")
def module_server():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    yield s
    s.close()


def test_a_module_fixture_may_hold_a_server_while_its_tests_run(module_server):
    assert module_server.fileno() >= 0


def test_everything_stopped_and_closed(tmp_path):
    t = threading.Thread(target=time.sleep, args=(0.01,))
    t.start()
    t.join()
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    s.close()


def test_zz_release_what_the_leaky_ones_kept():
    _stop.set()
    for thing in _kept:
        if isinstance(thing, int):
            os.close(thing)
        elif isinstance(thing, subprocess.Popen):
            thing.wait()
        else:
            thing.close()
'''


def test_leaks_fail_their_test_in_teardown_and_clean_tests_pass(pytester: pytest.Pytester) -> None:
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makepyfile(test_leaky=LEAKY)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-q")
    result.assert_outcomes(passed=7, errors=4)
    out = result.stdout.str()
    for what in ("thread 'forgotten'", "child process", "listening socket", "FIFO"):
        assert what in out, out
    assert "fixtures left behind" not in out
