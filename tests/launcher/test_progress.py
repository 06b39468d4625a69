"""A run's progress: plain lines per 10 % off a terminal, a live bar with M/N and RTF on one."""

from __future__ import annotations

import io

from launcher.progress import TickProgress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_one_line_per_tenth_with_the_real_time_factor():
    out = io.StringIO()
    progress = TickProgress(0.1, stream=out)
    for tick in range(0, 41):
        progress(tick, 40)
    progress.close()
    lines = out.getvalue().splitlines()
    assert [line.split()[1] for line in lines] == [f"{t}/40" for t in range(0, 41, 4)]
    assert all(" rtf " in line for line in lines)


def test_on_a_terminal_a_live_bar_that_ends_at_the_last_tick():
    out = Terminal()
    progress = TickProgress(0.1, stream=out)
    for tick in range(0, 21):
        progress(tick, 20)
    progress.close()
    text = out.getvalue()
    assert "20/20" in text and "rtf" in text and "eta" in text
