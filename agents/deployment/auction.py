"""The placement-job auction of ``placement = "carried"``: a beacon auctions a job, robots bid.

Two small state machines with no I/O, fed the radio bodies they received (``(src, body)`` in
canonical order) and returning what to transmit (``(dst, body)``, ``dst`` ``"*"`` or an id):

- :class:`Auctioneer` (a designer beacon leading an agreed, claimed placement): broadcasts a
  :class:`Job`, collects :class:`Bid` s for ``window`` ticks after the first, awards the lowest
  ``(cost, robot id)``, and waits for the winner's :class:`Delivered`.
- :class:`Bidder` (a deployer robot): bids its estimated travel cost for every Job it hears,
  takes one Award at a time, and reports its drop.

The radio loses, duplicates, delays and partitions messages, so every request is repeated
(backoff doubling from ``retry`` up to ``retry_max`` ticks) until it is answered, and every
message is idempotent. The one thing that must never happen is two robots dropping a beacon for
the same job. The rule that prevents it is a commit point: a robot may drop only once the
auctioneer has CONFIRMED its award (an :class:`Award` with ``confirmed = True``, sent only after
the auctioneer got the winner's :class:`Accept`), and after confirming, no silence, loss or
other robot takes the job from the winner. Before that, the auctioneer may move on: on a
:class:`Decline` it awards the next bidder of the round; if the winner stays silent for
``silence`` ticks it opens a new ``round``.
An old winner still holding the job is told so with a :class:`Revoke` (in reply to its next
Accept) or learns it from a Job of a later round. It could not have dropped, because its award
was never confirmed. A robot that hears nothing of its unconfirmed award for ``patience``
ticks gives it up with a Decline (its auctioneer may be gone). A robot never takes a
``(job, round)`` it declined, so the auctioneer may honour the winner's Decline of the current
round even after confirming: that robot no longer holds the award and never will again. For the same
reason a confirmed auctioneer re-sends its confirmed Award every ``silence`` ticks: the winner
ignores it, a robot that gave the award up answers with its Decline again (the first may have
been lost).

Positions are ``(x, y)`` in m, costs in m (distance to travel), times in ticks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import msgspec

Vec = tuple[float, float]
#: A received radio message ``(src, body)`` and one to transmit ``(dst, body)``.
Message = tuple[str, Any]
EventList = list[tuple[str, dict[str, Any]]]

# --------------------------------------------------------------------------- radio bodies


class Job(msgspec.Struct, frozen=True, tag="job"):
    """Broadcast by the auctioneer: a beacon is wanted at ``position``. ``spec`` is the new
    beacon's scenario table (without ``id`` / ``position``; e.g. ``{"behaviour": {...}}``);
    ``round`` counts the auctioneer's (re-)openings of this job, from 0."""

    key: str
    position: Vec
    spec: dict[str, Any]
    round: int = 0


class Bid(msgspec.Struct, frozen=True, tag="job_bid"):
    """Robot -> auctioneer: I would do job ``key`` of ``round`` for ``cost`` (m to travel)."""

    key: str
    cost: float
    round: int = 0


class Award(msgspec.Struct, frozen=True, tag="job_award"):
    """Auctioneer -> ``robot``: the job is yours. ``confirmed``: your Accept arrived, so the job
    stays yours: drop the beacon (only then)."""

    key: str
    robot: str
    position: Vec
    spec: dict[str, Any]
    round: int = 0
    confirmed: bool = False


class Accept(msgspec.Struct, frozen=True, tag="job_accept"):
    """Robot -> auctioneer: I take the award of ``round`` (repeated until confirmed)."""

    key: str
    round: int = 0


class Decline(msgspec.Struct, frozen=True, tag="job_decline"):
    """Robot -> auctioneer: I do not take the award of ``round`` (``reason``: ``"busy"``,
    ``"empty"``); the robot never takes that ``(job, round)`` afterwards."""

    key: str
    reason: str
    round: int = 0


class Delivered(msgspec.Struct, frozen=True, tag="job_delivered"):
    """Robot -> auctioneer: I dropped the job's beacon, it is agent ``beacon`` (repeated until
    a :class:`Receipt`)."""

    key: str
    beacon: str


class Revoke(msgspec.Struct, frozen=True, tag="job_revoke"):
    """Auctioneer -> a robot that acts as if it held the job but is not (or no longer) its
    winner: forget it (``reason``: ``"reassigned"``, ``"reopened"``, ``"failed"``, ``"delivered"``)."""

    key: str
    reason: str


class Receipt(msgspec.Struct, frozen=True, tag="job_receipt"):
    """Auctioneer -> the winner: your :class:`Delivered` arrived (stop repeating it)."""

    key: str
    beacon: str


BODIES = (Job, Bid, Award, Accept, Decline, Delivered, Revoke, Receipt)
"""Every radio body of the auction (register them all: both sides decode both sides')."""

# --------------------------------------------------------------------------- defaults (ticks)

#: Ticks the auctioneer collects bids after the first bid of a round.
WINDOW = 3
#: First repeat interval of an unanswered Job / Award / Accept / Delivered; doubled up to RETRY_MAX.
RETRY = 1
RETRY_MAX = 8
#: Ticks without a word from an unconfirmed winner before the auctioneer opens a new round.
SILENCE = 30
#: Ticks a round stays open without any bid before the auction fails.
GIVE_UP = 100
#: Ticks a robot holds an unconfirmed award without hearing its auctioneer before giving it up.
PATIENCE = 60


def _backoff(wait: int, retry_max: int) -> int:
    return min(2 * wait, retry_max)


# --------------------------------------------------------------------------- auctioneer


class Auctioneer:
    """One job's auction, run by the beacon that leads the placement.

    ``Auctioneer(key, position, spec, tick)`` opens round 0 at ``tick``: feed it every tick it
    is woken with :meth:`step` (all received ``(src, body)`` pairs; it ignores other bodies and
    other keys). Read ``status`` (``"open"``, ``"awarded"``, ``"delivered"``, ``"failed"``),
    ``winner`` (robot id or None), ``confirmed``, ``beacon`` (the new agent's id once
    delivered), ``round``, and ``events`` (``(kind, data)`` of the last step, for the record).
    Keep feeding it after it finished: it answers stale messages (a repeated Delivered gets its
    Receipt again).
    """

    def __init__(
        self,
        key: str,
        position: Vec,
        spec: dict[str, Any],
        tick: int,
        *,
        window: int = WINDOW,
        retry: int = RETRY,
        retry_max: int = RETRY_MAX,
        silence: int = SILENCE,
        give_up: int = GIVE_UP,
    ) -> None:
        self.key = key
        self.position: Vec = (float(position[0]), float(position[1]))
        self.spec = dict(spec)
        self.window, self.retry, self.retry_max = int(window), max(1, int(retry)), max(1, int(retry_max))
        self.silence, self.give_up = int(silence), int(give_up)
        self.status = "open"
        self.round = -1
        self.winner: str | None = None
        self.confirmed = False
        self.beacon = ""
        self.events: EventList = []  # the last step's (kind, data), for the record
        self._log: EventList = []  # events since the last step returned
        self.bids: dict[str, float] = {}  # this round's bids: robot -> latest cost
        self.declined: set[str] = set()  # robots that declined this round
        self._opened = tick
        self._first_bid: int | None = None
        self._next = tick  # next repeat of the Job (open) or of the Award (awarded)
        self._wait = self.retry
        self._heard = tick  # last tick the unconfirmed winner said anything about this job
        self._open(tick, "start")

    # ----------------------------------------------------------------- transitions

    def _open(self, tick: int, reason: str) -> None:
        """Open the next round (its Job goes out at this tick's timers)."""
        self.status, self.round, self.winner, self.confirmed = "open", self.round + 1, None, False
        self.bids, self.declined = {}, set()
        self._opened, self._first_bid, self._next, self._wait = tick, None, tick, self.retry
        self._log.append(("job_opened", {"key": self.key, "round": self.round, "reason": reason,
                                         "position": list(self.position)}))

    def _award_next(self, tick: int) -> None:
        """Award the lowest (cost, id) bidder left in this round (its Award goes out at this
        tick's timers), or open the next round."""
        candidates = sorted((cost, robot) for robot, cost in self.bids.items() if robot not in self.declined)
        if not candidates:
            self._open(tick, "no bidder left")
            return
        cost, robot = candidates[0]
        self.status, self.winner, self.confirmed = "awarded", robot, False
        self._heard, self._next, self._wait = tick, tick, self.retry
        self._log.append(("awarded", {"key": self.key, "round": self.round, "robot": robot, "cost": cost,
                                      "bids": len(candidates)}))

    def _job(self) -> Job:
        return Job(key=self.key, position=self.position, spec=self.spec, round=self.round)

    def _award(self) -> Award:
        assert self.winner is not None
        return Award(key=self.key, robot=self.winner, position=self.position, spec=self.spec,
                     round=self.round, confirmed=self.confirmed)

    def _revoke_reason(self) -> str:
        return {"open": "reopened", "awarded": "reassigned"}.get(self.status, self.status)

    # ----------------------------------------------------------------- step

    def step(self, tick: int, received: list[Message]) -> tuple[list[Message], int | None]:
        """Handle this tick's messages, then its timers: ``(transmit, wake)``; ``wake`` is the
        next tick it has something to do without a message (None: only a message wakes it)."""
        out: list[Message] = []
        for src, body in received:
            if getattr(body, "key", None) == self.key and isinstance(body, BODIES):
                self._take(tick, src, body, out)
        self._timers(tick, out)
        self.events, self._log = self._log, []  # the opening's event comes with the first step
        return out, self.wake()

    def _take(self, tick: int, src: str, body: Any, out: list[Message]) -> None:
        live = self.status in ("open", "awarded")
        if src == self.winner and self.status == "awarded":
            self._heard = tick
        if isinstance(body, Bid):
            if live and body.round == self.round and src not in self.declined and math.isfinite(body.cost):
                # Bids count while awarded too: the next bidder if the winner declines.
                self.bids[src] = float(body.cost)
                if self._first_bid is None:
                    self._first_bid = tick
        elif isinstance(body, Accept):
            if self.status == "awarded" and src == self.winner:
                if body.round == self.round and not self.confirmed:
                    self.confirmed = True  # the commit point: no silence takes the job away now
                    self._next = tick + self.silence
                    self._log.append(("confirmed", {"key": self.key, "round": self.round, "robot": src}))
                out.append((src, self._award()))  # the (confirmed) award again, or the current round's
            elif not (self.status == "delivered" and src == self.winner):
                out.append((src, Revoke(key=self.key, reason=self._revoke_reason())))
        elif isinstance(body, Decline):
            if live and body.round == self.round:
                self.declined.add(src)
                if self.status == "awarded" and src == self.winner:
                    # Safe even if confirmed: a robot never holds a (job, round) it declined.
                    self._log.append(("declined", {"key": self.key, "round": self.round, "robot": src,
                                                   "reason": body.reason}))
                    self._award_next(tick)
        elif isinstance(body, Delivered):
            if src == self.winner and self.status in ("awarded", "delivered"):
                if self.status == "awarded":
                    self.status, self.beacon = "delivered", body.beacon
                    self._log.append(("delivered", {"key": self.key, "round": self.round, "robot": src,
                                                    "beacon": body.beacon}))
                out.append((src, Receipt(key=self.key, beacon=self.beacon)))

    def _timers(self, tick: int, out: list[Message]) -> None:
        pending = self.status == "awarded" and not self.confirmed
        if pending and tick >= self._heard + self.silence:
            self._log.append(("silent", {"key": self.key, "round": self.round, "robot": self.winner}))
            self._open(tick, "winner silent")
        if self.status == "open" and self._first_bid is not None and tick >= self._first_bid + self.window:
            self._award_next(tick)
        if self.status == "open" and self._first_bid is None and tick >= self._opened + self.give_up:
            self.status = "failed"
            self._log.append(("failed", {"key": self.key, "round": self.round, "reason": "no bids"}))
        elif self.status in ("open", "awarded") and tick >= self._next:
            # The Job while open, the Award until answered (then, once confirmed, a slow ping).
            out.append(("*", self._job()) if self.status == "open" else (self.winner or "", self._award()))
            if self.confirmed:
                self._next = tick + self.silence  # a slow ping: see the module docstring
            else:
                self._next, self._wait = tick + self._wait, _backoff(self._wait, self.retry_max)

    def wake(self) -> int | None:
        """The next tick a timer of this auction falls due (None: it only waits for messages)."""
        if self.status == "open":
            due = [self._next]
            due.append(self._first_bid + self.window if self._first_bid is not None else self._opened + self.give_up)
            return min(due)
        if self.status == "awarded":
            return self._next if self.confirmed else min(self._next, self._heard + self.silence)
        return None


# --------------------------------------------------------------------------- bidder


@dataclass
class Target:
    """The job a robot holds: where to drop which beacon, for which auctioneer and round.

    ``confirmed``: the auctioneer confirmed the award; only then may the robot drop.
    """

    key: str
    auctioneer: str
    position: Vec
    spec: dict[str, Any]
    round: int
    confirmed: bool = False
    next: int = 0  # next repeat of the Accept while unconfirmed
    wait: int = RETRY
    heard: int = 0  # last tick an Award of this job came from its auctioneer


@dataclass
class _Report:
    beacon: str
    next: int
    wait: int


class Bidder:
    """A robot's side of the auctions: ``Bidder(capacity, me)``, ``capacity`` beacons carried.

    Call :meth:`step` every tick with the robot's ESTIMATED position ``(x, y)`` (None if it has
    none: it then does not bid) and the received ``(src, body)`` pairs; it returns
    ``(transmit, events)``. ``target`` is the job held (one at a time) or None (an unconfirmed
    one is given up after ``patience`` ticks without a word from its auctioneer); once
    ``target.confirmed`` and the robot stands at ``target.position``, the robot drops the
    beacon and calls :meth:`dropped`. A robot bids while it has a beacon to spare beyond the
    one its held job needs (capacity 0: never), at cost = distance from its estimate to the job,
    plus, when busy, the distance left to its target and from there to the job.
    """

    def __init__(self, capacity: int, me: str, *, retry: int = 2, retry_max: int = RETRY_MAX,
                 patience: int = PATIENCE) -> None:
        self.capacity = int(capacity)
        self.me = me
        self.retry, self.retry_max, self.patience = max(1, int(retry)), max(1, int(retry_max)), int(patience)
        self.target: Target | None = None
        self.declined: set[tuple[str, str, int]] = set()  # (auctioneer, key, round) never to take
        self.finished: set[tuple[str, str]] = set()  # (auctioneer, key) this robot delivered
        self.reports: dict[tuple[str, str], _Report] = {}  # delivered, no Receipt yet
        self.delivered = 0

    def spare(self) -> int:
        """Beacons carried beyond the one the held job needs."""
        return self.capacity - (1 if self.target is not None else 0)

    def cost(self, position: Vec, job: Vec) -> float:
        """Travel (m) to ``job`` from ``position``, after the held target if any."""
        if self.target is None:
            return math.dist(position, job)
        return math.dist(position, self.target.position) + math.dist(self.target.position, job)

    def _holds(self, src: str, key: str) -> bool:
        return self.target is not None and (self.target.auctioneer, self.target.key) == (src, key)

    def _release(self, why: str, events: EventList) -> None:
        assert self.target is not None
        events.append(("released", {"key": self.target.key, "auctioneer": self.target.auctioneer,
                                    "round": self.target.round, "reason": why}))
        self.target = None

    def _decline(self, src: str, body: Award, reason: str, out: list[Message], events: EventList) -> None:
        if (src, body.key, body.round) not in self.declined:
            events.append(("declined", {"key": body.key, "auctioneer": src, "round": body.round, "reason": reason}))
        self.declined.add((src, body.key, body.round))
        out.append((src, Decline(key=body.key, reason=reason, round=body.round)))

    def step(self, tick: int, position: Vec | None, received: list[Message]) -> tuple[list[Message], EventList]:
        """Handle this tick's auction messages and repeats: ``(transmit, events)``."""
        out: list[Message] = []
        events: EventList = []
        bid_for: set[tuple[str, str, int]] = set()  # one bid per job and tick, whatever the duplicates
        for src, body in received:
            if not isinstance(body, BODIES):
                continue
            if isinstance(body, Receipt):
                self.reports.pop((src, body.key), None)
            elif (src, body.key) in self.finished:
                continue  # stale news of a job this robot delivered
            elif isinstance(body, Job):
                self._on_job(tick, src, body, position, bid_for, out, events)
            elif isinstance(body, Award):
                self._on_award(tick, src, body, out, events)
            elif isinstance(body, Revoke) and self._holds(src, body.key):
                self._release(body.reason, events)
        self._repeats(tick, out, events)
        return out, events

    def _on_job(self, tick: int, src: str, job: Job, position: Vec | None, bid_for: set[tuple[str, str, int]],
                out: list[Message], events: EventList) -> None:
        if self._holds(src, job.key):
            assert self.target is not None
            if job.round <= self.target.round or self.target.confirmed:
                return  # our own job (a stale Job)
            self._release("reopened", events)  # a later round: our unconfirmed award is void
        if position is None or self.spare() <= 0 or (src, job.key, job.round) in bid_for:
            return
        if not all(math.isfinite(c) for c in position):
            return
        cost = self.cost(position, job.position)
        bid_for.add((src, job.key, job.round))
        out.append((src, Bid(key=job.key, cost=cost, round=job.round)))
        events.append(("bid", {"key": job.key, "auctioneer": src, "round": job.round, "cost": cost,
                               "job": list(job.position), "from": [float(position[0]), float(position[1])]}))

    def _on_award(self, tick: int, src: str, award: Award, out: list[Message], events: EventList) -> None:
        if award.robot != self.me:
            if self._holds(src, award.key) and not (self.target and self.target.confirmed):
                self._release("reassigned", events)
            return
        if (src, award.key, award.round) in self.declined:
            out.append((src, Decline(key=award.key, reason="declined", round=award.round)))
            return
        target = self.target
        if self._holds(src, award.key):
            assert target is not None
            if award.round < target.round:
                return  # stale
            target.heard = tick
            if award.round > target.round and not target.confirmed:
                target.round = award.round
            if award.confirmed and award.round == target.round and not target.confirmed:
                target.confirmed = True
                events.append(("confirmed", {"key": award.key, "auctioneer": src, "round": award.round}))
            elif not target.confirmed and (src, answer := Accept(key=award.key, round=target.round)) not in out:
                out.append((src, answer))  # once per tick, whatever the duplicates
                target.next = tick + target.wait  # this answer is the repeat
            return
        if award.confirmed:
            # Confirmed but not held (our hold was released meanwhile): give it back for good.
            self._decline(src, award, "not held", out, events)
        elif target is not None:
            self._decline(src, award, "busy", out, events)
        elif self.capacity <= 0:
            self._decline(src, award, "empty", out, events)
        else:
            self.target = Target(key=award.key, auctioneer=src, position=(float(award.position[0]), float(award.position[1])),
                                 spec=dict(award.spec), round=award.round, next=tick + self.retry,
                                 wait=_backoff(self.retry, self.retry_max), heard=tick)
            out.append((src, Accept(key=award.key, round=award.round)))
            events.append(("accepted", {"key": award.key, "auctioneer": src, "round": award.round,
                                        "target": list(self.target.position)}))

    def _repeats(self, tick: int, out: list[Message], events: EventList) -> None:
        target = self.target
        if target is not None and not target.confirmed and tick >= target.heard + self.patience:
            # Its auctioneer is gone or unreachable: give the award up, for good.
            self.declined.add((target.auctioneer, target.key, target.round))
            out.append((target.auctioneer, Decline(key=target.key, reason="timeout", round=target.round)))
            self._release("timeout", events)
        elif target is not None and not target.confirmed and tick >= target.next:
            out.append((target.auctioneer, Accept(key=target.key, round=target.round)))
            target.next, target.wait = tick + target.wait, _backoff(target.wait, self.retry_max)
        for (src, key), report in sorted(self.reports.items()):
            if tick >= report.next:
                out.append((src, Delivered(key=key, beacon=report.beacon)))
                report.next, report.wait = tick + report.wait, _backoff(report.wait, self.retry_max)

    def dropped(self, tick: int, beacon: str) -> list[Message]:
        """The held, confirmed job's beacon was dropped as agent ``beacon``: the Delivered to
        send (repeated by :meth:`step` until its Receipt); the robot is free again."""
        target = self.target
        if target is None or not target.confirmed:
            raise ValueError("dropped() needs a held, confirmed target")
        self.capacity -= 1
        self.delivered += 1
        self.target = None
        self.finished.add((target.auctioneer, target.key))
        self.reports[(target.auctioneer, target.key)] = _Report(beacon, tick + self.retry, _backoff(self.retry, self.retry_max))
        return [(target.auctioneer, Delivered(key=target.key, beacon=beacon))]
