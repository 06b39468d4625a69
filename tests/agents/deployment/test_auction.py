"""The placement-job auction as two pure state machines, then over a lossy simulated radio."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beaconswarm.agents.deployment import auction
from beaconswarm.agents.deployment.auction import Accept, Auctioneer, Award, Bid, Bidder, Decline, Delivered, Job, Receipt, Revoke

SPEC = {"behaviour": {"kind": "position_server"}}
HERE = (0.5, 0.5)


def bodies(out, kind):
    return [(dst, b) for dst, b in out if isinstance(b, kind)]


def opened(**kwargs) -> Auctioneer:
    a = Auctioneer("k", HERE, SPEC, 0, **kwargs)
    out, wake = a.step(0, [])
    assert out == [("*", Job("k", HERE, SPEC, 0))] and wake == 1 and a.status == "open"
    assert [kind for kind, _ in a.events] == ["job_opened"]
    return a


def run_until_award(a: Auctioneer, bids, at: int = 1):
    """Feed ``bids`` at tick ``at``, then step until the award; returns (tick, transmit)."""
    out, _ = a.step(at, bids)
    for tick in range(at + 1, at + 10):
        out, _ = a.step(tick, [])
        if bodies(out, Award):
            return tick, out
    raise AssertionError("no award")


# --------------------------------------------------------------------------- auctioneer


def test_lowest_cost_wins_after_the_bid_window():
    a = opened()
    tick, out = run_until_award(a, [("r1", Bid("k", 0.9)), ("r2", Bid("k", 0.3)), ("r3", Bid("k", 0.5))])
    assert tick == 1 + auction.WINDOW
    assert bodies(out, Award) == [("r2", Award("k", "r2", HERE, SPEC, 0, False))]
    assert a.status == "awarded" and a.winner == "r2" and not a.confirmed


def test_ties_go_to_the_lower_id_whatever_the_order():
    for order in (["r2", "r1"], ["r1", "r2"]):
        a = opened()
        _, out = run_until_award(a, [(r, Bid("k", 0.4)) for r in order])
        assert bodies(out, Award)[0][0] == "r1"


def test_a_decline_passes_the_job_to_the_next_bidder():
    a = opened()
    run_until_award(a, [("r1", Bid("k", 0.1)), ("r2", Bid("k", 0.2))])
    out, _ = a.step(5, [("r1", Decline("k", "busy", 0))])
    assert bodies(out, Award) == [("r2", Award("k", "r2", HERE, SPEC, 0, False))]
    # The decliner is out of this round: its repeated bid does not bring it back.
    a.step(6, [("r1", Bid("k", 0.05)), ("r2", Decline("k", "busy", 0))])
    assert a.status == "open" and a.round == 1  # nobody left: a new round


def test_an_unanswered_award_is_repeated_with_backoff_then_the_round_reopens():
    a = opened(silence=20)
    start, _ = run_until_award(a, [("r1", Bid("k", 0.1))])
    sent = [t for t in range(start + 1, start + 20) if bodies(a.step(t, [])[0], Award)]
    assert sent == [start + 1, start + 3, start + 7, start + 15]  # 1, 2, 4, 8 ticks apart (RETRY_MAX)
    out, _ = a.step(start + 20, [])
    assert a.status == "open" and a.round == 1 and a.winner is None
    assert bodies(out, Job) == [("*", Job("k", HERE, SPEC, 1))]
    # The silent old winner finally answers: it is told the job is not its any more.
    out, _ = a.step(start + 21, [("r1", Accept("k", 0))])
    assert bodies(out, Revoke) == [("r1", Revoke("k", "reopened"))]


def test_accept_confirms_and_duplicates_change_nothing():
    a = opened()
    run_until_award(a, [("r1", Bid("k", 0.1))])
    out, wake = a.step(5, [("r1", Accept("k", 0)), ("r1", Accept("k", 0))])
    assert a.confirmed and wake == 5 + auction.SILENCE  # committed: only a slow ping is left
    assert bodies(out, Award) == [("r1", Award("k", "r1", HERE, SPEC, 0, True))] * 2
    assert [kind for kind, _ in a.events] == ["confirmed"]
    # A stale bid or a decline of another robot cannot take the job away any more.
    a.step(6, [("r2", Bid("k", 0.0)), ("r2", Decline("k", "busy", 0)), ("r1", Decline("k", "busy", 3))])
    assert a.status == "awarded" and a.winner == "r1"
    out, _ = a.step(7, [("r1", Delivered("k", "r1.1")), ("r1", Delivered("k", "r1.1"))])
    assert a.status == "delivered" and a.beacon == "r1.1"
    assert bodies(out, Receipt) == [("r1", Receipt("k", "r1.1"))] * 2
    assert [kind for kind, _ in a.events] == ["delivered"]
    out, _ = a.step(30, [("r1", Delivered("k", "r1.1")), ("r2", Accept("k", 0))])
    assert bodies(out, Receipt) == [("r1", Receipt("k", "r1.1"))]
    assert bodies(out, Revoke) == [("r2", Revoke("k", "delivered"))]
    assert a.events == [] and a.status == "delivered"


def test_other_keys_and_bodies_are_ignored():
    a = opened()
    a.step(1, [("r1", Bid("other", 0.1)), ("r1", object())])
    assert a.bids == {}


def test_no_bids_fails_after_the_bound():
    a = opened(give_up=30)
    jobs = [t for t in range(1, 30) if bodies(a.step(t, [])[0], Job)]
    assert jobs == [1, 3, 7, 15, 23] and a.status == "open"
    out, wake = a.step(30, [])
    assert a.status == "failed" and wake is None and out == []
    assert a.events == [("failed", {"key": "k", "round": 0, "reason": "no bids"})]
    out, _ = a.step(31, [("r1", Accept("k", 0))])
    assert bodies(out, Revoke) == [("r1", Revoke("k", "failed"))]


def test_wake_is_its_next_timer():
    a = opened()
    _, wake = a.step(1, [("r1", Bid("k", 0.1))])
    assert wake == 3  # the Job's next repeat (1, then 2 ticks apart) comes before the window closes
    out, wake = a.step(3, [])
    assert bodies(out, Job) and wake == 1 + auction.WINDOW
    out, wake = a.step(wake, [])
    assert bodies(out, Award) and wake == 1 + auction.WINDOW + 1  # the award's repeat
    out, wake = a.step(5, [("r1", Accept("k", 0))])
    assert a.confirmed and wake == 5 + auction.SILENCE


# --------------------------------------------------------------------------- bidder


def job(round_=0, at=(1.0, 0.5)):
    return ("A", Job("k", at, SPEC, round_))


def award(robot="r1", confirmed=False, round_=0, key="k", at=(1.0, 0.5)):
    return ("A", Award(key, robot, at, SPEC, round_, confirmed))


def test_bidder_bids_its_distance_once_per_tick_whatever_the_duplicates():
    b = Bidder(2, "r1")
    out, events = b.step(0, (0.0, 0.5), [job(), job()])
    assert out == [("A", Bid("k", 1.0, 0))] and [k for k, _ in events] == ["bid"]


def test_capacity_zero_never_bids_nor_takes_a_job():
    b = Bidder(0, "r1")
    out, _ = b.step(0, (0.0, 0.5), [job()])
    assert out == []
    out, _ = b.step(1, (0.0, 0.5), [award()])
    assert out == [("A", Decline("k", "empty", 0))] and b.target is None


def test_bidder_without_an_estimate_does_not_bid():
    assert Bidder(2, "r1").step(0, None, [job()])[0] == []
    assert Bidder(2, "r1").step(0, (math.nan, 0.0), [job()])[0] == []


def test_award_is_accepted_once_confirmed_once_then_delivered_until_receipt():
    b = Bidder(2, "r1", retry=2)
    out, events = b.step(0, (0.0, 0.5), [award(), award()])
    assert out == [("A", Accept("k", 0))] and [k for k, _ in events] == ["accepted"]
    assert b.target.position == (1.0, 0.5) and not b.target.confirmed
    # Lost confirmations: the Accept is repeated (2, then 4 ticks apart) until one comes.
    assert [t for t in range(1, 8) if b.step(t, (0.0, 0.5), [])[0]] == [2, 6]
    out, events = b.step(8, (0.0, 0.5), [award(confirmed=True), award(confirmed=True)])
    assert out == [] and b.target.confirmed and [k for k, _ in events] == ["confirmed"]
    assert b.step(9, (1.0, 0.5), [award()])[0] == []  # a stale unconfirmed award: nothing
    assert b.dropped(10, "r1.1") == [("A", Delivered("k", "r1.1"))]
    assert b.capacity == 1 and b.target is None
    repeats = [t for t in range(11, 20) if b.step(t, (1.0, 0.5), [])[0]]
    assert repeats == [12, 16]
    assert b.step(20, (1.0, 0.5), [("A", Receipt("k", "r1.1"))])[0] == []
    assert b.step(40, (1.0, 0.5), [job(), award(confirmed=True)])[0] == []  # finished: stale news ignored


def test_a_busy_bidder_bids_its_remaining_path_and_declines_a_second_award():
    b = Bidder(2, "r1")
    b.step(0, (0.0, 0.0), [award(key="first", at=(0.0, 1.0))])
    out, _ = b.step(1, (0.0, 0.0), [job(at=(1.0, 1.0))])
    assert out == [("A", Bid("k", 2.0, 0))]  # 1 m to its target, then 1 m on
    out, events = b.step(2, (0.0, 0.0), [award()])
    assert ("A", Decline("k", "busy", 0)) in out and b.target.key == "first"
    # It never takes that (job, round) afterwards, even once free.
    b.target = None
    assert b.step(3, (0.0, 0.0), [award()])[0] == [("A", Decline("k", "declined", 0))]
    # With one beacon left and a job held, it has none to spare: no bid.
    c = Bidder(1, "r2")
    c.step(0, (0.0, 0.0), [award("r2", key="first")])
    assert bodies(c.step(1, (0.0, 0.0), [job()])[0], Bid) == []


def test_an_unconfirmed_hold_is_released_by_a_revoke_a_reassignment_or_a_later_round():
    for news in ([("A", Revoke("k", "reassigned"))], [award("r2")], [job(round_=1)]):
        b = Bidder(2, "r1")
        b.step(0, (0.0, 0.5), [award()])
        _, events = b.step(1, (0.0, 0.5), news)
        assert b.target is None and "released" in [k for k, _ in events]
    # A confirmed hold is for good.
    b = Bidder(2, "r1")
    b.step(0, (0.0, 0.5), [award(), award(confirmed=True)])
    b.step(1, (0.0, 0.5), [job(round_=1), award("r2")])
    assert b.target is not None and b.target.confirmed


def test_an_unheard_award_is_given_up_after_the_patience_and_never_taken_again():
    b = Bidder(2, "r1", patience=20)
    b.step(0, (0.0, 0.5), [award()])
    assert b.step(10, (0.0, 0.5), [award()])[0] == [("A", Accept("k", 0))]  # heard at 10
    assert bodies(b.step(29, (0.0, 0.5), [])[0], Decline) == []
    out, events = b.step(30, (0.0, 0.5), [])
    assert bodies(out, Decline) == [("A", Decline("k", "timeout", 0))] and b.target is None
    assert ("released", {"key": "k", "auctioneer": "A", "round": 0, "reason": "timeout"}) in events
    assert b.step(31, (0.0, 0.5), [award()])[0] == [("A", Decline("k", "declined", 0))]


def test_a_confirmed_auction_pings_until_a_robot_that_gave_up_declines_again():
    a = opened()
    robot = Bidder(2, "r1", patience=20)
    run_until_award(a, [("r1", Bid("k", 0.1)), ("r2", Bid("k", 0.2))])
    # The Award reaches r1, its Accept reaches the auctioneer, every confirmation is lost.
    (accept,) = robot.step(4, HERE, [("A", a._award())])[0]
    a.step(5, [("r1", accept[1])])
    assert a.confirmed
    lost = robot.step(4 + 20, HERE, [])[0]  # r1 gives up; its Decline is lost too
    assert bodies(lost, Decline) and robot.target is None and a.winner == "r1"
    ping, _ = a.step(5 + auction.SILENCE, [])
    assert ping == [("r1", Award("k", "r1", HERE, SPEC, 0, True))]
    answer = robot.step(5 + auction.SILENCE + 1, HERE, [("A", ping[0][1])])[0]
    out, _ = a.step(5 + auction.SILENCE + 2, [("r1", answer[0][1])])
    assert a.winner == "r2" and bodies(out, Award) == [("r2", Award("k", "r2", HERE, SPEC, 0, False))]


def test_a_confirmed_award_the_robot_does_not_hold_is_declined():
    b = Bidder(2, "r1")
    assert b.step(0, (0.0, 0.5), [award(confirmed=True)])[0] == [("A", Decline("k", "not held", 0))]


# --------------------------------------------------------------------------- over a lossy radio


class Radio:
    """A seeded lossy radio: independent and bursty loss, 0-2 ticks of latency, duplicates."""

    def __init__(self, rng: np.random.Generator, loss: float, burst: float = 0.0, duplicate: float = 0.2) -> None:
        self.rng, self.loss, self.burst, self.duplicate = rng, loss, burst, duplicate
        self.flight: list[tuple[int, int, str, str, object]] = []
        self.seq = 0
        self.bad: set[tuple[str, str]] = set()

    def send(self, tick: int, src: str, dst: str, body: object, everyone: list[str]) -> None:
        for to in ([a for a in everyone if a != src] if dst == "*" else [dst]):
            link = (src, to)
            # Gilbert-Elliott-like bursts: a link in the bad state loses everything.
            if link in self.bad and self.rng.random() < 0.3:
                self.bad.discard(link)
            elif link not in self.bad and self.rng.random() < self.burst:
                self.bad.add(link)
            if link in self.bad or self.rng.random() < self.loss:
                continue
            for _ in range(2 if self.rng.random() < self.duplicate else 1):
                self.seq += 1
                self.flight.append((tick + 1 + int(self.rng.integers(0, 3)), self.seq, src, to, body))

    def due(self, tick: int, me: str) -> list[tuple[str, object]]:
        mine = sorted((m for m in self.flight if m[0] <= tick and m[3] == me), key=lambda m: m[:3])
        self.flight = [m for m in self.flight if not (m[0] <= tick and m[3] == me)]
        return [(m[2], m[4]) for m in mine]


def simulate(seed: int, loss: float, burst: float = 0.0, ticks: int = 600, capacities=(2, 2, 1)):
    """Three auctioneers, three robots moving 0.05 m a tick; returns (auctioneers, drops)."""
    rng = np.random.default_rng(seed)
    radio = Radio(rng, loss, burst)
    jobs = {"A": (0.2, 0.8), "B": (0.8, 0.8), "C": (0.5, 0.1)}
    auctioneers = {a: Auctioneer(f"job-{a}", p, SPEC, 0, silence=15) for a, p in jobs.items()}
    robots = {f"r{i + 1}": Bidder(c, f"r{i + 1}") for i, c in enumerate(capacities)}
    where = {"r1": np.array([0.0, 0.0]), "r2": np.array([1.0, 0.0]), "r3": np.array([0.5, 1.0])}
    everyone = sorted([*auctioneers, *robots])
    drops: list[tuple[str, str, str]] = []
    for tick in range(ticks):
        for a_id, a in auctioneers.items():
            out, _ = a.step(tick, radio.due(tick, a_id))
            for dst, body in out:
                radio.send(tick, a_id, dst, body, everyone)
        for r_id, b in robots.items():
            out, _ = b.step(tick, tuple(where[r_id]), radio.due(tick, r_id))
            target = b.target
            if target is not None:
                step = np.asarray(target.position) - where[r_id]
                if target.confirmed and np.linalg.norm(step) < 1e-9:
                    beacon = f"{r_id}.{len([d for d in drops if d[1] == r_id]) + 1}"
                    drops.append((target.auctioneer, r_id, beacon))
                    out += b.dropped(tick, beacon)
                else:
                    where[r_id] = where[r_id] + step * min(1.0, 0.05 / max(np.linalg.norm(step), 1e-12))
            for dst, body in out:
                radio.send(tick, r_id, dst, body, everyone)
    return auctioneers, drops


@pytest.mark.parametrize("seed,loss,burst", [(1, 0.5, 0.0), (2, 0.5, 0.0), (3, 0.3, 0.05), (4, 0.0, 0.0)])
def test_over_a_lossy_radio_every_job_is_delivered_exactly_once(seed, loss, burst):
    auctioneers, drops = simulate(seed, loss, burst)
    assert sorted(a for a, _, _ in drops) == ["A", "B", "C"]  # exactly one drop per job
    for a_id, a in auctioneers.items():
        (drop,) = [d for d in drops if d[0] == a_id]
        assert a.status == "delivered" and (a.winner, a.beacon) == drop[1:]


def test_robots_out_of_beacons_leave_the_jobs_failed():
    auctioneers, drops = simulate(5, 0.3, capacities=(1, 0, 0), ticks=500)
    assert len(drops) == 1
    assert sorted(a.status for a in auctioneers.values()) == ["delivered", "failed", "failed"]
