"""A beacon that deploys beacons: design, agreement and claims over a lossy radio (Sec. 4.3.2, Figs. 29-30).

:class:`Designer` is one beacon's whole protocol as a pure state machine:
``step(tick, received, bearings) -> Output``. No clock, no I/O, no randomness: the same inputs
give the same outputs, so the runtime's lockstep makes a run exactly repeatable. The radio
bodies are :mod:`agents.deployment.messages`.

**Knowing the neighbours.** Every beacon broadcasts an ``Announce`` (believed position and
covariance, hops, its pending and recently resolved claims) when something about it changes,
then again after 1, 2, 4, ... ticks (``params.ANNOUNCE_REPEATS`` times), and at once when it
hears a beacon it did not know or one that says it ``need``\\ s neighbours.

**Tasks** (Fig. 29). Each edge (A, B) of a triangle (A, B, C) is a task ``"A|B|C"`` of A and B:
a new beacon on the far side of AB from C. The anchors' triangles are the Delaunay triangles of
their positions; a beacon D placed for ``A|B|C`` makes the tasks (A, D) opposite B and (D, B)
opposite A. The lower id of a task is its *leader*, the other its *partner*.

**One attempt.** The leader designs its candidate (``design.design_candidate``, Alg. 4 or 5,
from the beliefs it holds: the triplet's positions and covariances, every beacon and claim it
knows as taken) and starts the acknowledged consensus (``consensus.step``: every offer a radio
message); the partner designs its own candidate when the first offer arrives (or refuses:
no acceptable point) and answers. Both decide the same average, bit for bit.

**Claims: concurrent designs never crowd** (the part the thesis leaves out). Designs of
different pairs run at once; two could pick points closer than the separation. Before placing,
the leader broadcasts a ``Claim`` (point, exclusion radius, priority = (tick claimed, key)) and
needs an ``ok`` ``Vote`` from every beacon it knows within d_max + separation of the point — every
beacon that could lead or help a conflicting design. A voter says no if it knows a beacon, or
a stronger pending claim, within the radius; it withholds its vote while a weaker conflicting
claim is pending (that one will be refused by the stronger claim's leader, so chains of waiting
end at the weakest claim: no deadlock); a claim whose leader fell silent past
``params.CLAIM_LEASE`` ticks may have been placed and counts as a beacon. A refused or
unanswered claim is withdrawn (``Release``), recorded with its reason, and retried later with
what the leader has learnt since. Only then does a beacon appear: at the point (``direct``) or
where a deployer robot really drops it (``carried``, :mod:`agents.deployment.auction`).

**Dying designers.** The partner never places, so a dead leader leaves no half-agreed beacon;
the partner records the task ``dropped`` after ``params.PARTNER_TIMEOUT`` silent ticks. A dead
partner stops the leader's consensus: the attempt times out and is retried, then dropped.

**Dead voters.** A voter that leaves ``params.SILENT_VOTER_CLAIMS`` claims in a row unanswered
is presumed dead (event ``presumed_dead``) and is no longer asked: without this, one killed
beacon blocked every claim near it, and the growth stopped. It stays in the taken set (its body
is still there), and anything heard from it makes it a voter again.

**Repair.** A task with no acceptable point whose neighbourhood (the sample points within
2 d_max of both designers, on the variance map of the beacons the leader knows) still has holes
is retried with the exclusion radius shrunk by ``repair_shrink`` (down to ``repair_floor`` of it),
keeping the point only if it reaches a hole — the library's repair (``growth``), made local.

**A new beacon** knows where it was meant to be (``designed``) and localizes itself with ToTal
from the best triplet (smallest predicted variance at that point) of the OLDER beacons it has
heard and measured within ``self_range``, carrying the first-order covariance with its
neighbours' covariances included (``localization.total_covariance``); hops = 1 + the triplet's
largest. It localizes again when a clearly better triplet of older beacons appears
(``params.RELOCALIZE``). ``localize = "all"`` then re-solves from every older beacon in view
(``refine.refine_step``); ``refine`` runs the cooperative refinement (:meth:`Designer._refine`).
Only older beacons: no two beacons ever localize from each other.

**Carried placement** auctions the job (:mod:`agents.deployment.auction`); the placement counts
once the new beacon announces itself (a drop outside the mission is refused by the world: the
claim is then withdrawn). The claim protects the agreed point; the beacon stands where the
robot really dropped it, so in truth two carried beacons can be closer than the radius by the
robots' localization errors.

Everything the beacon decided is an event ``(kind, data)`` with the inputs it decided from, so
a recording verifies offline (``recordings.deployment``): ``localized``, ``refined``,
``design``, ``decided``, ``claim``, ``withdrawn``, ``placed``, ``failed``, ``dropped``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np

from beaconswarm.agents.scenario.ids import spawned_id
from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment import consensus as cons
from beaconswarm.agents.deployment import refine as rf
from beaconswarm.agents.deployment.auction import Auctioneer
from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment.design import design_candidate
from beaconswarm.agents.deployment.messages import Announce, Claim, ClaimInfo, Offer, Refuse, Release, Vote
from beaconswarm.agents.deployment.quality import point_variance
from beaconswarm.agents.localization import total, total_covariance


def task_key(p: str, q: str, third: str) -> str:
    """The task of designers ``p``, ``q`` (any order) opposite ``third``: ``"lo|hi|third"``."""
    lo, hi = (p, q) if p < q else (q, p)
    return f"{lo}|{hi}|{third}"


def split_task(key: str) -> tuple[str, str, str]:
    """``(A, B, C)`` of a task key (A < B the designers, C the third)."""
    a, b, c = key.split("|")
    return a, b, c


def claim_key(task: str, attempt: int) -> str:
    return f"{task}#{attempt}"


def claim_task(key: str) -> tuple[str, int]:
    task, _, attempt = key.rpartition("#")
    return task, int(attempt)


def _vec(v) -> list[float]:
    return [float(c) for c in np.asarray(v, dtype=float).ravel()]


@dataclass(frozen=True)
class Settings:
    """What every designer of a run shares: the mission and the ``[deployment]`` parameters."""

    polygon: np.ndarray
    d_max: float = P.D_MAX
    bearing_var: float = P.BEARING_VAR
    separation: float = P.SEPARATION
    self_range: float = P.SELF_RANGE
    algorithm: int = 5
    repair_shrink: float = P.REPAIR_SHRINK
    repair_floor: float = P.REPAIR_FLOOR
    per_side: int = P.GRID_POINTS
    placement: str = "direct"
    refine: bool = False
    localize: str = "triplet"  # "triplet": ToTal on the best triplet (thesis); "all": every older beacon in view


@dataclass
class Known:
    """What a beacon knows of another: its last announcement."""

    position: np.ndarray | None = None
    covariance: np.ndarray | None = None
    hops: int = 0
    designed: np.ndarray | None = None
    round: int = 0
    bearings: dict[str, float] = field(default_factory=dict)
    heard: bool = False  # it announced itself (else only others spoke of it: it may never have joined)
    born: int = 0
    relative: np.ndarray | None = None  # refine: covariance in the anchors' frame

    def where(self) -> np.ndarray | None:
        """Its believed position, else where it was meant to be."""
        return self.position if self.position is not None else self.designed

    def points(self) -> list[np.ndarray]:
        """Where it may stand: its belief and its designed point (a direct placement's truth)."""
        return [p for p in (self.position, self.designed) if p is not None]


@dataclass
class KnownClaim:
    """A claim this beacon has heard of (or leads)."""

    info: ClaimInfo
    leader: str
    last: int  # tick last heard of
    status: str = "pending"  # "pending" | "placed" | "withdrawn"

    def stronger_than(self, other: ClaimInfo) -> bool:
        return (self.info.tick, self.info.key) < (other.tick, other.key)


@dataclass
class Task:
    """One task as its leader or partner sees it."""

    key: str
    partner: str
    third: str
    leader: bool
    separation: float
    attempt: int = 0
    status: str = "wait"  # leader: wait | agree | claim | place | done | dropped; partner: wait | agree | done | dropped
    repair: bool = False
    failures: int = 0
    retry_at: int = 0
    started: int = 0
    agreement: cons.Agreement | None = None
    refused: str = ""
    decided_at: int | None = None
    claim: ClaimInfo | None = None
    voters: tuple[str, ...] = ()
    votes: dict[str, bool] = field(default_factory=dict)
    heard: int = 0  # partner: tick the leader was last heard of on this task
    rule: str = "average"  # the attempt's agreement rule (consensus): "lower" after a crowded average
    placement: Any = None  # carried: the auction
    delivered: int | None = None  # carried: tick the robot reported the drop


@dataclass
class Output:
    """What one step produces: radio messages, events, new beacons, a timer."""

    transmit: list[tuple[str, Any]] = field(default_factory=list)
    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    spawn: list[dict[str, Any]] = field(default_factory=list)
    wake: int | None = None
    moved: bool = False  # the beacon's belief changed (publish its state)


class Designer:
    """One beacon's deployment protocol (module doc). ``anchor``: known position ``position`` with
    covariance ``covariance``; else a new beacon placed for claim ``claim`` of task ``origin``,
    meant to stand at ``designed``. ``anchors``: every anchor's id and position (the scenario's),
    for the first tasks."""

    def __init__(self, me: str, settings: Settings, *, anchor: bool, position=None, covariance=None,
                 designed=None, origin: tuple[str, ...] = (), claim: str = "",
                 anchors: dict[str, tuple[float, float]] | None = None) -> None:
        self.me = me
        self.s = settings
        self.anchor = anchor
        self.position = None if position is None else np.asarray(position, dtype=float).reshape(2)
        self.covariance = None if covariance is None else np.asarray(covariance, dtype=float).reshape(2, 2)
        self.designed = np.asarray(designed if designed is not None else position, dtype=float).reshape(2)
        self.hops = 0
        self.round = 0
        self.triplet: tuple[str, ...] = ()
        self.origin = tuple(origin)
        self.claim = claim
        self.known: dict[str, Known] = {}
        self.claims: dict[str, KnownClaim] = {}
        self.tasks: dict[str, Task] = {}
        self.bearings: dict[str, float] = {}
        self.votes_given: dict[str, Vote] = {}
        self.vote_due: dict[str, str] = {}  # claim key -> leader, votes to send or withheld
        self.resolved: list[tuple[str, str]] = []  # own claims, most recent last
        self.closed: list[tuple[str, int]] = []  # attempts it led that ended without a claim
        self.spawned = 0
        self.failures = 0  # numerics that failed and were skipped
        self.changed = True  # announce at the next step
        self.announce_at: int | None = 0
        self.repeats = 0
        self.asks = 0
        self.respond = False
        self.started = False
        self.born = 0
        self.heard_new = False
        self.upstream_moved = False
        self.relative: np.ndarray | None = None  # refine: covariance in the anchors' frame
        self.anchor_ids = tuple(sorted(anchors)) if anchors else (me,)
        self.anchor_means = {a: np.asarray(p, dtype=float) for a, p in (anchors or {me: tuple(self.designed)}).items()}
        self.placed_as: dict[str, str] = {}  # claim key -> the beacon placed for it
        self.auctions: dict[str, Any] = {}  # claim key -> its Auctioneer (carried placement)
        self.wanting: dict[str, int] = {}  # beacon -> times asked for (``Announce.want``)
        self.want_at = 0
        self.needed: set[str] = set()  # beacons a task asked for in this step
        self.unanswered: dict[str, int] = {}  # voter -> claims in a row it left unanswered
        self._sample: np.ndarray | None = None
        if anchor:
            for task in _anchor_tasks(me, anchors or {me: tuple(self.designed)}):
                self._add_task(task)
        elif len(self.origin) == 3:
            a, b, _ = self.origin
            self._add_task(task_key(a, me, b))
            self._add_task(task_key(me, b, a))

    # ------------------------------------------------------------------ helpers

    @property
    def localized(self) -> bool:
        return self.position is not None

    def _add_task(self, key: str) -> None:
        if key in self.tasks:
            return
        a, b, c = split_task(key)
        if self.me not in (a, b):
            return
        partner = b if self.me == a else a
        self.tasks[key] = Task(key, partner, c, leader=self.me == a, separation=self.s.separation)

    def _learn_placed(self, beacon: str, origin: tuple[str, ...], where=None) -> None:
        """``beacon`` was placed for task ``origin`` = (A, B, C): the tasks it opens."""
        if len(origin) != 3:
            return
        a, b, c = origin
        done = self.tasks.get(task_key(a, b, c))
        if done is not None and done.status not in ("done", "place"):
            done.status = "done"  # a leader placing by robot records the placement itself (_placing)
        if self.me == a:
            self._add_task(task_key(a, beacon, b))
        elif self.me == b:
            self._add_task(task_key(beacon, b, a))
        k = self.known.setdefault(beacon, Known())
        if k.designed is None and where is not None:
            k.designed = np.asarray(where, dtype=float).reshape(2)

    def _taken(self, skip: str = "") -> np.ndarray:
        """Every point a new beacon must keep away from: beacons known (and self), live claims."""
        pts = [p for p in (self.position, self.designed) if p is not None]
        pts += [p for _, k in sorted(self.known.items()) for p in k.points()]
        pts += [np.asarray(c.info.position) for key, c in sorted(self.claims.items())
                if key != skip and c.status != "withdrawn"]
        return np.asarray(pts, dtype=float).reshape(-1, 2)

    def _triplet(self, task: Task, tick: int | None = None):
        """The triplet's beliefs ``((3, 2), (3, 2, 2))``, or None; with ``tick``, ask (``want``)
        for the beacons it lacks."""
        p, t = self.known.get(task.partner), self.known.get(task.third)
        if not self.localized or p is None or t is None or p.position is None or t.position is None:
            if tick is not None:
                for b, k in ((task.partner, p), (task.third, t)):
                    if k is None or k.position is None:
                        self.wanting.setdefault(b, 0)
                        self.needed.add(b)
            return None
        pos = np.stack([self.position, p.position, t.position])
        cov = np.stack([self.covariance, p.covariance, t.covariance])
        return pos, cov

    def _design(self, task: Task, separation: float, tick: int, out: Output):
        """The designer's candidate for ``task`` at its current attempt (recorded), or None."""
        inputs = self._triplet(task)
        if inputs is None:
            return None, False
        pos, cov = inputs
        taken = self._taken()
        d = design_candidate(pos, cov, taken, self.s.polygon, self.s.d_max, self.s.bearing_var, separation, self.s.algorithm)
        out.events.append(("design", {
            "task": task.key, "attempt": task.attempt, "partner": task.partner, "third": task.third,
            "triplet": pos.tolist(), "covariances": cov.reshape(3, 4).tolist(), "taken": taken.tolist(),
            "separation": separation, "algorithm": self.s.algorithm, "d_max": self.s.d_max,
            "bearing_var": self.s.bearing_var,
            "candidate": None if d.position is None else _vec(d.position),
            "objective": float(d.objective) if math.isfinite(d.objective) else None,
        }))
        return d.position, True

    # ------------------------------------------------------------------ the step

    def step(self, tick: int, received: list[tuple[str, Any]], bearings: dict[str, float] | None = None,
             placement_inbox: dict[str, list[tuple[str, Any]]] | None = None) -> Output:
        """One tick: ``received`` = (src, body) in canonical order; ``bearings``: this tick's
        readings (beacon id -> world-frame angle), if any. ``placement_inbox``: carried-placement
        messages per claim key (the auction's)."""
        out = Output()
        if bearings:
            for beacon, angle in bearings.items():
                self.bearings.setdefault(beacon, float(angle))
        if not self.started:
            self.started, self.born = True, tick
            if self.anchor:
                self._event_localized(out, [])
        offers: dict[str, list[tuple[str, Offer]]] = {}
        refuses: dict[str, list[Refuse]] = {}
        votes: dict[str, list[tuple[str, Vote]]] = {}
        for src, body in received:
            self.unanswered.pop(src, None)  # heard: alive, a voter again
            if isinstance(body, Announce):
                self._hear_announce(src, body, tick)
            elif isinstance(body, Offer):
                offers.setdefault(body.task, []).append((src, body))
            elif isinstance(body, Refuse):
                refuses.setdefault(body.task, []).append(body)
            elif isinstance(body, Claim):
                self._note_claim(body.info, src, tick)
                if self.me in body.voters:
                    self.vote_due[body.info.key] = src
                mine = self.tasks.get(claim_task(body.info.key)[0])
                if mine is not None and not mine.leader:
                    mine.heard = tick  # the leader is alive: a partner does not give up on it
            elif isinstance(body, Vote):
                votes.setdefault(body.key, []).append((src, body))
            elif isinstance(body, Release):
                self._resolve(body.key, body.outcome, body.beacon, tick)
        for b in [b for b, k in self.known.items() if b in self.wanting and k.position is not None]:
            del self.wanting[b]
        if not self.anchor and (not self.localized or (self.heard_new and self.round == 0)):
            self._localize(out)
        self.heard_new = False
        if self.s.refine and self.localized and (self.upstream_moved or self.round == 0):
            self._refine(out)
        self.upstream_moved = False
        for key in sorted(offers):
            if not (key in self.tasks and self.tasks[key].leader):
                self._as_partner(key, offers[key], tick, out)
        for key in sorted(self.tasks):
            task = self.tasks[key]
            if task.leader:
                self._lead(task, tick, offers.get(key, []), refuses.get(key, []), votes, placement_inbox or {}, out)
            else:
                if key not in offers and task.status == "agree" and task.agreement is not None and not task.agreement.done:
                    self._consensus(task, [], tick, out)  # repeat until both facts hold (consensus)
                self._partner_timeout(task, tick, refuses.get(key, []), out)
        for key, inbox in sorted((placement_inbox or {}).items()):
            auction = self.auctions.get(key)
            if auction is not None and auction.status in ("delivered", "failed") or (
                    auction is not None and self.claims.get(key) is not None and self.claims[key].status != "pending"):
                # a finished auction still answers: receipts for repeated reports, revokes
                transmit, _ = auction.step(tick, inbox)
                out.transmit.extend(transmit)
                out.events.extend(auction.events)
        # ask only for what a task still waits for (a finished task's wants lapse)
        self.wanting = {b: n for b, n in self.wanting.items() if b in self.needed}
        self.needed = set()
        self._vote(tick, out)
        self._announce(tick, out)
        out.wake = self._next_wake(tick)
        return out

    # ------------------------------------------------------------------ hearing

    def _hear_announce(self, src: str, a: Announce, tick: int) -> None:
        new = src not in self.known
        k = self.known.setdefault(src, Known())
        k.heard = True
        k.born = a.born
        if a.position is not None and a.covariance is not None:
            if k.position is None:
                self.heard_new = True  # a new localized neighbour: maybe a better triplet
            k.position = np.asarray(a.position, dtype=float)
            k.covariance = np.asarray(a.covariance, dtype=float).reshape(2, 2)
            k.round = a.round
        k.hops = a.hops
        if a.designed is not None:
            k.designed = np.asarray(a.designed, dtype=float)
        if a.bearings:
            k.bearings = {b: float(angle) for b, angle in a.bearings}
        if a.relative is not None:
            moved = k.relative is None or k.round != a.round
            k.relative = np.asarray(a.relative, dtype=float).reshape(2, 2)
            if moved and (a.born, src) < (self.born, self.me):
                self.upstream_moved = True  # refine: an older neighbour has a new estimate
        if new or a.need or self.me in a.want:
            self.respond = True
        if a.claim:
            self._resolve(a.claim, "placed", src, tick)
        if a.origin:
            self._learn_placed(src, a.origin)
        for info in a.claims:
            self._note_claim(info, src, tick)
        for key, outcome in a.resolved:
            self._resolve(key, outcome, "", tick)
        for task_id, attempt in a.closed:
            mine = self.tasks.get(task_id)
            if mine is not None and not mine.leader and mine.attempt == attempt and mine.status == "agree":
                mine.status = "done"

    def _note_claim(self, info: ClaimInfo, leader: str, tick: int) -> None:
        c = self.claims.get(info.key)
        if c is None:
            self.claims[info.key] = KnownClaim(info, leader, tick)
        else:
            c.last = max(c.last, tick)

    def _resolve(self, key: str, outcome: str, beacon: str, tick: int) -> None:
        if outcome == "placed" and beacon:
            self.placed_as.setdefault(key, beacon)
        c = self.claims.get(key)
        if c is not None:
            if c.status == "pending":
                c.status = outcome
            where = c.info.position
        else:
            where = None
        self.vote_due.pop(key, None)
        mine = self.tasks.get(claim_task(key)[0])
        if mine is not None and not mine.leader:
            mine.heard = max(mine.heard, tick)
        if outcome == "placed" and beacon:
            task, _ = claim_task(key)
            self._learn_placed(beacon, split_task(task), where)

    # ------------------------------------------------------------------ localization

    def _event_localized(self, out: Output, triplet: list[str]) -> None:
        assert self.position is not None and self.covariance is not None
        out.events.append(("localized", {
            "position": _vec(self.position), "covariance": _vec(self.covariance), "hops": self.hops,
            "triplet": triplet, "anchor": self.anchor, "round": 0,
            "method": "prior" if self.anchor else self.s.localize,
        }))
        out.moved = True
        self.changed = True

    def _localize(self, out: Output) -> None:
        """ToTal from the best triplet of heard-and-measured beacons within self_range (module doc)."""
        # Only beacons older than itself (joined earlier; ties by id), as the library's growth
        # uses the beacons already there: no two beacons ever localize from each other (a loop
        # would feed a covariance back into itself and shrink it without a measurement).
        me = (self.born, self.me)
        ids = sorted(b for b, k in self.known.items()
                     if k.position is not None and b in self.bearings and (k.born, b) < me
                     and np.linalg.norm(k.position - self.designed) <= self.s.self_range)
        if len(ids) < 3:
            return
        beliefs = np.stack([self.known[b].position for b in ids])
        covs = np.stack([self.known[b].covariance for b in ids])
        v, tri = point_variance(self.designed[None], beliefs, covs, self.s.bearing_var, self.s.self_range, return_triplet=True)
        if not np.isfinite(v[0]):
            return
        t = tri[0]
        if self.localized and not v[0] < P.RELOCALIZE * float(0.5 * np.trace(self.covariance)):
            return  # keep the fix it has: nothing clearly better in view
        angles = np.array([self.bearings[ids[i]] for i in t])
        with np.errstate(all="ignore"):
            position = total(beliefs[t], angles).position
            cov = total_covariance(beliefs[t], angles, covs[t], self.s.bearing_var)[:2, :2]
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(cov))):
            self.failures += 1  # a singular fix: wait for more neighbours
            return
        if self.s.localize == "all":
            # every older beacon in view, each bearing once, from the ToTal fix (refine_step)
            with np.errstate(all="ignore"):
                r = rf.refine_step(position, None, {b: (self.known[b].position, self.known[b].covariance) for b in ids},
                                {b: self.bearings[b] for b in ids}, {}, self.s.bearing_var)
            if r is not None and np.all(np.isfinite(r.position)) and np.all(np.isfinite(r.covariance)):
                position, cov = r.position, r.covariance
            else:
                self.failures += 1  # keep the triplet's fix
        self.position = np.asarray(position, dtype=float).reshape(2)
        self.covariance = 0.5 * (cov + cov.T)
        self.triplet = tuple(ids[i] for i in t)
        self.hops = 1 + max(self.known[b].hops for b in self.triplet)
        self._event_localized(out, list(self.triplet))

    def _refine(self, out: Output) -> None:
        """Cooperative refinement (``agents.deployment.refine``): anchors solve their triangle
        jointly once they hold each other's bearings; every other beacon re-solves its position
        from all its older neighbours' estimates and the bearings both ways, whenever one of
        those moves. The covariance it announces adds the anchors' frame (``frame_covariance``)."""
        if self.anchor:
            if self.round > 0:
                return
            ids = self.anchor_ids
            bearings = {}
            for i, a in enumerate(ids):
                seen = self.bearings if a == self.me else self.known.get(a, Known()).bearings
                for j, b in enumerate(ids):
                    if i != j and b in seen:
                        bearings[(i, j)] = seen[b]
            if len(bearings) < len(ids) * (len(ids) - 1):
                return  # not every anchor's bearings yet: its announcements will come
            covs = [self.covariance if a == self.me else self.known[a].covariance for a in ids]
            if any(c is None for c in covs):
                return
            try:
                x, rel = rf.refine_anchors(np.stack([self.anchor_means[a] for a in ids]), np.stack(covs), bearings, self.s.bearing_var)
            except np.linalg.LinAlgError:
                self.failures += 1
                return
            i = ids.index(self.me)
            self._refined(out, x[i], rel[i], x, np.stack(covs))
            return
        older = {b: (k.position, k.relative if k.relative is not None else k.covariance)
                 for b, k in sorted(self.known.items())
                 if k.position is not None and (k.born, b) < (self.born, self.me) and b in self.bearings
                 and np.linalg.norm(k.position - self.position) <= self.s.self_range}
        if not older:
            return
        bearings_in = {b: self.known[b].bearings[self.me] for b in older if self.me in self.known[b].bearings}
        with np.errstate(all="ignore"):
            r = rf.refine_step(self.position, None, older, {b: self.bearings[b] for b in older}, bearings_in, self.s.bearing_var)
        if r is None or not (np.all(np.isfinite(r.position)) and np.all(np.isfinite(r.covariance))):
            self.failures += 1  # skipped and counted: the fix it has stays
            return
        if self.round > 0 and float(np.linalg.norm(r.position - self.position)) <= P.REFINE_TOL:
            return
        anchors = [a for a in self.anchor_ids if a in self.known and self.known[a].position is not None]
        if len(anchors) == len(self.anchor_ids):
            means = np.stack([self.known[a].position for a in anchors])
            covs = np.stack([self.known[a].covariance for a in anchors])
        else:  # the anchors' frame as the scenario states it
            means = np.stack([self.anchor_means[a] for a in self.anchor_ids])
            covs = np.stack([self.covariance] * len(self.anchor_ids))
        self._refined(out, r.position, r.covariance, means, covs)

    def _refined(self, out: Output, position, relative, anchor_means, anchor_covs) -> None:
        if self.anchor:
            # the anchors' own prior spread is the frame: announce it as the world covariance
            covariance = np.asarray(self.covariance)
        else:
            covariance = relative + rf.frame_covariance(np.asarray(position)[None], anchor_means, anchor_covs)[0]
        self.position = np.asarray(position, dtype=float).reshape(2)
        self.relative = 0.5 * (relative + relative.T)
        self.covariance = 0.5 * (covariance + covariance.T)
        self.round += 1
        out.events.append(("refined", {
            "position": _vec(self.position), "covariance": _vec(self.covariance), "hops": self.hops,
            "triplet": list(self.triplet), "anchor": self.anchor, "round": self.round,
            "relative": _vec(self.relative),
        }))
        out.moved = True
        self.changed = True

    # ------------------------------------------------------------------ partner side

    def _as_partner(self, key: str, offers: list[tuple[str, Offer]], tick: int, out: Output) -> None:
        task = self.tasks.get(key)
        if task is None:
            a, b, _ = split_task(key)
            if self.me != b:
                return
            self._add_task(key)
            task = self.tasks[key]
        if task.leader:
            return  # offers for a task this beacon leads are the partner's answers: see _lead
        task.heard = tick
        newest = max(o.attempt for _, o in offers)
        if newest > task.attempt:
            if self._triplet(task, tick) is None:
                return  # cannot design yet (it asks for what it lacks): the leader repeats its offer
            task.attempt = newest
            task.status, task.refused, task.agreement, task.decided_at = "agree", "", None, None
            first = next(o for _, o in offers if o.attempt == newest)
            task.separation, task.rule = first.separation, first.rule
            candidate, _ = self._design(task, task.separation, tick, out)
            if candidate is None:
                task.refused = "no acceptable point"
            else:
                task.agreement = cons.start(self.me, task.partner, candidate, task.rule)
                task.started = tick
        current = [(src, o) for src, o in offers if o.attempt == task.attempt]
        if not current:
            return
        if task.refused:
            out.transmit.append((task.partner, Refuse(task.key, task.attempt, task.refused)))
            return
        self._consensus(task, current, tick, out)

    def _consensus(self, task: Task, offers: list[tuple[str, Offer]], tick: int, out: Output) -> None:
        assert task.agreement is not None
        inbox = [cons.Offer(src, self.me, o.value, o.have_yours, o.know_you_have_mine) for src, o in offers]
        task.agreement, sent = cons.step(task.agreement, inbox)
        for o in sent:
            out.transmit.append((task.partner, Offer(task.key, task.attempt, task.separation,
                                                     (float(o.value[0]), float(o.value[1])), o.have_yours, o.know_you_have_mine, task.rule)))
        a = task.agreement
        if a.decided is not None and task.decided_at is None:
            task.decided_at = tick
            out.events.append(("decided", {
                "task": task.key, "attempt": task.attempt, "partner": task.partner, "value": list(a.decided),
                "own": list(a.value), "peer": list(a.peer_value), "rule": a.rule, "rounds": tick - task.started + 1,
            }))

    def _partner_timeout(self, task: Task, tick: int, refuses: list[Refuse], out: Output) -> None:
        """A partner waits for the outcome of its agreement (a claim, its release, the placed
        beacon, or the leader closing the attempt); a leader silent that long has died or been
        cut off: the task is dropped (recorded), never half-placed."""
        if task.status != "agree":
            return
        if any(r.attempt == task.attempt for r in refuses):
            task.status = "done"  # the leader closed this attempt (its own "failed" says why)
        elif tick - task.heard > P.PARTNER_TIMEOUT:
            task.status = "dropped"
            when = "after" if task.agreement is not None and task.agreement.done else "during"
            out.events.append(("dropped", {"task": task.key, "reason": f"leader {task.partner} silent for {P.PARTNER_TIMEOUT} ticks {when} the agreement"}))

    # ------------------------------------------------------------------ leader side

    def _lead(self, task: Task, tick: int, offers: list[tuple[str, Offer]], refuses: list[Refuse],
              votes: dict[str, list[tuple[str, Vote]]], placement_inbox: dict[str, list[tuple[str, Any]]],
              out: Output) -> None:
        current = [(src, o) for src, o in offers if o.attempt == task.attempt and src == task.partner]
        if task.status in ("done", "dropped"):
            if current and task.agreement is not None:
                self._consensus(task, current, tick, out)  # a finished node still answers its peer
            return
        if task.status == "wait":
            if tick < task.retry_at or self._triplet(task, tick) is None:
                return
            if task.repair and not len(self._holes(task)):
                self._finish(task, "repair: the holes near it are covered now", out)
                return
            task.attempt += 1
            task.agreement, task.decided_at, task.claim, task.votes = None, None, None, {}
            candidate, _ = self._design(task, task.separation, tick, out)
            if candidate is None:
                self._blocked(task, "no acceptable point", tick, out)
                return
            task.agreement = cons.start(self.me, task.partner, candidate, task.rule)
            task.status, task.started = "agree", tick
            current = []
        if task.status == "agree":
            refused = [r for r in refuses if r.attempt == task.attempt]
            if refused:
                self._blocked(task, f"partner {task.partner}: {refused[0].reason}", tick, out)
                return
            if tick - task.started > P.AGREE_TICKS:
                self._retry(task, f"no agreement with {task.partner} within {P.AGREE_TICKS} ticks", tick, out)
                return
        if task.agreement is not None and (current or not task.agreement.done):
            self._consensus(task, current, tick, out)
        if task.status == "agree" and task.agreement is not None and task.agreement.decided is not None:
            self._agreed(task, np.asarray(task.agreement.decided), tick, out)
        if task.status == "claim":
            self._claiming(task, tick, votes.get(claim_key(task.key, task.attempt), []), out)
        if task.status == "place":
            self._placing(task, tick, placement_inbox.get(claim_key(task.key, task.attempt), []), out)

    def _agreed(self, task: Task, point: np.ndarray, tick: int, out: Output) -> None:
        """Decided: check the point still makes sense, then claim it."""
        if not poly_.contains(self.s.polygon, point[None])[0]:
            self._finish(task, "the agreed point is outside the mission", out)
            return
        if task.repair:
            holes = self._holes(task)
            if not len(holes) or not np.any(np.linalg.norm(holes - point, axis=1) <= self.s.d_max):
                self._finish(task, "repair: the agreed point reaches no hole", out)
                return
        if not self._localizable(point):
            self._finish(task, "the agreed point sees fewer than 3 usable beacons", out)
            return
        key = claim_key(task.key, task.attempt)
        info = ClaimInfo(key, (float(point[0]), float(point[1])), float(task.separation), tick)
        verdict, reason, crowded = self._judge(info, self.me, tick)
        if verdict == "no" and crowded and task.rule == "average":
            # The average of two clear candidates can land next to a beacon: agree again, on
            # the leader's candidate, at once (no claim was made: nothing to release).
            out.events.append(("failed", {"task": task.key, "attempt": task.attempt, "reason": f"agreed average crowds: {reason}"}))
            task.rule, task.status, task.retry_at = "lower", "wait", tick + 1
            self._close(task, "agreed average crowds a beacon", out)
            return
        task.claim = info
        reach = self.s.d_max + task.separation
        # Only beacons heard from vote: one known only from a release may never have joined (its
        # drop refused); it keeps its place in the taken set all the same.
        # One presumed dead (module doc) is not asked.
        task.voters = tuple(sorted(b for b, k in self.known.items()
                                   if k.heard and k.where() is not None and np.linalg.norm(k.where() - point) <= reach
                                   and self.unanswered.get(b, 0) < P.SILENT_VOTER_CLAIMS))
        task.votes = {}
        task.status, task.started = "claim", tick
        self.claims[key] = KnownClaim(task.claim, self.me, tick)
        self.changed = True
        out.events.append(("claim", {"key": key, "task": task.key, "attempt": task.attempt, "position": _vec(point),
                                     "separation": task.separation, "voters": list(task.voters)}))

    def _claiming(self, task: Task, tick: int, votes: list[tuple[str, Vote]], out: Output) -> None:
        info = task.claim
        assert info is not None
        for src, vote in votes:
            if src in task.voters and src not in task.votes:
                if not vote.ok:
                    self._withdraw(task, f"{src} votes no: {vote.reason}", tick, out, vote.crowded)
                    return
                task.votes[src] = True
        verdict, reason, crowded = self._judge(info, self.me, tick)
        if verdict == "no":
            self._withdraw(task, reason, tick, out, crowded)
            return
        missing = [v for v in task.voters if v not in task.votes]
        if not missing:
            self._place(task, tick, out)
            return
        if tick - task.started > P.CLAIM_TICKS:
            for voter in missing:
                self.unanswered[voter] = self.unanswered.get(voter, 0) + 1
                if self.unanswered[voter] == P.SILENT_VOTER_CLAIMS:
                    out.events.append(("presumed_dead", {"beacon": voter, "claims": P.SILENT_VOTER_CLAIMS, "task": task.key}))
            self._withdraw(task, f"no vote within {P.CLAIM_TICKS} ticks from {', '.join(missing)}", tick, out)
            return
        out.transmit.append(("*", Claim(info, tuple(missing))))

    def _place(self, task: Task, tick: int, out: Output) -> None:
        info = task.claim
        assert info is not None
        a, b, c = split_task(task.key)
        behaviour = {"kind": "designer", "origin": [a, b, c], "claim": info.key, "designed": list(info.position)}
        if self.s.placement == "direct":
            self.spawned += 1
            beacon = spawned_id(self.me, self.spawned)
            out.spawn.append({"position": list(info.position), "behaviour": behaviour})
            self._placed(task, beacon, "", tick, out)
        else:
            task.placement = self.auctions[info.key] = Auctioneer(info.key, info.position, {"behaviour": behaviour}, tick)
            task.delivered = None
            task.status, task.started = "place", tick
            self._placing(task, tick, [], out)

    def _placing(self, task: Task, tick: int, inbox: list[tuple[str, Any]], out: Output) -> None:
        auction = task.placement
        transmit, _ = auction.step(tick, inbox)
        out.transmit.extend(transmit)
        out.events.extend(auction.events)
        key = claim_key(task.key, task.attempt)
        if key in self.placed_as:
            # Placed once the new beacon itself announces: a robot's report alone is not enough
            # (a drop outside the mission is refused by the world, and no beacon ever joins).
            self._placed(task, self.placed_as[key], auction.winner or "", tick, out)
        elif auction.status == "delivered":
            if task.delivered is None:
                task.delivered = tick
            elif tick - task.delivered > P.DELIVERY_TICKS:
                self._withdraw(task, f"{auction.beacon}, reported dropped by {auction.winner}, never announced itself", tick, out)
        elif auction.status == "failed":
            self._withdraw(task, "no deployer delivered the beacon", tick, out)
        elif tick - task.started >= P.CLAIM_RENEW and task.claim is not None:
            task.started = tick
            out.transmit.append(("*", Claim(task.claim, ())))  # keep the claim alive while a robot drives

    def _placed(self, task: Task, beacon: str, robot: str, tick: int, out: Output) -> None:
        info = task.claim
        assert info is not None
        out.events.append(("placed", {
            "key": info.key, "task": task.key, "attempt": task.attempt, "position": list(info.position),
            "beacon": beacon, "designers": list(split_task(task.key)[:2]), "placement": self.s.placement, "robot": robot,
        }))
        out.transmit.append(("*", Release(info.key, "placed", beacon)))
        self.claims[info.key].status = "placed"
        self.resolved.append((info.key, "placed"))
        task.status = "done"
        self.changed = True
        self._learn_placed(beacon, split_task(task.key), info.position)

    def _withdraw(self, task: Task, reason: str, tick: int, out: Output, crowded: bool = False) -> None:
        """Give the claim up (recorded, released); retry later — with the leader's own candidate
        if the agreed point crowded a beacon although both candidates kept clear of it."""
        info = task.claim
        assert info is not None
        if crowded:
            task.rule = "lower"
        out.events.append(("withdrawn", {"key": info.key, "task": task.key, "attempt": task.attempt, "reason": reason}))
        out.transmit.append(("*", Release(info.key, "withdrawn")))
        self.claims[info.key].status = "withdrawn"
        self.resolved.append((info.key, "withdrawn"))
        self.changed = True
        self._retry(task, reason, tick, out)

    def _retry(self, task: Task, reason: str, tick: int, out: Output) -> None:
        task.failures += 1
        if task.failures > P.MAX_ATTEMPTS:
            task.status = "dropped"
            out.events.append(("dropped", {"task": task.key, "reason": f"{task.failures - 1} attempts failed; last: {reason}"}))
            self._close(task, "dropped by the leader", out)
            return
        task.status = "wait"
        task.retry_at = tick + P.RETRY_TICKS * (1 << min(task.failures - 1, 4))

    def _finish(self, task: Task, reason: str, out: Output) -> None:
        task.status = "done"
        out.events.append(("failed", {"task": task.key, "attempt": task.attempt, "reason": reason}))
        self._close(task, reason, out)

    def _close(self, task: Task, reason: str, out: Output) -> None:
        """Tell the partner this attempt ends without a claim (it waits for an outcome)."""
        if task.agreement is not None:
            out.transmit.append((task.partner, Refuse(task.key, task.attempt, reason)))
            self.closed.append((task.key, task.attempt))  # and in its announcements, repeated
            self.changed = True

    def _blocked(self, task: Task, reason: str, tick: int, out: Output) -> None:
        """No acceptable point: repair near holes with a smaller exclusion radius, or finish."""
        out.events.append(("failed", {"task": task.key, "attempt": task.attempt, "reason": reason}))
        smaller = task.separation * self.s.repair_shrink
        if smaller >= self.s.repair_floor * self.s.separation * (1 - 1e-12) and len(self._holes(task)):
            task.separation, task.repair = smaller, True
            task.status, task.retry_at = "wait", tick + P.REPAIR_DELAY
        else:
            task.status = "done"

    # ------------------------------------------------------------------ local map

    def _points(self) -> np.ndarray:
        """The mission's sample points (the metric's), computed once."""
        if self._sample is None:
            self._sample = poly_.sample(self.s.polygon, self.s.per_side)
        return self._sample

    def _beacons(self) -> tuple[np.ndarray, np.ndarray]:
        ids = sorted(b for b, k in self.known.items() if k.position is not None)
        pos = [self.position] + [self.known[b].position for b in ids]
        cov = [self.covariance] + [self.known[b].covariance for b in ids]
        return np.stack(pos), np.stack(cov)

    def _holes(self, task: Task) -> np.ndarray:
        """Sample points within 2 d_max of both designers that no usable triplet covers."""
        partner = self.known.get(task.partner)
        if not self.localized or partner is None or partner.position is None:
            return np.zeros((0, 2))
        pts = self._points()
        near = (np.linalg.norm(pts - self.position, axis=1) <= 2 * self.s.d_max) & (
            np.linalg.norm(pts - partner.position, axis=1) <= 2 * self.s.d_max)
        pts = pts[near]
        if not len(pts):
            return pts
        pos, cov = self._beacons()
        # Beliefs are off by centimetres: a point barely within d_max of a believed position may
        # be beyond it in truth. The local map counts a point covered with a margin to spare.
        with np.errstate(all="ignore"):
            v = point_variance(pts, pos, cov, self.s.bearing_var, self.s.d_max - P.HOLE_MARGIN)
        return pts[~np.isfinite(v)]

    def _localizable(self, point: np.ndarray) -> bool:
        pos, cov = self._beacons()
        with np.errstate(all="ignore"):
            v = point_variance(point[None], pos, cov, self.s.bearing_var, self.s.self_range)
        return bool(np.isfinite(v[0]))

    # ------------------------------------------------------------------ voting

    def _judge(self, info: ClaimInfo, leader: str, tick: int) -> tuple[str, str, bool]:
        """``("ok" | "no" | "wait", reason, crowded)`` for a claim, from what this beacon knows
        (module doc); ``crowded``: refused because of a beacon, not of a pending claim."""
        point = np.asarray(info.position)
        mine = Known(self.position, designed=self.designed)
        for b, k in [*sorted(self.known.items()), (self.me, mine)]:
            for w in k.points():
                d = float(np.linalg.norm(w - point))
                if d < info.separation:
                    return "no", f"beacon {b} is {d:.4f} m from it", True
        wait = ""
        for key, c in sorted(self.claims.items()):
            if key == info.key or c.status == "withdrawn":
                continue
            d = float(np.linalg.norm(np.asarray(c.info.position) - point))
            # a placed claim is a beacon: keep this claim's own radius from it; two pending
            # claims keep the smaller one's (a repair claim may come closer, as its design did)
            if d >= (info.separation if c.status == "placed" else min(c.info.separation, info.separation)):
                continue
            if c.status == "placed":
                return "no", f"placed claim {key} is {d:.4f} m from it", True
            stale = c.leader != self.me and tick - c.last > P.CLAIM_LEASE
            if c.stronger_than(info) or stale:
                return "no", f"{'silent' if stale else 'stronger'} claim {key} is {d:.4f} m from it", stale
            wait = key
        if wait:
            return "wait", f"weaker claim {wait} pending", False
        return "ok", "", False

    def _vote(self, tick: int, out: Output) -> None:
        for key in sorted(self.vote_due):
            leader = self.vote_due[key]
            c = self.claims.get(key)
            if c is None or c.status != "pending":
                del self.vote_due[key]
                continue
            vote = self.votes_given.get(key)
            if vote is None:
                verdict, reason, crowded = self._judge(c.info, leader, tick)
                if verdict == "wait":
                    continue  # withheld: re-judged at the next step the leader asks again
                vote = Vote(key, verdict == "ok", reason, crowded)
                self.votes_given[key] = vote
            out.transmit.append((leader, vote))
            del self.vote_due[key]

    # ------------------------------------------------------------------ announcing

    def announcement(self) -> Announce:
        pending = tuple(c.info for key, c in sorted(self.claims.items()) if c.leader == self.me and c.status == "pending")
        return Announce(
            position=None if self.position is None else (float(self.position[0]), float(self.position[1])),
            covariance=None if self.covariance is None else tuple(_vec(self.covariance)),  # type: ignore[arg-type]
            hops=self.hops, claim=self.claim, origin=self.origin, need=not self.localized,
            claims=pending, resolved=tuple(self.resolved[-P.RESOLVED_KEPT:]), closed=tuple(self.closed[-P.RESOLVED_KEPT:]),
            designed=(float(self.designed[0]), float(self.designed[1])), round=self.round, born=self.born,
            bearings=tuple(sorted(self.bearings.items())) if self.s.refine else (),
            relative=None if self.relative is None else tuple(_vec(self.relative)),  # type: ignore[arg-type]
        )

    def _announce(self, tick: int, out: Output) -> None:
        if self.changed:
            self.changed, self.repeats, self.announce_at = False, 0, tick
        due = self.announce_at is not None and tick >= self.announce_at
        # ask quickly a few times, then slowly for as long as it lacks them (a partition heals)
        want = tuple(sorted(self.wanting)) if self.wanting and tick >= self.want_at else ()
        if due or self.respond or want:
            out.transmit.insert(0, ("*", msgspec.structs.replace(self.announcement(), want=want)))
        self.respond = False
        if want:
            for b in want:
                self.wanting[b] += 1
            fast = min(self.wanting.values()) < P.WANT_REPEATS
            self.want_at = tick + (P.WANT_RETRY if fast else P.WANT_SLOW)
        if due:
            self.repeats += 1
            self.announce_at = tick + (1 << (self.repeats - 1)) if self.repeats <= P.ANNOUNCE_REPEATS else None
            if not self.localized and self.announce_at is None:
                # keep asking until it can localize, a bounded number of times (then say so)
                self.asks += 1
                if self.asks <= P.NEED_REPEATS:
                    self.announce_at = tick + (1 << (P.ANNOUNCE_REPEATS - 1))
                else:
                    out.events.append(("unlocalized", {"reason": f"no usable triplet among the beacons heard after {self.asks} requests",
                                                       "known": sorted(b for b, k in self.known.items() if k.position is not None)}))

    def _next_wake(self, tick: int) -> int | None:
        times = [self.announce_at] if self.announce_at is not None else []
        if self.wanting:
            times.append(max(self.want_at, tick + 1))
        for task in self.tasks.values():
            if task.leader:
                if task.status == "wait" and task.retry_at > tick and self._triplet(task) is not None:
                    times.append(task.retry_at)
                elif task.status in ("agree", "claim"):
                    times.append(tick + 1)
                elif task.status == "place":
                    times += [t for t in (task.placement.wake(), task.started + P.CLAIM_RENEW) if t is not None]
                    if task.delivered is not None:
                        times.append(task.delivered + P.DELIVERY_TICKS + 1)
            elif task.status == "agree" and task.agreement is not None and not task.agreement.done:
                times.append(tick + 1)
            if not task.leader and task.status == "agree":
                times.append(task.heard + P.PARTNER_TIMEOUT + 1)
        later = [t for t in times if t > tick]
        return min(later) if later else None


def _anchor_tasks(me: str, anchors: dict[str, tuple[float, float]]) -> list[str]:
    """The tasks of anchor ``me``: the edges at it of the Delaunay triangles of the anchors."""
    ids = sorted(anchors)
    pts = np.asarray([anchors[a] for a in ids], dtype=float)
    if len(ids) < 3:
        return []
    if len(ids) == 3:
        triangles = [(0, 1, 2)]
    else:
        from scipy.spatial import Delaunay

        triangles = [tuple(t) for t in Delaunay(pts).simplices.tolist()]
    out = []
    for t in triangles:
        for i in range(3):
            a, b, c = ids[t[i]], ids[t[(i + 1) % 3]], ids[t[(i + 2) % 3]]
            if me in (a, b):
                out.append(task_key(a, b, c))
    return sorted(set(out))
