"""Two designers agree on one candidate location despite lost messages (Sec. 4.3.2, Fig. 30).

Plain iterative averaging over a lossy link, x_i <- (x_i + x_j) / 2 on every message received,
still ends with both nodes equal, but on a random point between them: whenever only one side of
an exchange arrives the pair's sum is not conserved. `naive_step` keeps that rule for
comparison.

`step` is an acknowledged exchange that conserves the pair's mass exactly: each node repeats
(its value, whether it holds the peer's value, whether it knows the peer holds its value) every
tick until both facts hold, and a finished node still answers an unfinished peer. Each node
decides the average once it holds both values; it is computed in a canonical order (lower id
first), so both nodes hold the same float bit for bit. Loss only delays agreement: with loss p
per message, each direction needs a geometric number of ticks.

With ``rule = "lower"`` both nodes decide the lower id's value instead of the average, by the
same exchange: a fallback for a pair whose average lands too close to a beacon although both
candidates keep clear of it (the designer protocol, `node`).

Shaped for the radio wiring: `step(state, inbox) -> (state, outbox)`, pure, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class Offer:
    """Radio message of the agreement: `value (2,)` of `src`, for `dst`, with its two flags."""

    src: int
    dst: int
    value: tuple[float, float]
    have_yours: bool
    know_you_have_mine: bool


@dataclass(frozen=True)
class Agreement:
    """One designer's state. `decided` is None until it holds the peer's value."""

    me: int
    peer: int
    value: tuple[float, float]
    peer_value: tuple[float, float] | None = None
    peer_has_mine: bool = False
    decided: tuple[float, float] | None = None
    rule: str = "average"  # "average" | "lower" (module doc)

    @property
    def done(self) -> bool:
        """Holds the peer's value and knows the peer holds its own: nothing left to send."""
        return self.decided is not None and self.peer_has_mine

    @property
    def estimate(self) -> np.ndarray:
        """The node's current belief of the agreed point (its own value until it decides), `(2,)`."""
        return np.asarray(self.decided if self.decided is not None else self.value, dtype=float)


RULES = ("average", "lower")


def start(me, peer, value, rule: str = "average") -> Agreement:
    """A designer `me` with candidate `value (2,)`, to agree with `peer` by `rule` (module doc)."""
    if me == peer:
        raise ValueError(f"peer: must differ from me ({me})")
    if rule not in RULES:
        raise ValueError(f"rule: expected one of {RULES}, got {rule!r}")
    v = np.asarray(value, dtype=float).reshape(2)
    if not np.isfinite(v).all():
        raise ValueError("value: candidate must be finite")
    return Agreement(me, peer, (float(v[0]), float(v[1])), rule=rule)


def agreed_value(me, peer, value, peer_value, rule: str = "average") -> tuple[float, float]:
    """The value both nodes decide, in a canonical order (lower id first) so it is the same float
    bit for bit: the average, or the lower id's value under ``rule = "lower"``."""
    lo, hi = (value, peer_value) if me < peer else (peer_value, value)
    if rule == "lower":
        return (float(lo[0]), float(lo[1]))
    return (0.5 * (float(lo[0]) + float(hi[0])), 0.5 * (float(lo[1]) + float(hi[1])))


def _average(state: Agreement, peer_value) -> tuple[float, float]:
    return agreed_value(state.me, state.peer, state.value, peer_value, state.rule)


def step(state: Agreement, inbox: list[Offer]) -> tuple[Agreement, list[Offer]]:
    """Process the offers received this tick; return the new state and the offers to send.

    Offers not from the peer or not for this node are ignored; duplicates are harmless.
    """
    reply = False
    for msg in inbox:
        if msg.src != state.peer or msg.dst != state.me:
            continue
        if state.peer_value is None:
            pv = (float(msg.value[0]), float(msg.value[1]))
            state = replace(state, peer_value=pv, decided=_average(state, pv))
        if msg.have_yours and not state.peer_has_mine:
            state = replace(state, peer_has_mine=True)
        if not (msg.have_yours and msg.know_you_have_mine):
            reply = True  # the peer is not finished: it still needs to hear from us
    if state.done and not reply:
        return state, []
    offer = Offer(state.me, state.peer, state.value, state.peer_value is not None, state.peer_has_mine)
    return state, [offer]


@dataclass(frozen=True)
class NaiveState:
    """Plain averaging state (comparison only)."""

    me: int
    peer: int
    value: tuple[float, float]


def naive_step(state: NaiveState, inbox: list[Offer]) -> tuple[NaiveState, list[Offer]]:
    """x <- (x + x_peer) / 2 for the last peer value received; always sends its value."""
    for msg in inbox:
        if msg.src == state.peer and msg.dst == state.me:
            v = np.asarray(state.value) * 0.5 + np.asarray(msg.value) * 0.5
            state = replace(state, value=(float(v[0]), float(v[1])))
    return state, [Offer(state.me, state.peer, state.value, False, False)]


def simulate(states: list, step_fn, loss: float, rng, ticks: int) -> tuple[list, np.ndarray, int]:
    """Drive nodes over a channel that drops each message with probability `loss`.

    Messages sent at tick k are delivered at tick k+1 (in send order). Returns (final states,
    trace of estimates `(ticks+1, n, 2)`, messages sent). Stops early when nobody sends.
    """
    if not 0.0 <= loss < 1.0:
        raise ValueError(f"loss: must be in [0, 1), got {loss}")
    by_id = {s.me: i for i, s in enumerate(states)}
    inboxes: list[list[Offer]] = [[] for _ in states]
    trace = [[_estimate(s) for s in states]]
    sent = 0
    for _ in range(ticks):
        out: list[Offer] = []
        for i, s in enumerate(states):
            states[i], o = step_fn(s, inboxes[i])
            out.extend(o)
        trace.append([_estimate(s) for s in states])
        inboxes = [[] for _ in states]
        sent += len(out)
        keep = rng.random(len(out)) >= loss
        for msg, k in zip(out, keep):
            if k and msg.dst in by_id:
                inboxes[by_id[msg.dst]].append(msg)
        if not out:
            break
    return states, np.asarray(trace), sent


def _estimate(s) -> np.ndarray:
    return s.estimate if isinstance(s, Agreement) else np.asarray(s.value, dtype=float)
