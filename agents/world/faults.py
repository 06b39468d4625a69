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

from agents import scenario as scn
from agents.scenario.faults import fault_tick, fault_window, rejoin_tick


class WorldFaults:
    """The faults of scenario ``s`` by tick: what falls due, and what holds, at each tick."""

    def __init__(self, s: scn.Scenario) -> None:
        self.s = s
        self._due: dict[int, list[Any]] = defaultdict(list)
        self._rejoin: dict[int, list[str]] = defaultdict(list)
        self._blind: dict[int, dict[str, set[str]]] = defaultdict(lambda: defaultdict(set))
        self._slip: dict[int, dict[str, np.ndarray]] = defaultdict(dict)
        self._jam: dict[int, list[tuple[tuple[float, float], float]]] = defaultdict(list)
        self._corrupt: dict[int, list[tuple[str | None, str | None]]] = defaultdict(list)
        for f in s.faults:
            self._due[fault_tick(s, f)].append(f)
            if isinstance(f, scn.RestartFault):
                self._rejoin[rejoin_tick(s, f)].append(f.agent)
            elif isinstance(f, scn.BlindFault):
                for tick in fault_window(s, f):
                    self._blind[tick][f.agent].add(f.sensor)
            elif isinstance(f, scn.SlipFault):
                for tick in fault_window(s, f):
                    self._slip[tick][f.agent] = self._slip[tick].get(f.agent, np.zeros(2)) + np.asarray(f.bias, dtype=float)
            elif isinstance(f, scn.JamFault):
                for tick in fault_window(s, f):
                    self._jam[tick].append((f.center, f.radius))
            elif isinstance(f, scn.CorruptFault):
                for tick in fault_window(s, f):
                    self._corrupt[tick].append((f.sender, f.receiver))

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
        for agent, shift in self._slip.get(tick, {}).items():
            reading = fields.get(agent, {}).get("odometry")
            if reading is not None:
                fields[agent]["odometry"] = (float(reading[0] + shift[0]), float(reading[1] + shift[1]))
        for agent, blinded in self._blind.get(tick, {}).items():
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
        jams, corrupts = self._jam.get(tick), self._corrupt.get(tick)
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
