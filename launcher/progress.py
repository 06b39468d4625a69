"""Progress of a run on stderr: a live bar with ETA and real-time factor on a terminal (rich),
a plain line per 10 % otherwise (logs, CI). Wall time here is for the eye only."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any


class TickProgress:
    """``progress(tick, last)`` for :func:`launcher.runner.execute`; ``dt``: simulated s per tick.

    :meth:`phase` is its ``on_phase``: the start-up phases (routers, recorder, world, agents alive)
    as a bar of their own before the ticks' bar, or a plain line as each phase completes.
    """

    def __init__(self, dt: float, label: str = "ticks", stream: Any = None) -> None:
        self.dt = dt
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.shown = -1
        self._bar: Any = None
        self._task: Any = None
        self._t0: float | None = None
        self._phase_tasks: dict[str, Any] = {}  # phase -> its rich task (on a terminal)
        self._phases_shown: set[str] = set()  # phases whose plain line is out
        self._phase_t0 = time.monotonic()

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

    def phase(self, name: str, done: int, total: int) -> None:
        """Start-up phase ``name`` has ``done`` of ``total`` parts up (agents alive, routers, ...)."""
        if self.tty:
            bar = self._open()
            task = self._phase_tasks.get(name)
            if task is None:
                task = self._phase_tasks[name] = bar.add_task(f"start-up: {name}", total=total, rtf="-")
            bar.update(task, completed=done, total=total)
            return
        finished = done >= total
        if finished and name not in self._phases_shown:
            self._phases_shown.add(name)
            took = time.monotonic() - self._phase_t0
            print(f"start-up: {name} {done}/{total} up at {took:.1f} s", file=self.stream, flush=True)

    def _open(self) -> Any:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        if self._bar is None:
            self._bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("rtf {task.fields[rtf]}"), TimeElapsedColumn(), TextColumn("eta"),
                                 TimeRemainingColumn(), console=Console(file=self.stream), transient=False)
            self._bar.start()
        return self._bar

    def _live(self, tick: int, last: int) -> None:
        bar = self._open()
        if self._task is None:
            self._task = bar.add_task(self.label, total=last, rtf="-")
        bar.update(self._task, completed=tick, total=last, rtf=f"{self._rtf(tick):.2f}")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


class Steps:
    """A benchmark's or experiment's steps on stderr: ``note`` lines and a rich bar per task on a
    terminal, plain lines otherwise. ``name`` prefixes every line (``bench coverage: ...``)."""

    def __init__(self, name: str, stream: Any = None) -> None:
        self.name = name
        self.stream = stream if stream is not None else sys.stderr
        self._rich: Any = None
        if getattr(self.stream, "isatty", lambda: False)():
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._rich = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                                  TimeElapsedColumn(), console=Console(file=self.stream), transient=True)

    def __enter__(self) -> Steps:
        if self._rich is not None:
            self._rich.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._rich is not None:
            self._rich.stop()

    def note(self, text: str) -> None:
        if self._rich is not None:
            self._rich.console.print(f"[dim]{self.name}:[/dim] {text}", highlight=False)
        else:
            print(f"{self.name}: {text}", file=self.stream, flush=True)

    @contextlib.contextmanager
    def task(self, description: str, total: int) -> Iterator[Callable[[int, int], None]]:
        """A callback ``(done, total)`` for the task's duration (a run's ``progress``)."""
        if self._rich is None:
            self.note(description)
            yield lambda done, total: None
            return
        task = self._rich.add_task(description, total=total)
        try:
            yield lambda done, total: self._rich.update(task, completed=done, total=total)
        finally:
            self._rich.remove_task(task)


@contextlib.contextmanager
def run_progress(dt: float, label: str, stream: Any = None) -> Iterator[TickProgress]:
    """A :class:`TickProgress` for one run (a benchmark's, an experiment's), closed at the end."""
    shown = TickProgress(dt, label=label, stream=stream)
    try:
        yield shown
    finally:
        shown.close()
