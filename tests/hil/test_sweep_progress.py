"""The sweep's progress line: trials done of the plan (earlier runs' included), failures, the rate and the ETA from
this run's own trials."""

from __future__ import annotations

import io

from hil.sweep.progress import SweepProgress, format_duration


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_eta_comes_from_the_rate_of_this_runs_trials() -> None:
    out = io.StringIO()
    bar = SweepProgress(total=100, kept=40, stream=out)
    assert "40/100 trials" in bar.text() and "ETA --:--" in bar.text()
    bar.t0 -= 60.0  # one minute into the run
    for ok in (True, True, False, True, True, True):
        bar.finished(ok)
    text = bar.text()
    assert "46/100 trials, 1 failed" in text and "360 trials/h" in text
    assert "ETA 9:00" in text  # 54 left at 6 a minute
    lines = out.getvalue().splitlines()
    assert lines and all(line.startswith("sweep: [") for line in lines)  # not a terminal: whole lines


def test_on_a_terminal_the_line_is_redrawn_in_place() -> None:
    out = _Tty()
    bar = SweepProgress(total=4, kept=0, stream=out)
    bar.finished(True)
    bar.close()
    assert out.getvalue().startswith("\r[#######") and out.getvalue().endswith("\n") and out.getvalue().count("\n") == 1


def test_durations_read_as_minutes_or_hours() -> None:
    assert format_duration(59.6) == "1:00" and format_duration(754) == "12:34" and format_duration(3725) == "1:02:05"
