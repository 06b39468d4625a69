"""The ``coverage`` section of ``swarm inspect``: robots that cover and explore, from their recording alone.

The scenario (the ``scenario.toml`` attachment, ``[coverage]`` table) gives the shared objects
(:func:`agents.scenario.coverage.setup`: mission space, grid, Voronoi cells, parameters, density);
the rest is in the messages:

- ``truth/<agent>``: where every agent really is (every tick for a robot, once for a beacon);
- ``event/<robot>`` (:class:`bus.messages.Event`): ``visit`` ``{"cell", "t"}`` (the robot began
  visiting Voronoi cell ``cell``), ``map`` ``{"digest", "known", "visited"}`` (its map changed;
  the digest of the whole map now), ``stalled``, ``step_failed``, and ``static_claim``
  ``{"sites", "region", "threshold", "achieved"}`` (mixed coverage: the planner claims that
  static sensors at ``sites`` cover every grid cell of ``region`` with probability >= threshold);
- ``radio/<agent>``: every transmission (its raw JSON body; the coverage bodies of
  :mod:`agents.coverage.messages` by their ``type`` tag: ``map_delta`` with its ``full`` size,
  ``coverage_position`` with the ``acks`` it carries) and ``channel/<receiver>``: every delivery ``[src, seq, copies, deliver_tick]``;
- ``join/<beacon>``: the static sensors the planner placed (their spec position and true pose).

From these the section gives

- exploration: Voronoi ``cells``, ``reachable`` cells, the ``visited`` fraction of the reachable
  cells (union over the robots and per robot) and ``all_visited_at`` (s): the first visit that
  completed the union;
- the coverage objective F(s) (Eq. 33, :func:`agents.coverage.objective.coverage_objective`)
  at the robots' TRUE positions with R(x, t): ``F_final`` and ``F_timeline`` (``[t_s, F]`` at
  about :data:`TIMELINE_POINTS` evenly spaced ticks); ``travel`` (m) per robot;
- map exchange: ``map_messages`` / ``map_bytes`` (raw body JSON) / ``full_map_bytes`` (the sum of
  their ``full``), ``delta_ratio``, ``acks``, and ``maps_agree``: for the pairs of robots that
  both received a ``map_delta`` from the other in the last :data:`LATE_FRACTION` of the run's
  ticks, whether their last ``map`` digests are equal;
- ``energy_j`` per agent (thesis Appendix A, :mod:`agents.coverage.communication`): a
  transmission of ``bits = 8 len(body)`` costs its sender ``bits (gamma + beta d^n)`` with d the
  distance (true positions at the send tick) to the farthest agent that received it (a unicast:
  its addressee; 0 if nobody did), and each delivered copy costs its receiver ``bits eta``;
- ``static``: the last claim, checked with :func:`agents.coverage.sensing.joint_range_coverage`
  on the TRUE positions of the beacons that joined at the claimed sites (the sites themselves if
  none did);
- ``verified.through_obstacles``: consecutive truth pairs of a robot whose straight segment
  leaves Omega (crosses an obstacle or the mission boundary): must be 0.

Only the scenario's coverage robots (``setup.robots``; a robot's map id is its index there)
count for visits, travel, F and the obstacle check. :class:`Accumulator` is fed message by
message (``recordings.inspect.summarize`` does so in its single pass); :func:`section` reads a
recording on its own. A scenario that cannot be loaded offline (a plug-in missing, a density
file gone) gives ``{"error": "..."}`` instead of the section.
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
import tomllib
from array import array
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from beaconswarm.agents.scenario.canonical import SCENARIO_ATTACHMENT
from beaconswarm.bus import keys, messages
from beaconswarm.recordings import reader

#: The attachment that holds the run's scenario.
SCENARIO = SCENARIO_ATTACHMENT
#: The kinds whose messages the section reads.
KINDS = (keys.TRUTH, keys.TRUTHS, keys.EVENT, keys.RADIO, keys.CHANNEL, keys.JOIN)
#: How many points ``F_timeline`` has (at most).
TIMELINE_POINTS = 50
#: ``maps_agree`` looks at the deliveries of this last fraction of the run's ticks.
LATE_FRACTION = 0.1
#: A static beacon belongs to a claimed site when its spec position is this close (m).
SITE_TOLERANCE = 1e-6
#: A truth sample this close to an edge of Omega counts as inside (a robot stopped on an edge).
EDGE_TOLERANCE = 1e-9
#: Segments are sampled at this fraction of the grid spacing for the obstacle check.
SAMPLE_STEP = 0.25
#: Cap on the samples of the obstacle check (the step grows beyond it).
MAX_SAMPLES = 5_000_000

_TAG_NONE, _TAG_DELTA = 0, 1


class _Tagged(msgspec.Struct):
    """The tag of a radio body and a ``map_delta``'s ``full`` (everything else is skipped)."""

    type: str = ""
    full: Any = None
    acks: Any = None


_TAG = msgspec.json.Decoder(_Tagged)


def _num(x: Any) -> float | None:
    """A JSON-ready float: ``None`` for inf / NaN / None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def load_scenario(data: bytes, source: str = SCENARIO):
    """``(scenario, error)`` of ``data`` (TOML): ``(None, None)`` without a ``[coverage]`` table (or
    for no TOML at all), ``(None, "why")`` for a ``[coverage]`` scenario that does not load here
    (:func:`agents.scenario.loads` refuses it: a plug-in or behaviour missing offline, ...)."""
    from beaconswarm.agents import scenario as scn

    try:
        raw = tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None, None
    if not isinstance(raw.get("coverage"), dict):
        return None, None
    try:
        return scn.loads(data, source=source), None
    except Exception as exc:  # ScenarioError, or whatever a half-importable plug-in raises
        return None, f"cannot load the scenario: {exc}"


def _with_density_file(data: bytes, attachments: dict[str, bytes]) -> bytes:
    """The scenario TOML with its grid density file pointing at the recording's own copy
    (``density.npy``, written once per content to the temp folder), so the section needs no
    file outside the recording."""
    from beaconswarm.agents.scenario.canonical import DENSITY_ATTACHMENT

    density = attachments.get(DENSITY_ATTACHMENT)
    if density is None:
        return data
    try:
        spec = tomllib.loads(data.decode("utf-8"))["coverage"]["density"]
        old = spec["file"]
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError):
        return data
    copy = Path(tempfile.gettempdir()) / f"beaconswarm-density-{hashlib.sha256(density).hexdigest()}.npy"
    if not copy.is_file():
        copy.write_bytes(density)
    return data.replace(json.dumps(old).encode(), json.dumps(str(copy)).encode())


class _Truths:
    """One agent's true positions in arrival order (sorted on demand)."""

    __slots__ = ("tick", "ns", "x", "y", "_sorted")

    def __init__(self) -> None:
        self.tick, self.ns, self.x, self.y = array("q"), array("q"), array("d"), array("d")
        self._sorted: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def add(self, tick: int, ns: int, x: float, y: float) -> None:
        self.tick.append(tick)
        self.ns.append(ns)
        self.x.append(x)
        self.y.append(y)
        self._sorted = None

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(ticks, ns, xy)`` sorted by tick, one sample per tick (the last one recorded)."""
        if self._sorted is None:
            t = np.frombuffer(self.tick, dtype=np.int64) if len(self.tick) else np.zeros(0, np.int64)
            ns = np.frombuffer(self.ns, dtype=np.int64) if len(self.ns) else np.zeros(0, np.int64)
            xy = np.column_stack([np.asarray(self.x, dtype=float), np.asarray(self.y, dtype=float)]).reshape(-1, 2)
            order = np.argsort(t, kind="stable")
            t, ns, xy = t[order], ns[order], xy[order]
            keep = np.ones(len(t), dtype=bool)
            keep[:-1] = t[1:] != t[:-1]  # a tick recorded twice: its last sample
            self._sorted = (t[keep], ns[keep], xy[keep])
        return self._sorted


class Accumulator:
    """The coverage section, built message by message: :meth:`add` every decoded message, then :meth:`result`.

    Messages of other kinds are ignored, so a caller may hand it everything it decodes.
    """

    def __init__(self, scenario: Any = None, error: str | None = None) -> None:
        self.scenario = scenario
        self.error = error
        self.setup = None
        if scenario is not None and error is None:
            from beaconswarm.agents.scenario.coverage import setup

            try:
                self.setup = setup(scenario)
            except Exception as exc:  # a density file gone, a grid the library refuses, ...
                self.error = f"cannot build the coverage setup: {exc}"
        self.ids: dict[str, int] = {}  # agent id -> index in the columns below
        self.truths: dict[str, _Truths] = {}
        self.joins: list[messages.Join] = []
        # radio transmissions: sender, seq, tick, addressee (-1: broadcast), body bytes, tag
        self.tx_src, self.tx_seq, self.tx_tick = array("q"), array("q"), array("q")
        self.tx_dst, self.tx_bytes, self.tx_tag = array("q"), array("q"), array("b")
        self.full_map_bytes = 0
        self.acks = 0
        # deliveries: receiver, sender, seq, copies, deliver tick
        self.rx_recv, self.rx_src, self.rx_seq = array("q"), array("q"), array("q")
        self.rx_copies, self.rx_tick = array("q"), array("q")
        self.visits: list[tuple[int, int, int, str, int]] = []  # (tick, sim_ns, n, robot, cell)
        self.maps: dict[str, tuple[tuple[int, int], Any]] = {}  # robot -> ((sim_ns, n), digest)
        self.stalled: dict[str, int] = {}
        self.step_failed: dict[str, int] = {}
        self.claim: tuple[tuple[int, int], dict[str, Any]] | None = None
        self.claims = 0
        self.first_tick: int | None = None
        self.last_tick: int | None = None
        self._n = 0

    @classmethod
    def from_attachments(cls, attachments: dict[str, bytes], source: str = SCENARIO) -> Accumulator | None:
        """An accumulator for the recording with these attachments; ``None`` without a ``[coverage]``
        (or without a scenario). A scenario that does not load gives one whose result is ``{"error"}``."""
        data = attachments.get(SCENARIO)
        if data is None:
            return None
        scenario, error = load_scenario(_with_density_file(data, attachments), source)
        if scenario is None and error is None:
            return None
        return cls(scenario, error)

    # ----------------------------------------------------------------- feeding

    def _id(self, agent: str) -> int:
        i = self.ids.get(agent)
        if i is None:
            i = self.ids[agent] = len(self.ids)
        return i

    def _tick(self, tick: int) -> None:
        if self.first_tick is None or tick < self.first_tick:
            self.first_tick = tick
        if self.last_tick is None or tick > self.last_tick:
            self.last_tick = tick

    def add(self, message: Any) -> None:
        """Take one decoded message (:mod:`bus.messages`; ``Radio.body`` raw)."""
        if self.setup is None:
            return
        if isinstance(message, messages.Truths):
            for truth in message.each():
                self.add(truth)
        elif isinstance(message, messages.Truth):
            self._tick(message.tick)
            truths = self.truths.get(message.id)
            if truths is None:
                truths = self.truths[message.id] = _Truths()
            truths.add(message.tick, message.sim_ns, float(message.pose[0]), float(message.pose[1]))
        elif isinstance(message, messages.Event):
            self._tick(message.tick)
            self._event(message)
        elif isinstance(message, messages.Radio):
            self._tick(message.tick)
            body = bytes(message.body)
            tag = _TAG_NONE
            try:
                tagged = _TAG.decode(body)
            except (msgspec.DecodeError, msgspec.ValidationError, TypeError):
                tagged = None
            if tagged is not None and tagged.type == "map_delta":
                tag = _TAG_DELTA
                if isinstance(tagged.full, int) and not isinstance(tagged.full, bool):
                    self.full_map_bytes += tagged.full
            elif tagged is not None and tagged.type == "coverage_position" and isinstance(tagged.acks, list):
                self.acks += len(tagged.acks)  # acks ride on the position broadcast
            self.tx_src.append(self._id(message.src))
            self.tx_seq.append(message.seq)
            self.tx_tick.append(message.tick)
            self.tx_dst.append(-1 if message.dst == "*" else self._id(message.dst))
            self.tx_bytes.append(len(body))
            self.tx_tag.append(tag)
        elif isinstance(message, messages.ChannelReport):
            self._tick(message.tick)
            receiver = self._id(message.receiver)
            for src, seq, copies, deliver_tick in message.delivered:
                self.rx_recv.append(receiver)
                self.rx_src.append(self._id(src))
                self.rx_seq.append(seq)
                self.rx_copies.append(copies)
                self.rx_tick.append(deliver_tick)
        elif isinstance(message, messages.Join):
            if message.kind == "beacon":
                self.joins.append(message)

    def _event(self, event: messages.Event) -> None:
        self._n += 1
        kind, data = event.kind, event.data
        order = (event.sim_ns, self._n)
        if kind == "visit":
            cell = data.get("cell")
            if isinstance(cell, int) and not isinstance(cell, bool):
                self.visits.append((event.tick, event.sim_ns, self._n, event.agent, cell))
        elif kind == "map":
            known = self.maps.get(event.agent)
            if known is None or order >= known[0]:
                self.maps[event.agent] = (order, data.get("digest"))
        elif kind == "stalled":
            self.stalled[event.agent] = self.stalled.get(event.agent, 0) + 1
        elif kind == "step_failed":
            self.step_failed[event.agent] = self.step_failed.get(event.agent, 0) + 1
        elif kind == "static_claim":
            self.claims += 1
            if self.claim is None or order >= self.claim[0]:
                self.claim = (order, data)

    # ----------------------------------------------------------------- the section

    def result(self) -> dict[str, Any]:
        """The section (JSON-ready: no inf / NaN, ``None`` instead), or ``{"error": "..."}``."""
        if self.setup is None:
            return {"error": self.error or "no coverage setup"}
        st = self.setup
        robots = list(st.robots)
        reachable = np.asarray(st.reachable, dtype=bool)
        n_reachable = int(np.count_nonzero(reachable))
        visited, per_robot, all_at = self._visits(robots, reachable, n_reachable)
        timeline, f_final = self._objective(robots)
        travel, through, segments = self._paths(robots)
        tags = np.frombuffer(self.tx_tag, dtype=np.int8) if len(self.tx_tag) else np.zeros(0, np.int8)
        nbytes = np.frombuffer(self.tx_bytes, dtype=np.int64) if len(self.tx_bytes) else np.zeros(0, np.int64)
        map_bytes = int(nbytes[tags == _TAG_DELTA].sum())
        return {
            "robots": robots,
            "cells": int(len(st.tessellation.areas)),
            "reachable": n_reachable,
            "visited": {"fraction": visited, "per_robot": per_robot},
            "all_visited_at": all_at,
            "F_final": f_final,
            "F_timeline": timeline,
            "travel": travel,
            "map_messages": int(np.count_nonzero(tags == _TAG_DELTA)),
            "map_bytes": map_bytes,
            "full_map_bytes": int(self.full_map_bytes),
            "delta_ratio": map_bytes / self.full_map_bytes if self.full_map_bytes > 0 else None,
            "acks": int(self.acks),
            "maps_agree": self._maps_agree(robots),
            "stalled": {r: self.stalled.get(r, 0) for r in robots} | dict(sorted(
                (a, n) for a, n in self.stalled.items() if a not in robots)),
            "step_failed": {r: self.step_failed.get(r, 0) for r in robots} | dict(sorted(
                (a, n) for a, n in self.step_failed.items() if a not in robots)),
            "energy_j": self._energy(),
            "static": self._static(),
            "verified": {"segments": segments, "through_obstacles": through},
        }

    def _visits(self, robots: list[str], reachable: np.ndarray, n_reachable: int):
        """(union fraction, per-robot fractions, s of the visit that completed the union)."""
        cells = len(reachable)
        own: dict[str, set[int]] = {r: set() for r in robots}
        union: set[int] = set()
        all_at: float | None = None
        for _tick, sim_ns, _n, robot, cell in sorted(self.visits):
            if robot not in own or not 0 <= cell < cells or not reachable[cell]:
                continue
            own[robot].add(cell)
            union.add(cell)
            if all_at is None and n_reachable and len(union) == n_reachable:
                all_at = sim_ns / 1e9
        share = (lambda s: len(s) / n_reachable) if n_reachable else (lambda s: None)
        return share(union), {r: share(own[r]) for r in robots}, all_at

    def _robot_truths(self, robots: list[str]):
        return {r: self.truths[r].arrays() for r in robots if r in self.truths and len(self.truths[r].tick)}

    def _objective(self, robots: list[str]):
        """(``[[t_s, F], ...]`` at about TIMELINE_POINTS ticks, F at the last one)."""
        from beaconswarm.agents.coverage.objective import coverage_objective

        st = self.setup
        truths = self._robot_truths(robots)
        if not truths:
            return [], None
        ticks = np.unique(np.concatenate([t for t, _ns, _xy in truths.values()]))
        ns_of: dict[int, int] = {}
        for t, ns, _xy in truths.values():
            for tick, n in zip(t.tolist(), ns.tolist()):
                ns_of.setdefault(tick, n)
        picks = np.unique(np.round(np.linspace(0, len(ticks) - 1, min(TIMELINE_POINTS, len(ticks)))).astype(np.int64))
        timeline: list[list[float]] = []
        for tick in ticks[picks].tolist():
            positions = []
            for t, _ns, xy in truths.values():
                i = int(np.searchsorted(t, tick, side="right")) - 1
                if i >= 0:
                    positions.append(xy[i])
            t_s = ns_of[tick] / 1e9
            f = coverage_objective(np.asarray(positions).reshape(-1, 2), st.values(t_s), st.grid, st.params.sensing)
            timeline.append([t_s, _num(f)])
        return timeline, timeline[-1][1]

    def _paths(self, robots: list[str]):
        """(travel per robot (m), segments leaving Omega, segments checked)."""
        st = self.setup
        truths = self._robot_truths(robots)
        travel = {r: 0.0 for r in robots}
        starts, ends = [], []
        for robot, (_t, _ns, xy) in truths.items():
            if len(xy) < 2:
                continue
            travel[robot] = float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))
            starts.append(xy[:-1])
            ends.append(xy[1:])
        if not starts:
            return travel, 0, 0
        a, b = np.concatenate(starts), np.concatenate(ends)
        lengths = np.linalg.norm(b - a, axis=1)
        step = st.grid.spacing * SAMPLE_STEP
        counts = np.ceil(lengths / step).astype(np.int64) + 1
        if counts.sum() > MAX_SAMPLES:
            counts = np.maximum(np.ceil(counts * (MAX_SAMPLES / counts.sum())).astype(np.int64), 2)
        counts = np.maximum(counts, 2)
        segment = np.repeat(np.arange(len(a)), counts)
        first = np.cumsum(counts) - counts
        k = np.arange(int(counts.sum())) - np.repeat(first, counts)
        frac = (k / np.repeat(counts - 1, counts))[:, None]
        points = a[segment] + frac * (b[segment] - a[segment])
        outside = ~st.space.contains(points)
        if np.any(outside):
            from beaconswarm.agents import polygon

            flagged = np.flatnonzero(outside)
            edges = [st.space.boundary, *st.space.obstacles]
            near = np.min([polygon.distance_to_boundary(e, points[flagged]) for e in edges], axis=0)
            outside[flagged[near <= EDGE_TOLERANCE]] = False
        bad = np.zeros(len(a), dtype=bool)
        bad[segment[outside]] = True
        return travel, int(np.count_nonzero(bad)), int(len(a))

    def _maps_agree(self, robots: list[str]) -> dict[str, Any]:
        """Pairs that both got a map_delta from the other late in the run: equal last map digests?"""
        names = {i: a for a, i in self.ids.items()}
        tx_key = self._tx_keys()
        heard: set[tuple[str, str]] = set()
        if len(self.rx_recv) and len(tx_key[0]) and self.last_tick is not None:
            span = self.last_tick - (self.first_tick or 0) + 1
            late_from = self.last_tick - LATE_FRACTION * span
            rows = self._rx_rows(tx_key)
            tags = np.frombuffer(self.tx_tag, dtype=np.int8)
            when = np.frombuffer(self.rx_tick, dtype=np.int64)
            ok = (rows >= 0) & (when > late_from)
            ok[ok] &= tags[rows[ok]] == _TAG_DELTA
            recv, src = np.frombuffer(self.rx_recv, dtype=np.int64)[ok], np.frombuffer(self.rx_src, dtype=np.int64)[ok]
            heard = {(names[r], names[s]) for r, s in set(zip(recv.tolist(), src.tolist()))}
        rank = {r: i for i, r in enumerate(robots)}
        key = lambda a: (rank.get(a, len(rank)), a)  # noqa: E731
        pairs = sorted({tuple(sorted((r, s), key=key)) for r, s in heard if r != s and (s, r) in heard},
                       key=lambda p: (key(p[0]), key(p[1])))
        out = []
        for a, b in pairs:
            da, db = self.maps.get(a, (None, None))[1], self.maps.get(b, (None, None))[1]
            out.append([a, b, da is not None and da == db])
        return {"pairs": out, "all": all(p[2] for p in out) if out else None}

    def _tx_keys(self) -> tuple[np.ndarray, np.ndarray]:
        """(sorted keys src << 32 | seq of the transmissions, their row indices)."""
        if not len(self.tx_src):
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        k = (np.frombuffer(self.tx_src, dtype=np.int64) << 32) | (np.frombuffer(self.tx_seq, dtype=np.int64) & 0xFFFFFFFF)
        order = np.argsort(k, kind="stable")
        return k[order], order

    def _rx_rows(self, tx_key: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """The transmission row of every delivery, -1 if it is not in the recording."""
        keys_sorted, order = tx_key
        k = (np.frombuffer(self.rx_src, dtype=np.int64) << 32) | (np.frombuffer(self.rx_seq, dtype=np.int64) & 0xFFFFFFFF)
        at = np.searchsorted(keys_sorted, k)
        at_c = np.minimum(at, len(keys_sorted) - 1)
        found = (at < len(keys_sorted)) & (keys_sorted[at_c] == k)
        return np.where(found, order[at_c], -1)

    def _fallback_positions(self) -> dict[str, tuple[float, float]]:
        """Where an agent without a truth is: its join pose, else its scenario position."""
        out: dict[str, tuple[float, float]] = {}
        for b in self.scenario.beacons:
            out[b.id] = (float(b.position[0]), float(b.position[1]))
        for r in self.scenario.robots:
            out[r.id] = (float(r.pose[0]), float(r.pose[1]))
        for j in self.joins:
            out[j.id] = (float(j.pose[0]), float(j.pose[1]))
        return out

    def _positions_at(self, agent_ids: np.ndarray, ticks: np.ndarray) -> np.ndarray:
        """True positions (N, 2) of agents (indices) at ticks: the last truth at or before the tick
        (the first one if none is before; the join / scenario position without any; NaN unknown)."""
        names = {i: a for a, i in self.ids.items()}
        fallback = self._fallback_positions()
        out = np.full((len(agent_ids), 2), np.nan)
        for agent in np.unique(agent_ids).tolist():
            mask = agent_ids == agent
            name = names[agent]
            truths = self.truths.get(name)
            if truths is not None and len(truths.tick):
                t, _ns, xy = truths.arrays()
                i = np.clip(np.searchsorted(t, ticks[mask], side="right") - 1, 0, len(t) - 1)
                out[mask] = xy[i]
            elif name in fallback:
                out[mask] = fallback[name]
        return out

    def _energy(self) -> dict[str, float]:
        """Joules per agent: its transmissions (to the farthest receiver) and its received copies."""
        from beaconswarm.agents.coverage.communication import receive_energy, transmit_energy

        params = self.setup.params.energy
        names = {i: a for a, i in self.ids.items()}
        n_tx = len(self.tx_src)
        if not n_tx:
            return {}
        src = np.frombuffer(self.tx_src, dtype=np.int64)
        tick = np.frombuffer(self.tx_tick, dtype=np.int64)
        dst = np.frombuffer(self.tx_dst, dtype=np.int64)
        bits = 8.0 * np.frombuffer(self.tx_bytes, dtype=np.int64)
        farthest = np.zeros(n_tx)
        energy = np.zeros(len(self.ids))
        if len(self.rx_recv):
            rows = self._rx_rows(self._tx_keys())
            recv = np.frombuffer(self.rx_recv, dtype=np.int64)
            copies = np.frombuffer(self.rx_copies, dtype=np.int64)
            ok = rows >= 0
            rows, recv, copies = rows[ok], recv[ok], copies[ok]
            np.add.at(energy, recv, bits[rows] * copies * receive_energy(params))
            # who counts for the sender's distance: anyone for a broadcast, the addressee for a unicast
            counted = (dst[rows] < 0) | (dst[rows] == recv)
            rows, recv = rows[counted], recv[counted]
            if len(rows):
                d = np.linalg.norm(self._positions_at(recv, tick[rows]) - self._positions_at(src[rows], tick[rows]), axis=1)
                np.fmax.at(farthest, rows, np.where(np.isfinite(d), d, 0.0))
        np.add.at(energy, src, bits * transmit_energy(farthest, params))
        involved = set(src.tolist()) | (set(np.frombuffer(self.rx_recv, dtype=np.int64).tolist()) if len(self.rx_recv) else set())
        return {names[i]: float(energy[i]) for i in sorted(involved, key=lambda i: names[i])}

    def _static(self) -> dict[str, Any] | None:
        """The last static claim, checked on the joined beacons' TRUE positions."""
        if self.claim is None:
            return None
        from beaconswarm.agents.coverage.sensing import joint_range_coverage

        st = self.setup
        data = self.claim[1]
        try:
            sites = np.asarray(data.get("sites", []), dtype=float).reshape(-1, 2)
            region = np.asarray(data.get("region", []), dtype=np.int64).reshape(-1)
            threshold = float(data["threshold"])
        except (KeyError, TypeError, ValueError) as exc:
            return {"error": f"malformed static_claim ({type(exc).__name__}: {exc})"}
        region = region[(region >= 0) & (region < len(st.grid.centres))]
        placed = []
        for j in self.joins:
            where = j.spec.get("position") if isinstance(j.spec, dict) else None
            try:
                where = np.asarray(where if where is not None else j.pose[:2], dtype=float).reshape(2)
            except (TypeError, ValueError):
                continue
            if len(sites) and np.min(np.linalg.norm(sites - where, axis=1)) <= SITE_TOLERANCE:
                placed.append((float(j.pose[0]), float(j.pose[1])))
        sensors = np.asarray(placed, dtype=float).reshape(-1, 2) if placed else sites
        claimed_min = None
        if len(region):
            c = joint_range_coverage(st.grid.centres[region], sensors, st.params.range_sensor)
            claimed_min = _num(np.min(c))
        return {
            "sites": int(len(sites)),
            "joined": len(placed),
            "claimed_cells": int(len(region)),
            "threshold": threshold,
            "achieved": _num(data.get("achieved")) if isinstance(data.get("achieved"), (int, float)) else None,
            "claimed_min": claimed_min,
            "met": None if claimed_min is None else bool(claimed_min >= threshold),
            "claims": self.claims,
        }


def section(path: Path) -> dict[str, Any] | None:
    """The coverage section of the recording at ``path`` (its own pass over the file); ``None``
    when its scenario has no ``[coverage]``."""
    return reader.section(path, Accumulator.from_attachments, KINDS)


def _f(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def format_lines(s: dict[str, Any]) -> list[str]:
    """The section as a few lines of ``swarm inspect``'s report."""
    if "error" in s:
        return [f"coverage       {s['error']}"]
    v, agree = s["visited"], s["maps_agree"]
    per = ", ".join(f"{r} {_f(f, '.1%')}" for r, f in v["per_robot"].items())
    travel = ", ".join(f"{r} {d:.3f}" for r, d in s["travel"].items()) or "-"
    stalled = sum(s["stalled"].values())
    failed = sum(s["step_failed"].values())
    energy = sum(s["energy_j"].values())
    agreed = sum(p[2] for p in agree["pairs"])
    lines = [
        f"coverage       {len(s['robots'])} robots, {s['cells']} cells ({s['reachable']} reachable): visited "
        f"{_f(v['fraction'], '.1%')} ({per or '-'}), all at {_f(s['all_visited_at'], '.3f')} s",
        f"  objective    F final {_f(s['F_final'], '.6g')} over {len(s['F_timeline'])} samples; travel {travel} m",
        f"  maps         {s['map_messages']} deltas, {s['map_bytes']} B of {s['full_map_bytes']} B full "
        f"(ratio {_f(s['delta_ratio'], '.3f')}), {s['acks']} acks; agree {agreed}/{len(agree['pairs'])} pairs"
        + ("" if agree["all"] is not False else "  DISAGREE"),
        f"  robots       stalled {stalled}, step failed {failed}; radio energy {energy:.4g} J over {len(s['energy_j'])} agents",
    ]
    st = s["static"]
    if st is not None:
        if "error" in st:
            lines.append(f"  static       {st['error']}")
        else:
            lines.append(
                f"  static       {st['sites']} sites ({st['joined']} joined) claim {st['claimed_cells']} cells >= "
                f"{st['threshold']:g}: min {_f(st['claimed_min'], '.4f')}"
                + ("" if st["met"] is not False else "  NOT MET"))
    ver = s["verified"]
    lines.append(f"  verified     {ver['through_obstacles']}/{ver['segments']} segments leave Omega"
                 + ("" if ver["through_obstacles"] == 0 else "  MISMATCH"))
    return lines
