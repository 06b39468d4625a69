"""A run's progress: plain lines per 10 % off a terminal, a live bar with M/N and RTF on one."""

from __future__ import annotations

import io

from beaconswarm.launcher.progress import TickProgress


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


def test_start_up_phases_off_a_terminal_one_line_each_when_complete():
    out = io.StringIO()
    progress = TickProgress(0.1, stream=out)
    progress.phase("routers", 1, 1)
    for up in range(0, 51):
        progress.phase("agents", up, 50)
    progress.phase("agents", 50, 50)  # said once
    lines = out.getvalue().splitlines()
    assert [line.split(" up at ")[0] for line in lines] == ["start-up: routers 1/1", "start-up: agents 50/50"]


def test_start_up_phases_on_a_terminal_a_bar_each_before_the_ticks():
    out = Terminal()
    progress = TickProgress(0.1, stream=out)
    for up in range(0, 31):
        progress.phase("agents", up, 30)
    progress(5, 10)
    progress.close()
    text = out.getvalue()
    assert "start-up: agents" in text and "30/30" in text and "5/10" in text
    assert text.rindex("start-up: agents") < text.rindex("ticks")
