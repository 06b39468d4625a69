"""The world's side of scripted faults (``[[faults]]``, :mod:`agents.scenario.faults`).

Who applies what, so that the same scenario, faults and seed give the same recording:

- the world (here and :class:`agents.world.clock.Clock`), at the start of the fault's tick,
  before anything of that tick is published: ``displace`` and ``kidnap`` move the truth;
  ``kill`` and ``restart`` take the agent out of the run (``control/killed``) and, for a
  restart, bring a fresh process in at :func:`~agents.scenario.faults.rejoin_tick` (a ``Join``);
  during their windows ``blind`` empties readings, ``slip`` biases odometry, ``jam`` and
  ``corrupt`` mark links of the link table;
- the agent's own core (:class:`bus.lockstep.AgentCore`): ``raise`` and ``slow``;
- the launcher: the SIGKILL of a killed agent's process (on ``control/killed``), and ``hang``
  (SIGSTOP/SIGCONT, by the wall clock).

Every fault is recorded once, at its tick, on ``control/fault`` (``detail = "<kind>: <what was
done>"``), by the world.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario.faults import fault_tick, fault_window, rejoin_tick


class WorldFaults:
    """The faults of scenario ``s`` by tick: what falls due, and what holds, at each tick."""

    def __init__(self, s: scn.Scenario) -> None:
        self.s = s
        self._due: dict[int, list[Any]] = defaultdict(list)
        self._rejoin: dict[int, list[str]] = defaultdict(list)
        # Windows, not one entry per tick: a fault may hold for millions of ticks.
        self._windows: dict[type, list[tuple[range, Any]]] = defaultdict(list)
        for f in s.faults:
            self._due[fault_tick(s, f)].append(f)
            if isinstance(f, scn.RestartFault):
                self._rejoin[rejoin_tick(s, f)].append(f.agent)
            elif isinstance(f, (scn.BlindFault, scn.SlipFault, scn.JamFault, scn.CorruptFault)):
                self._windows[type(f)].append((fault_window(s, f), f))

    def _holding(self, kind: type, tick: int) -> list[Any]:
        """The faults of ``kind`` whose window holds ``tick``, in scenario order."""
        return [f for window, f in self._windows.get(kind, ()) if tick in window]

    def due(self, tick: int) -> list[Any]:
        """The faults that take effect at ``tick``, in scenario order."""
        return self._due.get(tick, [])

    def rejoins(self, tick: int) -> list[str]:
        """The restarted agents whose fresh process joins at ``tick``."""
        return self._rejoin.get(tick, [])

    def sense(self, tick: int, fields: dict[str, dict[str, Any]]) -> None:
        """Apply ``blind`` and ``slip`` to the readings ``fields`` (agent -> Sense fields) of ``tick``.

        Applied after every sensor model has drawn its noise, so that a fault changes no other
        reading (nor any later draw).
        """
        shifts: dict[str, np.ndarray] = {}
        for f in self._holding(scn.SlipFault, tick):
            shifts[f.agent] = shifts.get(f.agent, np.zeros(2)) + np.asarray(f.bias, dtype=float)
        for agent, shift in shifts.items():
            reading = fields.get(agent, {}).get("odometry")
            if reading is not None:
                fields[agent]["odometry"] = (float(reading[0] + shift[0]), float(reading[1] + shift[1]))
        blind: dict[str, set[str]] = defaultdict(set)
        for f in self._holding(scn.BlindFault, tick):
            blind[f.agent].add(f.sensor)
        for agent, blinded in blind.items():
            into = fields.get(agent)
            if into is None:
                continue
            if "all" in blinded:
                into.clear()
                continue
            readings = into.get("readings") or {}
            for sensor in blinded:
                into.pop(sensor, None)  # a built-in sensor's field ...
                readings.pop(sensor, None)  # ... or a plug-in's reading
            if "readings" in into and not into["readings"]:
                del into["readings"]

    def links(self, tick: int, table: Any, positions: np.ndarray) -> None:
        """Mark the links of ``table`` (:class:`bus.channel.LinkTable` of ``tick``; agents at
        ``positions`` (N, 2)) that a ``jam`` or ``corrupt`` fault holds on."""
        jams = [(f.center, f.radius) for f in self._holding(scn.JamFault, tick)]
        corrupts = [(f.sender, f.receiver) for f in self._holding(scn.CorruptFault, tick)]
        if not jams and not corrupts:
            return
        src, dst = table.src, table.dst
        if jams:
            inside = np.zeros(len(table.ids), dtype=bool)
            for (cx, cy), radius in jams:
                inside |= np.hypot(positions[:, 0] - cx, positions[:, 1] - cy) <= radius
            table.mark(jammed=inside[src] | inside[dst])
        if corrupts:
            index = table.index
            hit = np.zeros(len(src), dtype=bool)
            for sender, receiver in corrupts:
                match = np.ones(len(src), dtype=bool)
                if sender is not None:
                    match &= src == index.get(sender, -1)
                if receiver is not None:
                    match &= dst == index.get(receiver, -1)
                hit |= match
            table.mark(corrupt=hit)


def describe(f: Any) -> str:
    """The kind and parameters of fault ``f``, as its record begins (``"kill: b2"``)."""
    kind = type(f).__struct_config__.tag
    fields = {k: getattr(f, k) for k in f.__struct_fields__ if k not in ("at", "agent") and getattr(f, k) is not None}
    who = getattr(f, "agent", None)
    text = ", ".join(f"{k}={list(v) if isinstance(v, tuple) else v}" for k, v in fields.items())
    return f"{kind}: " + " ".join(part for part in (who, text) if part)
