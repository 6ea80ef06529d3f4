"""The sweep's progress bar on stderr: trials done of the plan, failed, running, the rate of this run and the ETA.
Redrawn in place on a terminal (at most every REDRAW_S); otherwise one line at each 5 % and at least every
LINE_EVERY_S."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["SweepProgress", "format_duration"]

REDRAW_S = 0.2
LINE_EVERY_S = 60.0
WIDTH = 28


def format_duration(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class SweepProgress:
    """``total`` trials in the plan, ``kept`` of them finished by earlier runs."""

    def __init__(self, total: int, kept: int, stream: TextIO | None = None, enabled: bool = True) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled = enabled
        self.total, self.kept = total, kept
        self.done = self.failed = self.running = 0
        self.t0 = time.monotonic()
        self._drawn = 0.0
        self._line_at = self.t0
        self._twentieth = -1

    def finished(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        self.running = max(0, self.running - 1)
        self.draw(force=True)

    def tick(self, running: int) -> None:
        self.running = running
        self.draw()

    def text(self) -> str:
        n = self.kept + self.done
        frac = n / self.total if self.total else 1.0
        filled = int(round(frac * WIDTH))
        elapsed = time.monotonic() - self.t0
        left = self.total - n
        if self.done and elapsed > 0:
            rate_h = self.done / elapsed * 3600.0
            eta = format_duration(left * elapsed / self.done) if left else "0:00"
            speed = f"{rate_h:,.0f} trials/h"
        else:
            eta, speed = "--:--", "-- trials/h"
        failed = f", {self.failed} failed" if self.failed else ""
        return (f"[{'#' * filled}{'.' * (WIDTH - filled)}] {n}/{self.total} trials{failed}, {self.running} running, "
                f"{speed}, elapsed {format_duration(elapsed)}, ETA {eta}")

    def draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            if force or now - self._drawn >= REDRAW_S:
                self._drawn = now
                self.stream.write("\r" + self.text() + "\x1b[K")
                self.stream.flush()
            return
        n = self.kept + self.done
        twentieth = int(20 * n / self.total) if self.total else 20
        if twentieth > self._twentieth or now - self._line_at >= LINE_EVERY_S:
            self._twentieth, self._line_at = twentieth, now
            self.stream.write("sweep: " + self.text() + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\r" + self.text() + "\x1b[K\n")
            self.stream.flush()
