"""A typed, read-only view of one recording, for tests to assert on: :class:`RunView`.

:meth:`RunView.open` reads the messages once (:func:`recordings.reader.feed`, decoding only the
kinds it keeps) and keeps what a test asks about: poses as numpy arrays per agent, the radio's
decisions, the control plane, the behaviours' events. Figures that already have a home are not computed again: :attr:`RunView.summary`
and :attr:`RunView.metrics` are :func:`recordings.inspect.summarize`'s, :attr:`RunView.digest` is
:func:`recordings.digest.digest`'s, :attr:`RunView.scenario` the attached ``scenario.toml`` loaded
by :func:`agents.scenario.loads` (each read on first use, from the file, and kept).

Times are simulated seconds (``sim_ns / 1e9``). A path that is not a finished recording raises
the reader's own error (:class:`recordings.errors.RecordingError` and its kin).
"""

from __future__ import annotations

import functools
import math
from collections import defaultdict
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario.canonical import SCENARIO_ATTACHMENT
from beaconswarm.bus import keys, messages
from beaconswarm.recordings import digest as digest_module
from beaconswarm.recordings import inspect, reader

NS_PER_S = 1e9
#: The outcome of a delivered transmission in a :class:`Decision` (a drop's is its reason).
DELIVERED = "delivered"
#: The ``control/<verb>`` of a fault injected into the run (``detail``: ``"<kind>: <what was done>"``).
FAULT = "fault"
#: The ``control/<verb>`` that tell an agent's process stopped short: a planned kill, a crash the
#: world saw (liveliness lost), a stall (no ``done``/``hello`` in time), an exit the launcher saw.
CRASH_VERBS = inspect.ENDED_VERBS


class Decision(NamedTuple):
    """One channel decision: receiver ``dst`` decided at ``tick`` on ``src``'s transmission ``seq``.

    ``outcome`` is :data:`DELIVERED` or the drop reason (:mod:`bus.channel`: ``out_of_range``,
    ``partition``, ``jam``, ``loss``, ``burst``); a delivered one has ``copies`` and the ``due`` tick.
    """

    tick: int
    src: str
    dst: str
    seq: int
    outcome: str
    copies: int = 0
    due: int | None = None


class ControlRecord(NamedTuple):
    """One ``control/<verb>`` message: when, the verb, the process it is about, what happened."""

    sim_s: float
    verb: str
    process: str
    detail: str


class FaultRecord(NamedTuple):
    """One injected fault (``control/fault``): its ``kind`` (the detail's prefix before ``":"``),
    the ``agent`` it hit (or ``"world"``) and the rest of the detail."""

    sim_s: float
    kind: str
    agent: str
    detail: str


class EventRecord(NamedTuple):
    """One ``event/<agent>``: what a behaviour did (``kind``, its own vocabulary) and ``data``."""

    sim_s: float
    tick: int
    agent: str
    kind: str
    data: dict[str, Any]


class HasPath(Protocol):
    """What :meth:`RunView.from_result` needs of a run's result (``launcher.runner.RunResult``)."""

    path: str


def _poses(rows: list[tuple[int, Any]], width: int) -> tuple[np.ndarray, np.ndarray]:
    """``(sim_ns (T,) int64, poses (T, width) float)`` of ``(sim_ns, pose, ...)`` rows."""
    ns = np.array([row[0] for row in rows], dtype=np.int64)
    poses = np.array([row[1] for row in rows], dtype=float).reshape(len(rows), width)
    return ns, poses


def _timed(ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.column_stack([ns / NS_PER_S, values])


class _Pass:
    """What :meth:`RunView.open` keeps of each message, in file order."""

    KINDS = (keys.TRUTH, keys.TRUTHS, keys.STATE, keys.CHANNEL, keys.DONE, keys.CLOCK, keys.CONTROL, keys.EVENT,
             keys.HELLO, keys.JOIN)

    def __init__(self) -> None:
        self.agents: dict[str, str] = {}
        self.truth: dict[str, list] = defaultdict(list)
        self.states: dict[str, list] = defaultdict(list)
        self.decisions: list[Decision] = []
        self.controls: list[ControlRecord] = []
        self.events: list[EventRecord] = []
        self.done: dict[int, set[str]] = defaultdict(set)
        self.final_tick = -1

    def add(self, m: Any) -> None:
        if isinstance(m, messages.Truth):
            self.truth[m.id].append((m.sim_ns, m.pose))
        elif isinstance(m, messages.Truths):
            for agent, pose in m.poses.items():
                self.truth[agent].append((m.sim_ns, pose))
        elif isinstance(m, messages.State):
            self.states[m.id].append((m.sim_ns, m.pose, m.covariance))
        elif isinstance(m, messages.ChannelReport):
            self.decisions += [Decision(m.tick, src, m.receiver, seq, DELIVERED, copies, due)
                               for src, seq, copies, due in m.delivered]
            self.decisions += [Decision(m.tick, src, m.receiver, seq, reason) for src, seq, reason in m.dropped]
        elif isinstance(m, messages.Done):
            self.done[m.tick].add(m.agent)
            if m.state is not None:
                self.add(m.state)
        elif isinstance(m, messages.Tick):
            self.final_tick = max(self.final_tick, m.tick)
        elif isinstance(m, messages.Control):
            self.controls.append(ControlRecord(m.sim_ns / NS_PER_S, m.verb, m.process, m.detail))
        elif isinstance(m, messages.Event):
            self.events.append(EventRecord(m.sim_ns / NS_PER_S, m.tick, m.agent, m.kind, m.data))
        elif isinstance(m, messages.Join) or (isinstance(m, messages.Hello) and m.kind in ("beacon", "robot")):
            self.agents[m.id] = m.kind  # a Hello also comes from the world, launcher and recorder


class RunView:
    """One recording, read once; see the module docstring. Build it with :meth:`open`."""

    def __init__(self, path: Path, agents: dict[str, str], truth: dict[str, list], states: dict[str, list],
                 decisions: list[Decision], controls: list[ControlRecord],
                 events: list[EventRecord], alive: set[str], final_tick: int) -> None:
        self.path = Path(path)
        #: Every agent that said ``hello`` or joined: id -> ``"beacon"`` / ``"robot"``, by id.
        self.agents: dict[str, str] = dict(sorted(agents.items()))
        #: The last tick the world announced (its final one, when the run got that far; -1: none).
        self.final_tick = final_tick
        #: The run's result when the view came from a run (:meth:`from_result`), else ``None``.
        self.result: Any = None
        self._truth = {a: _poses(rows, 3) for a, rows in truth.items()}
        self._states = {a: _poses(rows, len(rows[0][1])) for a, rows in states.items()}
        self._covariances = {a: np.array([row[2] for row in rows], dtype=float) for a, rows in states.items()}
        self._decisions = decisions
        self._controls = controls
        self._events = events
        self._alive = frozenset(alive)

    # -- building ---------------------------------------------------------------------------
    @classmethod
    def open(cls, path: Path | str) -> RunView:
        """The view of the recording at ``path``, in one pass over its messages."""
        acc = _Pass()
        # feed decodes only the kinds asked for: sense, links and radio bodies are most of a file
        reader.feed(Path(path), _Pass.KINDS, acc.add)
        # The recorder writes in arrival order; the view is in simulated-time order.
        for rows in (*acc.truth.values(), *acc.states.values()):
            rows.sort(key=lambda row: row[0])
        acc.decisions.sort(key=lambda d: (d.tick, d.dst, d.src, d.seq))
        acc.controls.sort(key=lambda c: c.sim_s)
        acc.events.sort(key=lambda e: (e.sim_s, e.agent))
        return cls(Path(path), acc.agents, acc.truth, acc.states, acc.decisions, acc.controls, acc.events,
                   acc.done.get(acc.final_tick, set()) & set(acc.agents), acc.final_tick)

    @classmethod
    def from_result(cls, result: HasPath) -> RunView:
        """The view of a finished run's recording (a ``launcher.runner.RunResult``), with
        :attr:`result` set to it."""
        view = cls.open(result.path)
        view.result = result
        return view

    # -- who -------------------------------------------------------------------------------
    @property
    def beacons(self) -> list[str]:
        """The beacon ids, sorted (those present at the start and those that joined)."""
        return [a for a, kind in self.agents.items() if kind == "beacon"]

    @property
    def robots(self) -> list[str]:
        """The robot ids, sorted."""
        return [a for a, kind in self.agents.items() if kind == "robot"]

    @functools.cached_property
    def scenario(self) -> scn.Scenario | None:
        """The scenario the run ran (its ``scenario.toml`` attachment); ``None`` if none is attached.

        Raises :class:`agents.scenario.ScenarioError` if the attachment does not load.
        """
        text = reader.attachments(self.path).get(SCENARIO_ATTACHMENT)
        return None if text is None else scn.loads(text, source=f"{self.path}:{SCENARIO_ATTACHMENT}")

    # -- poses -----------------------------------------------------------------------------
    def truth(self, agent: str) -> np.ndarray:
        """``(T, 4)``: sim_s, x, y, theta of ``agent``'s true pose, in time order (a static body's
        truth is published once: T = 1). ``KeyError`` for an agent with no truth recorded."""
        return _timed(*self._truth[agent])

    def states(self, agent: str) -> np.ndarray:
        """``agent``'s estimate of itself, in time order: ``(T, 4)`` sim_s, x, y, theta for a robot,
        ``(T, 3)`` sim_s, x, y for a beacon (its position belief). ``KeyError`` if it published none."""
        return _timed(*self._states[agent])

    def covariances(self, agent: str) -> np.ndarray:
        """The covariance of each of :meth:`states`' rows: ``(T, 3, 3)`` for a robot, ``(T, 2, 2)``
        for a beacon."""
        return self._covariances[agent]

    def error(self, agent: str) -> np.ndarray:
        """``(T, 2)``: sim_s and the position error (m, Euclidean) of ``agent``'s estimate against
        its truth, at every sim time that has both (as :func:`recordings.inspect.summarize` pairs them)."""
        state_ns, estimate = self._states[agent]
        truth_ns, pose = self._truth.get(agent, (np.empty(0, np.int64), np.empty((0, 3))))
        common, i, j = np.intersect1d(state_ns, truth_ns, return_indices=True)
        gap = np.hypot(estimate[i, 0] - pose[j, 0], estimate[i, 1] - pose[j, 1])
        return np.column_stack([common / NS_PER_S, gap])

    # -- the radio -------------------------------------------------------------------------
    def decisions(self, src: str | None = None, dst: str | None = None) -> list[Decision]:
        """Every channel decision (of ``src``'s transmissions, at receiver ``dst``), by tick, receiver,
        sender, seq. Deliveries falling due after the run's end count as delivered here (the channel's
        decision; ``summary["radio"]`` counts them as dropped ``after_end``)."""
        return [d for d in self._decisions if (src is None or d.src == src) and (dst is None or d.dst == dst)]

    def delivered_ratio(self, src: str | None = None, dst: str | None = None) -> float:
        """Delivered / decided over :meth:`decisions` (``src``, ``dst``); ``nan`` when none match."""
        chosen = self.decisions(src, dst)
        if not chosen:
            return math.nan
        return sum(d.outcome == DELIVERED for d in chosen) / len(chosen)

    def dropped(self, reason: str | None = None) -> list[Decision]:
        """The decisions that dropped a transmission (for ``reason`` only, if given)."""
        return [d for d in self._decisions if d.outcome != DELIVERED and (reason is None or d.outcome == reason)]

    # -- the control plane -----------------------------------------------------------------
    def controls(self, verb: str | None = None) -> list[ControlRecord]:
        """Every ``control/<verb>`` message (of ``verb`` only, if given), in sim-time order."""
        return [c for c in self._controls if verb is None or c.verb == verb]

    def faults(self) -> list[FaultRecord]:
        """The injected faults (``control/fault``), in sim-time order. A detail without ``":"`` is
        all kind and no detail."""
        out = []
        for c in self.controls(FAULT):
            kind, _, rest = c.detail.partition(":")
            out.append(FaultRecord(c.sim_s, kind.strip(), c.process, rest.strip()))
        return out

    def crashes(self) -> list[ControlRecord]:
        """The control records of processes that stopped short (:data:`CRASH_VERBS`), in sim-time
        order. The launcher's ``exited`` carries sim time 0 (it does not follow the clock)."""
        return [c for c in self._controls if c.verb in CRASH_VERBS]

    def alive_at_end(self) -> set[str]:
        """The agents whose process answered the last announced tick (a ``done`` for
        :attr:`final_tick`): not one that was killed, crashed, stalled or left before it."""
        return set(self._alive)

    def events(self, agent: str | None = None, kind: str | None = None) -> list[EventRecord]:
        """The behaviours' ``event/<agent>`` records (of ``agent``, of ``kind``), in sim-time order."""
        return [e for e in self._events if (agent is None or e.agent == agent) and (kind is None or e.kind == kind)]

    # -- figures with a home elsewhere -----------------------------------------------------
    @functools.cached_property
    def summary(self) -> dict[str, Any]:
        """:func:`recordings.inspect.summarize` of the recording (read from the file on first use)."""
        return inspect.summarize(self.path)

    @property
    def metrics(self) -> dict[str, dict[str, Any]]:
        """Per robot: ``samples``, ``rmse``, ``max_error`` (m), ``updates`` (fixes fused),
        ``beacons_known`` — the summary's ``localization.robots``."""
        return self.summary["localization"]["robots"]

    @functools.cached_property
    def digest(self) -> str:
        """:func:`recordings.digest.digest` of the recording: equal for equal scenario and seed."""
        return digest_module.digest(self.path)

    def __repr__(self) -> str:
        return f"RunView({str(self.path)!r}, {len(self.beacons)} beacons, {len(self.robots)} robots, final tick {self.final_tick})"

