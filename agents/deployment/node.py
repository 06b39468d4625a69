"""A beacon's deployment behaviour as a pure message-passing step, ready for the radio wiring.

`beacon_step(state, inbox, params) -> (state, outbox)`: the beacon announces its position and
covariance (`Position`, repeated every tick while it has work: the radio loses messages), and
for each of its design tasks (partner, third) — each beacon with each of two neighbours is
responsible for a new node (Fig. 29) — designs its own candidate (`design.design_candidate`, Algorithm 4
or 5) once it knows both beacons, then agrees with the partner (`consensus.step`). When an
agreement is decided, the lower-id designer emits one `Deploy` for the robots. No clock, no I/O;
the same inbox gives the same outbox.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from agents import polygon as poly_
from agents.deployment import consensus as cons
from agents.deployment import params as P
from agents.deployment.design import design_candidate


@dataclass(frozen=True)
class Position:
    """Broadcast: a beacon's believed position and its 2x2 covariance (row-major)."""

    src: int
    position: tuple[float, float]
    covariance: tuple[float, float, float, float]


@dataclass(frozen=True)
class Deploy:
    """To the robots: the agreed location of a new beacon designed by `src` and `partner`."""

    src: int
    partner: int
    position: tuple[float, float]


@dataclass(frozen=True)
class DesignParams:
    """What a beacon needs to design (defaults from `params`)."""

    polygon: tuple = poly_.UNIT_SQUARE
    d_max: float = P.D_MAX
    bearing_var: float = P.BEARING_VAR
    separation: float = P.SEPARATION
    algorithm: int = 5


@dataclass(frozen=True)
class BeaconState:
    """One beacon: its own estimate, its tasks, what it has heard, its agreements."""

    me: int
    position: tuple[float, float]
    covariance: tuple[float, float, float, float]
    tasks: tuple[tuple[int, int], ...]  # (partner, third) per design task
    known: tuple[tuple[int, Position], ...] = ()
    agreements: tuple[tuple[int, cons.Agreement], ...] = ()
    deployed: tuple[int, ...] = ()  # partners whose agreed location was reported
    failed: tuple[int, ...] = ()  # partners whose Omega-bar was empty

    @property
    def finished(self) -> bool:
        """Every task agreed (or impossible) and every agreement has nothing left to send."""
        agreed = dict(self.agreements)
        return all(
            p in self.failed or (p in agreed and agreed[p].done) for p, _ in self.tasks
        )


def beacon(me: int, position, covariance, tasks) -> BeaconState:
    """A beacon with its estimate `(2,)`, covariance `(2, 2)` and tasks [(partner, third), ...]."""
    partners = [p for p, _ in tasks]
    if len(set(partners)) != len(partners) or me in partners:
        raise ValueError(f"tasks: partners must be distinct and differ from the beacon {me}, got {partners}")
    pos = np.asarray(position, dtype=float).reshape(2)
    cov = np.asarray(covariance, dtype=float).reshape(2, 2)
    return BeaconState(me, tuple(map(float, pos)), tuple(map(float, cov.ravel())), tuple((int(p), int(t)) for p, t in tasks))


def beacon_step(state: BeaconState, inbox: list, params: DesignParams = DesignParams()) -> tuple[BeaconState, list]:
    """Process one tick's inbox (`Position` and `consensus.Offer`); return (state, outbox)."""
    known = dict(state.known)
    offers: dict[int, list] = {}
    for msg in inbox:
        if isinstance(msg, Position) and msg.src != state.me:
            known[msg.src] = msg
        elif isinstance(msg, cons.Offer) and msg.dst == state.me:
            offers.setdefault(msg.src, []).append(msg)
    me = Position(state.me, state.position, state.covariance)
    agreements = dict(state.agreements)
    failed = list(state.failed)
    outbox: list = []
    for partner, third in state.tasks:
        if partner in agreements or partner in failed or partner not in known or third not in known:
            continue
        beacons = [me, known[partner], known[third]]
        taken = np.array([m.position for m in [me, *known.values()]])
        d = design_candidate(
            np.array([m.position for m in beacons]),
            np.array([np.reshape(m.covariance, (2, 2)) for m in beacons]),
            taken, np.asarray(params.polygon, dtype=float), params.d_max, params.bearing_var,
            params.separation, params.algorithm,
        )
        if d.position is None:
            failed.append(partner)
        else:
            agreements[partner] = cons.start(state.me, partner, d.position)
    deployed = list(state.deployed)
    for partner in sorted(agreements):
        agreements[partner], out = cons.step(agreements[partner], offers.get(partner, []))
        outbox += out
        a = agreements[partner]
        if a.decided is not None and partner not in deployed:
            deployed.append(partner)
            if state.me < partner:  # one report per pair
                outbox.append(Deploy(state.me, partner, a.decided))
    state = replace(
        state, known=tuple(sorted(known.items())), agreements=tuple(sorted(agreements.items())),
        deployed=tuple(deployed), failed=tuple(failed),
    )
    if not state.finished:
        outbox.insert(0, me)
    return state, outbox
