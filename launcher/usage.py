"""What a process of a run uses: its CPU time and its proportional memory, read from outside.

For the benchmarks (``swarm bench swarm``, ``swarm bench floor``), which account the CPU and the
memory of every process of a run by role.
"""

from __future__ import annotations

import ctypes
import time
from pathlib import Path

_LIBC = ctypes.CDLL(None, use_errno=True)  # clock_getcpuclockid(3)


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (all its threads), 0 if gone.

    Read from the process's CPU-time clock, in nanoseconds: a short run's agent spends a few
    ms, below the 10 ms ticks of ``/proc/<pid>/stat``."""
    clock = ctypes.c_int()
    if _LIBC.clock_getcpuclockid(pid, ctypes.byref(clock)) != 0:
        return 0.0
    try:
        return time.clock_gettime(clock.value)
    except OSError:  # exited between the two calls
        return 0.0


def pss_kib(pid: int) -> int | None:
    """Proportional set size of ``pid`` in KiB (``/proc/<pid>/smaps_rollup``), None if gone."""
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None
