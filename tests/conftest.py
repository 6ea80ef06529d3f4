"""Session-wide checks for every test: nothing it started is left behind.

After each test's teardown, every thread, child process (a zombie too: it was never waited for), listening socket
(TCP or Unix) and open FIFO or pseudo-terminal of this process that was not there before the test's setup is a leak,
and the test fails in its teardown naming what it left. What a module- or session-scoped fixture opened during the
setup is its fixture's, not the test's: it must be gone when the session ends (checked then, naming the test whose
setup opened it). Shared fixtures of the suites live in the conftest.py files beside them.
"""

from __future__ import annotations

import os
import stat
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

GRACE_S = 1.0  # a resource being released as the teardown ends (a process being reaped) gets this long
POLL_S = 0.05


@dataclass(frozen=True)
class Resources:
    """What this process holds that a test may leave behind; each entry is (kind, identity, description)."""

    items: frozenset[tuple[str, str, str]]

    def __sub__(self, other: Resources) -> Resources:
        keys = {(k, i) for k, i, _ in other.items}
        return Resources(frozenset(e for e in self.items if (e[0], e[1]) not in keys))

    def __or__(self, other: Resources) -> Resources:
        return Resources(self.items | other.items)

    def keys(self) -> set[tuple[str, str]]:
        return {(k, i) for k, i, _ in self.items}

    def describe(self) -> str:
        return "; ".join(f"{kind} {text}" for kind, _, text in sorted(self.items))


def _threads() -> Iterator[tuple[str, str, str]]:
    main = threading.main_thread()
    for thread in threading.enumerate():
        if thread is not main and thread.is_alive():
            yield "thread", f"{thread.ident}:{id(thread)}", repr(thread.name)


def _children(pid: int) -> Iterator[tuple[str, str, str]]:
    """Direct children of pid (from /proc), with their state (Z: exited, never waited for) and command."""
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", encoding="ascii", errors="replace") as f:
                text = f.read()
        except OSError:
            continue
        head, _, tail = text.rpartition(")")
        fields = tail.split()
        if len(fields) < 2 or fields[1] != str(pid):
            continue
        name = head.partition("(")[2]
        yield "child process", entry.name, f"pid {entry.name} ({name}, state {fields[0]})"


def _socket_table() -> dict[str, str]:
    """Listening sockets of the machine by inode: TCP (state 0A) and Unix (flag __SO_ACCEPTCON)."""
    table: dict[str, str] = {}
    for name in ("tcp", "tcp6"):
        try:
            with open(f"/proc/net/{name}", encoding="ascii") as f:
                lines = f.readlines()[1:]
        except OSError:
            continue
        for line in lines:
            cols = line.split()
            if len(cols) > 9 and cols[3] == "0A":
                port = int(cols[1].rsplit(":", 1)[1], 16)
                table[cols[9]] = f"{name} port {port}"
    try:
        with open("/proc/net/unix", encoding="utf-8", errors="replace") as f:
            lines = f.readlines()[1:]
    except OSError:
        lines = []
    for line in lines:
        cols = line.split()
        if len(cols) >= 7 and int(cols[3], 16) & 0x10000:
            table[cols[6]] = "unix " + (cols[7] if len(cols) > 7 else "(unnamed)")
    return table


def _descriptors() -> Iterator[tuple[str, str, str]]:
    """Listening sockets, named FIFOs and pseudo-terminals among this process's open file descriptors."""
    listening: dict[str, str] | None = None
    for entry in os.scandir("/proc/self/fd"):
        try:
            target = os.readlink(entry.path)
        except OSError:
            continue
        if target.startswith("socket:["):
            if listening is None:
                listening = _socket_table()
            inode = target[8:-1]
            if inode in listening:
                yield "listening socket", inode, f"fd {entry.name}: {listening[inode]}"
        elif target.startswith("/dev/pts/") or target == "/dev/ptmx":
            yield "pseudo-terminal", f"{entry.name}:{target}", f"fd {entry.name}: {target}"
        elif target.startswith("/"):
            try:
                mode = os.stat(entry.path).st_mode
            except OSError:
                continue
            if stat.S_ISFIFO(mode):
                yield "FIFO", f"{entry.name}:{target}", f"fd {entry.name}: {target}"


def snapshot() -> Resources:
    """Threads, child processes, listening sockets, FIFOs and ptys this process holds now."""
    return Resources(frozenset([*_threads(), *_children(os.getpid()), *_descriptors()]))


def left_behind(before: Resources, excused: Resources = Resources(frozenset())) -> Resources:
    """What is held now and was not before (nor excused), waiting up to GRACE_S for it to go."""
    leaked = snapshot() - before - excused
    deadline = time.monotonic() + GRACE_S
    for _ in range(int(GRACE_S / POLL_S) + 1):
        if not leaked.items or time.monotonic() >= deadline:
            break
        time.sleep(POLL_S)
        leaked = snapshot() - before - excused
    return leaked


_BEFORE = pytest.StashKey[Resources]()
_FIXTURES_OWN = pytest.StashKey[Resources]()
_deferred: dict[tuple[str, str], tuple[str, str]] = {}  # (kind, identity) -> (description, test that opened it)


def _sets_up_a_wider_fixture(item: pytest.Item) -> bool:
    """Whether this item's setup creates a module-, class- or session-scoped fixture (not cached yet)."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(d.scope != "function" and getattr(d, "cached_result", None) is None
               for defs in info.name2fixturedefs.values() for d in defs)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Iterator[None]:
    item.stash[_BEFORE] = snapshot()
    wider = _sets_up_a_wider_fixture(item)
    try:
        return (yield)
    finally:
        opened = snapshot() - item.stash[_BEFORE]
        own = opened if wider else Resources(frozenset())
        item.stash[_FIXTURES_OWN] = own
        for kind, ident, text in own.items:
            _deferred.setdefault((kind, ident), (text, item.nodeid))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    result = yield
    before = item.stash.get(_BEFORE, None)
    if before is not None:
        excused = item.stash.get(_FIXTURES_OWN, Resources(frozenset()))
        # Fixture-owned resources stay excused while they live; once gone they are no longer deferred.
        held = snapshot().keys()
        for key in list(_deferred):
            if key not in held:
                del _deferred[key]
        leaked = left_behind(before, excused | _deferred_resources())
        if leaked.items:
            pytest.fail(f"the test left behind: {leaked.describe()} (stop and join, kill and wait, close what it "
                        "starts)", pytrace=False)
    return result


def _deferred_resources() -> Resources:
    return Resources(frozenset((k, i, text) for (k, i), (text, _) in _deferred.items()))


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    held = snapshot().keys()
    remaining = {key: value for key, value in _deferred.items() if key in held}
    if remaining:
        lines = [f"  {key[0]} {text} (opened by the setup of {nodeid})" for key, (text, nodeid) in remaining.items()]
        print("\nleak check: fixtures left behind at the end of the session:\n" + "\n".join(lines))
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
