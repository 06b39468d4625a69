"""Process supervision: start every process of a run from a forkserver, watch, stop, reap.

Children come from ``multiprocessing``'s forkserver with the heavy modules preloaded (a fork
after ``zenoh.open`` hangs, and preloading makes hundreds of starts cheap); each child opens its
own Zenoh session. Every child watches the launcher (a pidfd: :func:`watch_launcher`) and asks the
kernel for a signal when its parent dies, ignores SIGINT
(a terminal's Ctrl-C reaches the whole process group; the launcher orchestrates the stop), and
the launcher joins or kills every child it started: no orphan survives a run.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import multiprocessing
import multiprocessing.forkserver
import os
import select
import signal
import threading
import tempfile
import time
from collections.abc import Iterable
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import Any

#: Modules imported once in the forkserver, shared copy-on-write by every child.
PRELOAD = [
    "numpy",
    "scipy.spatial",
    "msgspec",
    "zenoh",
    "beaconswarm.bus.session",
    "beaconswarm.bus.lockstep",
    "beaconswarm.agents.scenario",
    "beaconswarm.agents.localization",
    "beaconswarm.agents.world.process",
    "beaconswarm.agents.agent",
]
#: Imported last by the forkserver: the children's shared work done once, the heap frozen.
WARM = "beaconswarm.launcher.warm"
#: What an agent's process runs.
AGENT_TARGET = "beaconswarm.agents.agent.main"
_PR_SET_PDEATHSIG = 1


def context() -> multiprocessing.context.BaseContext:
    """The forkserver context with :data:`PRELOAD` (started now, before any Zenoh session opens)."""
    ctx = multiprocessing.get_context("forkserver")
    preload = list(PRELOAD)
    # Every registered behaviour's module (the built-in ones and the installed plug-ins').
    from beaconswarm.agents import behaviours

    behaviours.discover()
    preload += sorted({behaviours.get(name).factory.__module__ for name in behaviours.names()} - {"__main__"})
    with contextlib.suppress(ImportError):
        importlib.import_module("beaconswarm.recordings.recorder")
        preload.append("beaconswarm.recordings.recorder")
    ctx.set_forkserver_preload([*preload, WARM])
    multiprocessing.forkserver.ensure_running()
    return ctx


def watch_launcher(launcher: int, death_signal: int) -> None:
    """Send ``death_signal`` to this process as soon as process ``launcher`` ends.

    A child's parent is the forkserver, not the launcher, and the forkserver outlives a killed
    launcher for as long as any child does (every child holds the write end of its "alive" pipe):
    so a parent-death signal alone left the recorder, the forkserver and the resource tracker
    running for minutes after a SIGKILL of the launcher. A pidfd (Linux >= 5.3) becomes readable
    when its process exits, whoever its parent is, and is immune to pid reuse.
    """
    try:
        fd = os.pidfd_open(launcher)
    except ProcessLookupError:
        os.kill(os.getpid(), death_signal)
        return
    except (AttributeError, OSError):  # no pidfd here: the parent-death signal still holds
        return

    def wait() -> None:
        select.select([fd], [], [])
        os.kill(os.getpid(), death_signal)

    threading.Thread(target=wait, name="launcher-watch", daemon=True).start()


def _child(target: str, death_signal: int, kwargs: dict[str, Any], launcher: int | None = None,
           netns: str | None = None) -> None:
    """Entry point of every child: die with the launcher, leave Ctrl-C to it, enter its host's
    network namespace (``netns``, :mod:`launcher.netns`) before any socket, run ``target``."""
    if netns is not None:
        from beaconswarm.launcher.netns import enter

        enter(netns)
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, death_signal)
    if launcher is not None:
        watch_launcher(launcher, death_signal)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if os.environ.get("RUST_LOG"):  # debugging aid: Zenoh's own log (its tracing writes to stdout)
        import zenoh

        zenoh.init_log_from_env_or("error")
    module, _, function = target.rpartition(".")
    body = getattr(importlib.import_module(module), function)
    profile = os.environ.get("SWARM_PROFILE_DIR")  # debugging aid: one cProfile dump per child
    if profile:
        import cProfile
        import time

        profiler = cProfile.Profile(time.process_time)
        try:
            profiler.runcall(body, **kwargs)
        finally:
            profiler.dump_stats(os.path.join(profile, f"{multiprocessing.current_process().name}.prof"))
    else:
        body(**kwargs)


class Supervisor:
    """The children of one run, by process name, in start order."""

    def __init__(self, ctx: multiprocessing.context.BaseContext | None = None) -> None:
        self.ctx = ctx or context()
        self.processes: dict[str, BaseProcess] = {}
        self.reported: dict[str, int] = {}
        self.killed: set[str] = set()  # ended on purpose (:meth:`kill`): not failures

    def start(self, name: str, target: str, *, death_signal: int = signal.SIGKILL, netns: str | None = None,
              **kwargs: Any) -> BaseProcess:
        """Start ``target`` (``"package.module.function"``) as child ``name`` with ``kwargs``;
        in network namespace ``netns`` if given (a test bed's host, :mod:`launcher.netns`).

        ``death_signal`` reaches the child if the launcher dies without stopping it
        (:func:`watch_launcher`): SIGKILL by default (a process blocked inside Zenoh cannot run a Python
        SIGTERM handler), SIGTERM for the recorder so that it can still finish its file.
        """
        process = self.ctx.Process(target=_child, args=(target, int(death_signal), kwargs, os.getpid(), netns), name=name, daemon=False)
        process.start()
        self.processes[name] = process
        self.reported.pop(name, None)  # a restarted process's own end is news again
        self.killed.discard(name)
        return process

    def kill(self, name: str, timeout: float = 5.0) -> bool:
        """SIGKILL child ``name`` on purpose (a scripted fault) and reap it: its end is not a
        failure. True if it was running."""
        process = self.processes.get(name)
        if process is None or process.exitcode is not None:
            return False
        with contextlib.suppress(ProcessLookupError):
            process.kill()
        process.join(timeout)
        self.reported[name] = process.exitcode if process.exitcode is not None else -signal.SIGKILL
        self.killed.add(name)
        return True

    def pause(self, name: str, stopped: bool) -> bool:
        """SIGSTOP (``stopped``) or SIGCONT child ``name`` (a ``hang`` fault); True if it was running."""
        process = self.processes.get(name)
        if process is None or process.exitcode is not None or process.pid is None:
            return False
        with contextlib.suppress(ProcessLookupError):
            os.kill(process.pid, signal.SIGSTOP if stopped else signal.SIGCONT)
        return True

    def running(self, names: Iterable[str] | None = None) -> list[str]:
        """Names (of ``names``, default all) whose process has not exited."""
        chosen = self.processes if names is None else names
        return [n for n in chosen if n in self.processes and self.processes[n].is_alive()]

    def failures(self) -> list[tuple[str, int]]:
        """Children that exited abnormally (nonzero exit code or a signal), not reported before."""
        out = []
        for name, process in self.processes.items():
            code = process.exitcode
            if code not in (None, 0) and name not in self.reported:
                self.reported[name] = code
                out.append((name, code))
        return out

    def wait(self, names: Iterable[str], timeout: float) -> list[str]:
        """Join ``names`` for at most ``timeout`` s in total; returns those still running."""
        deadline = time.monotonic() + timeout
        names = list(names)
        for name in names:
            self.processes[name].join(max(0.0, deadline - time.monotonic()))
        return self.running(names)

    def terminate(self, names: Iterable[str], grace: float = 10.0) -> None:
        """SIGTERM ``names``, join them for ``grace`` s, then SIGKILL and reap any survivor."""
        names = self.running(names)
        for name in names:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.processes[name].pid, signal.SIGTERM)
        left = self.wait(names, grace)
        for name in left:
            with contextlib.suppress(ProcessLookupError):
                self.processes[name].kill()
        self.wait(left, 5.0)

    def shutdown(self, grace: float = 10.0) -> None:
        """Stop every child still running (in reverse start order) and reap all of them."""
        self.terminate(reversed(list(self.processes)), grace)
        for process in self.processes.values():
            process.join(1.0)


def run_file(run: str, suffix: str) -> Path:
    """A file of run ``run`` in the user's private directory (``beaconswarm-<uid>`` under
    ``$XDG_RUNTIME_DIR`` or the temporary directory), removed when the run ends."""
    base = os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()
    return Path(base) / f"beaconswarm-{os.getuid()}" / f"{run}{suffix}"


def credentials_path(run: str) -> Path:
    """Where ``swarm run`` writes the observer's Zenoh client config for run ``run`` (user-only)."""
    return run_file(run, ".json5")
