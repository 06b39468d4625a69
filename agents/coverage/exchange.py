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
nothing is lost for good — every change after ``acked`` is in every later delta until acked.
Pure: numpy and the message Structs, no I/O; the wiring is :mod:`agents.behaviours.coverage`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import msgspec
import numpy as np

from agents.coverage.maps import CoverageMap, empty_map
from agents.coverage.messages import MapAck, MapDelta

#: Ticks without progress of a peer's acknowledgement before the sender resends from it.
RETRY_TICKS = 5

_DTYPES = {"cells": "<i4", "values": "<f8", "stamps": "<i4", "writers": "<i2", "visits": "<i4", "visited": "<i4"}


def _b64(n: int) -> int:
    """Length of the base64 text of ``n`` bytes (how JSON carries a ``bytes`` field)."""
    return 4 * ((n + 2) // 3)


def _full_size(m: CoverageMap, packed: dict[str, bytes], base: int, upto: int) -> int:
    """Bytes of a delta's JSON body (``packed`` arrays) had it carried the whole map ``m``."""
    known = int(np.count_nonzero(m.known))
    seen = int(np.count_nonzero(m.visited >= 0))
    sizes = {"cells": 4 * known, "values": 8 * known, "stamps": 4 * known, "writers": 2 * known,
             "visits": 4 * seen, "visited": 4 * seen}
    actual = len(msgspec.json.encode(MapDelta(base=base, upto=upto, **packed)))  # with full=0: one digit
    full = actual + sum(_b64(sizes[k]) - _b64(len(packed[k])) for k in sizes)
    while len(str(full + len(str(full)) - 1)) != len(str(full)):
        full += 1  # a carry into one more digit
    return full + len(str(full)) - 1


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
    peers: dict[str, Peer] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.changed = np.full(self.grid_cells, -1, dtype=np.int64)
        self.visit_changed = np.full(self.voronoi_cells, -1, dtype=np.int64)

    def peer(self, name: str) -> Peer:
        return self.peers.setdefault(name, Peer())

    def note(self, before: CoverageMap, after: CoverageMap, version: int) -> int:
        """Mark the entries that differ between ``before`` and ``after`` as changed at ``version``;
        returns how many grid entries changed."""
        grid = (after.stamp != before.stamp) | (after.writer != before.writer) | ~(
            (after.value == before.value) | (np.isnan(after.value) & np.isnan(before.value))
        )
        self.changed[grid] = version
        self.visit_changed[after.visited != before.visited] = version
        return int(np.count_nonzero(grid))

    def delta(self, name: str, m: CoverageMap, version: int, tick: int) -> MapDelta | None:
        """The delta of our map ``m`` (at ``version``) for peer ``name`` at ``tick``; None when
        the peer has acknowledged or been sent everything that changed."""
        p = self.peer(name)
        if p.sent > p.acked and tick - p.progress >= self.retry:
            p.sent, p.progress = p.acked, tick  # no ack progress: resend from the acknowledged version
        base = max(p.sent, p.acked)
        cells = np.nonzero(self.changed > base)[0]
        visits = np.nonzero(self.visit_changed > base)[0]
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
        return MapDelta(base=int(base), upto=int(version), full=_full_size(m, packed, int(base), int(version)), **packed)

    def receive(self, name: str, delta: MapDelta) -> tuple[CoverageMap, MapAck]:
        """The delta from peer ``name`` as a map to merge (unknown elsewhere), and our ack."""
        arrays = {k: np.frombuffer(getattr(delta, k), dtype=_DTYPES[k]) for k in _DTYPES}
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
        m = empty_map(self.grid_cells, self.voronoi_cells)
        m.value[cells] = arrays["values"]
        m.stamp[cells] = arrays["stamps"]
        m.writer[cells] = arrays["writers"]
        m.visited[visits] = arrays["visited"]
        p = self.peer(name)
        if delta.base <= p.have:
            p.have = max(p.have, delta.upto)
        return m, MapAck(upto=delta.upto, have=p.have)

    def acknowledged(self, name: str, ack: MapAck, tick: int) -> None:
        """Peer ``name`` holds our map up to ``ack.have``; a gap (``have < upto``) means resend from there."""
        p = self.peer(name)
        if ack.have > p.acked:
            p.acked = ack.have
            p.progress = tick
        if ack.have < ack.upto and p.sent > ack.have:
            p.sent = max(ack.have, p.acked)
