"""The launcher's side of scripted faults: what only a process's parent can do.

``kill`` and ``restart`` are decided by the world (``control/killed``; :mod:`agents.world.faults`);
the launcher SIGKILLs the process then, and starts the fresh one on the world's ``Join``
(:func:`launcher.runner.execute`). ``hang`` is by the wall clock: :class:`HangSchedule` stops the
agent's process (SIGSTOP) when the fault's tick is announced and resumes it (SIGCONT) ``wall``
seconds later; the lockstep waits, so nothing recorded changes.
"""

from __future__ import annotations

import time
from typing import Any

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario.faults import fault_tick


def expected_crashes(s: scn.Scenario) -> set[str]:
    """Agents whose crash is scripted (a ``raise`` fault): their end is by design, not a failure."""
    return {f.agent for f in s.faults if isinstance(f, scn.RaiseFault)}


def parented(s: scn.Scenario) -> set[str]:
    """Agents whose process a fault acts on (``kill``, ``restart``, ``hang``): the launcher signals
    them, so they are its own children (in a run across ``swarm host`` workers they run on its host)."""
    return {f.agent for f in s.faults if isinstance(f, (scn.KillFault, scn.RestartFault, scn.HangFault))}


class HangSchedule:
    """The ``hang`` faults of ``s``: started at their tick, resumed by the wall clock."""

    def __init__(self, s: scn.Scenario) -> None:
        self.pending = sorted(((fault_tick(s, f), f.agent, f.wall) for f in s.faults if isinstance(f, scn.HangFault)),
                              reverse=True)
        self.stopped: list[tuple[float, str]] = []  # (wall time to resume, agent)

    def start(self, tick: int, supervisor: Any) -> None:
        """Stop the processes whose ``hang`` falls due by ``tick`` (announced)."""
        while self.pending and self.pending[-1][0] <= tick:
            _, agent, wall = self.pending.pop()
            if supervisor.pause(agent, True):
                self.stopped.append((time.monotonic() + wall, agent))

    def resume_due(self, supervisor: Any) -> None:
        """Resume the processes whose ``wall`` seconds are over."""
        now = time.monotonic()
        for entry in [e for e in self.stopped if e[0] <= now]:
            supervisor.pause(entry[1], False)
            self.stopped.remove(entry)

    def resume_all(self, supervisor: Any) -> None:
        """Resume every process still stopped (the run is ending: a stopped process cannot)."""
        for _, agent in self.stopped:
            supervisor.pause(agent, False)
        self.stopped.clear()
