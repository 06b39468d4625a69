"""The coverage robots' radio bodies (``agents.behaviours.coverage``): positions and map deltas.

Maps travel as **deltas** (:mod:`agents.coverage.exchange`): the grid cells and Voronoi visits
that changed in the sender's map since the version the receiver acknowledged, as packed
little-endian arrays (bytes; base64 in the JSON payload). A receiver acknowledges every delta
with the highest version of the sender's map it holds entirely, in its next position broadcast.
"""

from __future__ import annotations

import msgspec


class MapAck(msgspec.Struct, frozen=True, tag="map_ack"):
    """Answer to robot ``to``'s delta ``upto``: the acker holds every version of ``to``'s map
    up to ``have`` (``have < upto``: a delta before it was lost, resend from ``have``)."""

    upto: int
    have: int
    to: str = ""


class CoveragePosition(msgspec.Struct, frozen=True, tag="coverage_position"):
    """Where the sender believes it is (m) at its iteration ``t``: the neighbours of Eq. 37, and
    an encounter (whoever hears it may exchange maps with the sender). ``acks``: the sender's
    answers to the deltas it received this tick (one broadcast instead of one message each)."""

    t: int
    position: tuple[float, float]
    acks: list[MapAck] = []


class MapDelta(msgspec.Struct, frozen=True, tag="map_delta"):
    """The sender's map entries that changed in versions ``(base, upto]`` (``base = -1``: its
    whole map, for a peer that has acknowledged nothing).

    ``cells`` int32 grid cells (ascending) with their ``values`` float64 (R-hat), ``stamps`` int32 (when
    sensed) and ``writers`` int16 (map id of the robot that sensed it); ``visits`` int32
    Voronoi cells (ascending) with ``visited`` int32 (last visit time). ``full``: the size in bytes this
    body's JSON would have had carrying the sender's whole map (what full maps would cost).
    """

    base: int
    upto: int
    cells: bytes
    values: bytes
    stamps: bytes
    writers: bytes
    visits: bytes
    visited: bytes
    full: int = 0


BODIES = (CoveragePosition, MapDelta)
