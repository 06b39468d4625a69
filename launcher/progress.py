"""Progress of a run on stderr: a live bar with ETA and real-time factor on a terminal (rich),
a plain line per 10 % otherwise (logs, CI). Wall time here is for the eye only."""

from __future__ import annotations

import sys
import time
from typing import Any


class TickProgress:
    """``progress(tick, last)`` for :func:`launcher.runner.execute`; ``dt``: simulated s per tick."""

    def __init__(self, dt: float, label: str = "ticks", stream: Any = None) -> None:
        self.dt = dt
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.shown = -1
        self._bar: Any = None
        self._task: Any = None
        self._t0: float | None = None

    def _rtf(self, tick: int) -> float:
        wall = time.monotonic() - (self._t0 or time.monotonic())
        return tick * self.dt / wall if wall > 0 else float("nan")

    def __call__(self, tick: int, last: int) -> None:
        if self._t0 is None:
            self._t0 = time.monotonic()
        if self.tty:
            self._live(tick, last)
            return
        percent = 100 * tick // max(last, 1)
        if percent // 10 > self.shown:
            self.shown = percent // 10
            print(f"tick {tick}/{last} ({percent}%)  rtf {self._rtf(tick):.2f}", file=self.stream, flush=True)

    def _live(self, tick: int, last: int) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        if self._bar is None:
            self._bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("rtf {task.fields[rtf]}"), TimeElapsedColumn(), TextColumn("eta"),
                                 TimeRemainingColumn(), console=Console(file=self.stream), transient=False)
            self._bar.start()
            self._task = self._bar.add_task(self.label, total=last, rtf="-")
        self._bar.update(self._task, completed=tick, total=last, rtf=f"{self._rtf(tick):.2f}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
