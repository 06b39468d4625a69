"""The radio messages of self-configuring deployment (the ``designer`` protocol, :mod:`agents.deployment.node`).

msgspec Structs, tagged, so the runtime can carry them as radio bodies (the ``designer``
behaviour registers them); plain data only: ids are agent ids, positions ``(x, y)`` in m,
covariances row-major ``(xx, xy, yx, yy)`` in m^2.

A *task* is an edge of the beacons' triangulation: ``"A|B|C"``, the designers A < B and the
third beacon C opposite the edge (Fig. 29). An *attempt* numbers the leader's tries of one task
(a retry after a withdrawal, a repair with a smaller exclusion radius). A *claim* key is
``"<task>#<attempt>"``.
"""

from __future__ import annotations

import msgspec

Vec = tuple[float, float]
Cov = tuple[float, float, float, float]


class ClaimInfo(msgspec.Struct, frozen=True, array_like=True):
    """A pending claim as others see it: where, how much room it keeps, its priority."""

    key: str
    position: Vec
    separation: float
    tick: int  # the tick the claim was made (priority: earlier first, then key)


class Announce(msgspec.Struct, frozen=True, tag="announce"):
    """Broadcast: a beacon's believed position (None until it has localized itself) and covariance.

    ``hops``: from the anchors (0 for an anchor). ``claim``/``origin``: the claim and task that
    placed it (empty for an anchor). ``need``: it lacks neighbours, everyone who hears it
    announces itself. ``claims``: its pending claims (it leads them); ``resolved``: its recently
    finished claims ``(key, "placed" | "withdrawn")``. ``bearings``: its measured bearings
    ``(beacon, angle)`` to the beacons it sees (world frame: beacons stand at heading 0), for the
    neighbours' cooperative refinement.
    """

    position: Vec | None
    covariance: Cov | None
    hops: int
    claim: str = ""
    origin: tuple[str, ...] = ()
    need: bool = False
    claims: tuple[ClaimInfo, ...] = ()
    resolved: tuple[tuple[str, str], ...] = ()
    bearings: tuple[tuple[str, float], ...] = ()
    round: int = 0  # refinement round of this estimate (0: self-localization)
    designed: Vec | None = None  # where it was meant to stand (its claim's point; an anchor's own)
    want: tuple[str, ...] = ()  # beacons it needs to hear from (to design a task): they announce
    born: int = 0  # the tick it joined (anchors 0): beacons localize only from older ones
    closed: tuple[tuple[str, int], ...] = ()  # its recent attempts ended without a claim: (task, attempt)
    relative: Cov | None = None  # refine: its covariance relative to the anchors' frame (refine module)


class Offer(msgspec.Struct, frozen=True, tag="offer"):
    """Unicast to the partner: one message of the acknowledged consensus (:mod:`agents.deployment.consensus`)."""

    task: str
    attempt: int
    separation: float
    value: Vec
    have_yours: bool
    know_you_have_mine: bool
    rule: str = "average"  # "average" | "lower": the leader's candidate (consensus module doc)


class Refuse(msgspec.Struct, frozen=True, tag="refuse"):
    """Unicast to the leader: the partner has no candidate for this attempt (``reason``)."""

    task: str
    attempt: int
    reason: str


class Claim(msgspec.Struct, frozen=True, tag="claim"):
    """Broadcast by the leader of an agreed attempt: may a beacon go here? ``voters`` must answer."""

    info: ClaimInfo
    voters: tuple[str, ...]


class Vote(msgspec.Struct, frozen=True, tag="vote"):
    """Unicast to a claim's leader: ``ok``, or not because of ``reason`` (a stronger claim, a beacon)."""

    key: str
    ok: bool
    reason: str = ""
    crowded: bool = False  # no because of a beacon (placed or standing), not of a pending claim


class Release(msgspec.Struct, frozen=True, tag="release"):
    """Broadcast by a claim's leader: the claim is over (``"placed"`` as ``beacon``, or ``"withdrawn"``)."""

    key: str
    outcome: str
    beacon: str = ""


BODIES = (Announce, Offer, Refuse, Claim, Vote, Release)
"""Every radio body of the designer protocol."""
