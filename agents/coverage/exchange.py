"""Map exchange on encounter as deltas over a lossy radio (thesis §5.4.3, Fig. 38).

Each robot numbers the versions of its own map by its iteration ``t`` and remembers, per grid
cell and per Voronoi cell, the version at which the entry last changed. To a peer it sends the
entries changed in ``(base, now]``:

* ``base`` is the version it last sent (deltas are pipelined, one per encounter tick), or the
  version the peer acknowledged when no acknowledgement progressed for ``retry`` ticks (a
  delta or an ack was lost: resend everything since the acknowledged version); ``-1`` (the
  whole map) to a peer that has acknowledged nothing;
* the receiver merges every delta (maps are a join-semilattice, :mod:`agents.coverage.maps`,
  so a late, repeated or out-of-order delta is harmless) and acknowledges the highest version
  ``have`` up to which it holds the sender's map entirely (it advances only over a delta whose
  ``base <= have``); an ack with ``have < upto`` tells the sender a delta was lost.

Invariant: a peer's map is above the sender's map at version ``acked`` (both only grow), so
nothing is lost for good — every change after ``acked`` is in every later delta until acked. A
peer that restarts cold acknowledges less than before: the sender starts again from what it holds.
Pure: numpy and the message Structs, no I/O; the wiring is :mod:`agents.behaviours.coverage`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import msgspec
import numpy as np

from beaconswarm.agents.coverage.maps import CoverageMap, Entries, empty_map
from beaconswarm.agents.coverage.messages import MapAck, MapDelta

#: Ticks without progress of a peer's acknowledgement before the sender resends from it.
RETRY_TICKS = 5

_DTYPES = {"cells": "<i4", "values": "<f8", "stamps": "<i4", "writers": "<i2", "visits": "<i4", "visited": "<i4"}


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(x: np.ndarray) -> np.ndarray:
    """SplitMix64's finalizer, elementwise on uint64 (wrapping arithmetic)."""
    x = x + _GOLDEN
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


#: Two salts, one row each: the digest is 128 bits, a sum of per-entry hashes (order-free,
#: updated per change).
_SALTS = np.array([[0x243F6A8885A308D3], [0x13198A2E03707344]], dtype=np.uint64)


def entry_hashes(cells: np.ndarray, values: np.ndarray, stamps: np.ndarray, writers: np.ndarray) -> np.ndarray:
    """(2, K) uint64 hashes of each grid entry (cell, value bits, stamp, writer), one row per salt."""
    with np.errstate(over="ignore"):
        h = _mix(np.asarray(cells, dtype=np.int64).astype(np.uint64)[None, :] ^ _SALTS)
        h = _mix(h ^ np.ascontiguousarray(values, dtype=np.float64).view(np.uint64))
        h = _mix(h ^ np.asarray(stamps, dtype=np.int64).astype(np.uint64))
        return _mix(h ^ np.asarray(writers, dtype=np.int64).astype(np.uint64))


def visit_hashes(visits: np.ndarray, visited: np.ndarray) -> np.ndarray:
    """(2, L) uint64 hashes of each Voronoi visit entry (cell, last visit time)."""
    with np.errstate(over="ignore"):
        h = _mix(np.asarray(visits, dtype=np.int64).astype(np.uint64)[None, :] ^ (_SALTS ^ np.uint64(0x5A5A5A5A)))
        return _mix(h ^ np.asarray(visited, dtype=np.int64).astype(np.uint64))


def _b64(n: int) -> int:
    """Length of the base64 text of ``n`` bytes (how JSON carries a ``bytes`` field)."""
    return 4 * ((n + 2) // 3)


def _encoded_size(base: int, upto: int, lengths: dict[str, int], full: int) -> int:
    """Bytes of the JSON of a ``MapDelta`` whose byte fields have ``lengths`` (without encoding it)."""
    empty = len(msgspec.json.encode(MapDelta(base=base, upto=upto, cells=b"", values=b"", stamps=b"", writers=b"",
                                             visits=b"", visited=b"", full=full)))
    return empty + sum(_b64(n) for n in lengths.values())


def _full_size(m: CoverageMap, base: int, upto: int) -> int:
    """Bytes of a delta's JSON at (base, upto) had it carried the whole map ``m`` (its own
    ``full`` field included: the size is a fixed point of its digits)."""
    known = int(np.count_nonzero(m.known))
    seen = int(np.count_nonzero(m.visited >= 0))
    lengths = {"cells": 4 * known, "values": 8 * known, "stamps": 4 * known, "writers": 2 * known,
               "visits": 4 * seen, "visited": 4 * seen}
    full = _encoded_size(base, upto, lengths, 0)
    while _encoded_size(base, upto, lengths, full) != full:
        full = _encoded_size(base, upto, lengths, full)
    return full


@dataclass
class Peer:
    """What the sender knows of one peer: ``acked`` (the peer holds our map up to it), ``sent``
    (version of our last delta to it), ``progress`` (tick ``acked`` last advanced or we last
    resent from it); what the peer sent us: ``have`` (we hold its map up to it)."""

    acked: int = -1
    sent: int = -1
    progress: int = -1
    have: int = -1


@dataclass
class MapExchange:
    """One robot's side of the exchange (module docstring). ``grid_cells`` (C), ``voronoi_cells`` (V)."""

    grid_cells: int
    voronoi_cells: int
    retry: int = RETRY_TICKS
    changed: np.ndarray = field(init=False)  # (C,) version at which each grid entry last changed (-1 never)
    visit_changed: np.ndarray = field(init=False)  # (V,)
    # (C,), (V,): the peer (index into ``names``) whose delta gave the entry as it is, -1 ours
    source: np.ndarray = field(init=False)
    visit_source: np.ndarray = field(init=False)
    peers: dict[str, Peer] = field(default_factory=dict)
    names: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.changed = np.full(self.grid_cells, -1, dtype=np.int64)
        self.visit_changed = np.full(self.voronoi_cells, -1, dtype=np.int64)
        self.source = np.full(self.grid_cells, -1, dtype=np.int64)
        self.visit_source = np.full(self.voronoi_cells, -1, dtype=np.int64)
        self._hash = np.zeros(2, dtype=np.uint64)

    @property
    def digest(self) -> str:
        """A 128-bit digest of the map as of the last :meth:`note` (hex): the wrapping sum of a
        hash of every known entry, so equal maps give equal digests whatever their history, and
        it costs only the entries that changed."""
        return f"{int(self._hash[0]):016x}{int(self._hash[1]):016x}"

    def _rehash(self, m: CoverageMap, cells: np.ndarray, visits: np.ndarray, sign: int) -> None:
        known = cells[m.stamp[cells] >= 0]
        seen = visits[m.visited[visits] >= 0]
        with np.errstate(over="ignore"):
            total = np.sum(entry_hashes(known, m.value[known], m.stamp[known], m.writer[known]), axis=1, dtype=np.uint64)
            total = total + np.sum(visit_hashes(seen, m.visited[seen]), axis=1, dtype=np.uint64)
            self._hash = self._hash + total if sign > 0 else self._hash - total

    def peer(self, name: str) -> Peer:
        self.names.setdefault(name, len(self.names))
        return self.peers.setdefault(name, Peer())

    def credit(self, name: str, e: Entries, m: CoverageMap) -> None:
        """Entries of ``m`` that are exactly what peer ``name``'s delta ``e`` carried came from it:
        it holds them already, so deltas to it leave them out (no echo)."""
        self.peer(name)
        k = self.names[name]
        cells = np.asarray(e.cells, dtype=np.int64)
        same = (m.stamp[cells] == e.stamps) & (m.writer[cells] == e.writers)
        self.source[cells[same]] = k
        visits = np.asarray(e.visits, dtype=np.int64)
        self.visit_source[visits[m.visited[visits] == e.visited]] = k

    def note(self, before: CoverageMap, after: CoverageMap, version: int) -> int:
        """Mark the entries that differ between ``before`` and ``after`` as changed at ``version``;
        returns how many grid entries changed."""
        # bit patterns: equal NaNs (unknown) compare equal, one comparison per array
        grid = (after.stamp != before.stamp) | (after.writer != before.writer) | (
            np.ascontiguousarray(after.value).view(np.int64) != np.ascontiguousarray(before.value).view(np.int64))
        visits = after.visited != before.visited
        cells, seen = np.nonzero(grid)[0], np.nonzero(visits)[0]
        self._rehash(before, cells, seen, -1)
        self._rehash(after, cells, seen, +1)
        self.changed[grid] = version
        self.visit_changed[visits] = version
        self.source[grid] = -1
        self.visit_source[visits] = -1
        return int(np.count_nonzero(grid))

    def delta(self, name: str, m: CoverageMap, version: int, tick: int) -> MapDelta | None:
        """The delta of our map ``m`` (at ``version``) for peer ``name`` at ``tick``; None when
        the peer has acknowledged or been sent everything that changed."""
        p = self.peer(name)
        if p.sent > p.acked and tick - p.progress >= self.retry:
            p.sent, p.progress = p.acked, tick  # no ack progress: resend from the acknowledged version
        base = max(p.sent, p.acked)
        k = self.names[name]
        cells = np.nonzero((self.changed > base) & (self.source != k))[0]
        visits = np.nonzero((self.visit_changed > base) & (self.visit_source != k))[0]
        if base >= 0 and len(cells) == 0 and len(visits) == 0:
            return None
        if p.sent <= p.acked:
            p.progress = tick  # the wait for an acknowledgement starts
        p.sent = version
        arrays = {
            "cells": cells, "values": m.value[cells], "stamps": m.stamp[cells], "writers": m.writer[cells],
            "visits": visits, "visited": m.visited[visits],
        }
        packed = {k: np.ascontiguousarray(v, dtype=_DTYPES[k]).tobytes() for k, v in arrays.items()}
        return MapDelta(base=int(base), upto=int(version), full=_full_size(m, int(base), int(version)), **packed)

    def receive_entries(self, name: str, delta: MapDelta) -> tuple[Entries, MapAck]:
        """The entries of the delta from peer ``name`` and our ack; ``ValueError`` for a malformed
        delta (nothing of ours changes then)."""
        try:
            arrays = {k: np.frombuffer(getattr(delta, k), dtype=_DTYPES[k]) for k in _DTYPES}
        except ValueError as exc:
            raise ValueError(f"map delta byte fields are not whole arrays: {exc}") from None
        n, v = len(arrays["cells"]), len(arrays["visits"])
        if any(len(arrays[k]) != n for k in ("values", "stamps", "writers")) or len(arrays["visited"]) != v:
            raise ValueError("map delta arrays differ in length")
        cells, visits = arrays["cells"].astype(np.int64), arrays["visits"].astype(np.int64)
        if n and (cells.min() < 0 or cells.max() >= self.grid_cells):
            raise ValueError(f"map delta names grid cells outside 0..{self.grid_cells - 1}")
        if v and (visits.min() < 0 or visits.max() >= self.voronoi_cells):
            raise ValueError(f"map delta names Voronoi cells outside 0..{self.voronoi_cells - 1}")
        if n and (arrays["stamps"].min() < 0 or arrays["writers"].min() < 0):
            raise ValueError("map delta has negative stamps or writers")
        if np.any(np.diff(cells) <= 0) or np.any(np.diff(visits) <= 0):
            raise ValueError("map delta cells and visits must be strictly ascending (each named once)")
        e = Entries(cells, arrays["values"].astype(float), arrays["stamps"].astype(np.int64),
                    arrays["writers"].astype(np.int64), visits, arrays["visited"].astype(np.int64))
        p = self.peer(name)
        if delta.base <= p.have:
            p.have = max(p.have, delta.upto)
        return e, MapAck(upto=delta.upto, have=p.have, to=name)

    def receive(self, name: str, delta: MapDelta) -> tuple[CoverageMap, MapAck]:
        """The delta from peer ``name`` as a map to merge (unknown elsewhere), and our ack."""
        e, ack = self.receive_entries(name, delta)
        m = empty_map(self.grid_cells, self.voronoi_cells)
        m.value[e.cells], m.stamp[e.cells], m.writer[e.cells] = e.values, e.stamps, e.writers
        m.visited[e.visits] = e.visited
        return m, ack

    def acknowledged(self, name: str, ack: MapAck, tick: int) -> None:
        """Peer ``name`` holds our map up to ``ack.have``; a gap (``have < upto``) means resend from there.

        A ``have`` below what the peer acknowledged before means it lost our map: it restarted
        with a cold state (a live peer's ``have`` only grows, and one link keeps its acks in
        order). Then everything after ``have`` is sent again — the whole map for ``have = -1``.
        """
        p = self.peer(name)
        if ack.have < p.acked:
            p.acked = p.sent = ack.have
            p.progress = tick
            return
        if ack.have > p.acked:
            p.acked = ack.have
            p.progress = tick
        if ack.have < ack.upto and p.sent > ack.have:
            p.sent = max(ack.have, p.acked)
