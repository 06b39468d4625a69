"""Lockstep bookkeeping: seeds, and a radio inbox whose decisions ignore arrival order."""

import itertools
import queue
import subprocess
import sys
import threading

import numpy as np

from beaconswarm.bus import channel, keys, lockstep
from beaconswarm.bus.channel import Link
from beaconswarm.bus.messages import PositionRequest, Radio


def radio(src, seq, dst="*", tick=0):
    return Radio(sim_ns=0, src=src, seq=seq, tick=tick, dst=dst, body=PositionRequest(wanted=["me"]))


def decide(src, dst, seq, link):
    return channel.decide(11, src, dst, seq, link)


def test_stable_hash_is_the_same_in_another_interpreter():
    code = "from beaconswarm.bus.lockstep import stable_hash; print(stable_hash('robot-7'))"
    outs = {
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={"PYTHONHASHSEED": str(h)}, check=True).stdout
        for h in (1, 2)
    }
    assert outs == {f"{lockstep.stable_hash('robot-7')}\n"}


def test_rngs_depend_on_seed_and_name_only():
    a = lockstep.rng(3, "b1").random(4)
    assert np.array_equal(a, lockstep.rng(3, "b1").random(4))
    assert not np.array_equal(a, lockstep.rng(4, "b1").random(4))
    assert not np.array_equal(a, lockstep.rng(3, "b2").random(4))


def test_unicasts_travel_on_the_addressees_key():
    assert keys.radio("x", "r1") == "swarm/x/radio/r1"
    assert keys.radio("x", "r1", "b2") == "swarm/x/radio/r1/b2"
    assert keys.radio_to("x", "b2") == ["swarm/x/radio/*", "swarm/x/radio/*/b2"]


def run_inbox(order, wanted, row, ticks=4):
    """Feed the messages in ``order`` to an inbox, decide ``wanted`` at tick 1; every outcome."""
    inbox = lockstep.RadioInbox("me")
    for message in order:
        inbox.add(message)
    outcome = []
    for tick in range(ticks):
        todo = wanted if tick == 1 else []
        assert inbox.missing(todo) == 0
        outcome.append(inbox.decide(tick, todo, row, decide))
        outcome.append([(m.src, m.seq) for m in inbox.due(tick)])
        outcome.append(inbox.next_due(tick))
    return outcome


def test_decisions_and_delivery_order_do_not_depend_on_arrival_order():
    messages = [radio("a", 0), radio("a", 2), radio("b", 0), radio("b", 1, dst="me"), radio("c", 5)]
    wanted = [("c", 5), ("b", 1), ("a", 2), ("a", 0), ("b", 0)]
    row = {"a": Link(in_range=True, loss=0.3, duplicate=0.3), "b": Link(in_range=True, latency=2)}
    outcomes = {repr(run_inbox(list(p), wanted, row)) for p in itertools.permutations(messages)}
    assert len(outcomes) == 1
    (outcome,) = outcomes
    assert "out_of_range" in outcome  # c is not in the row


def test_inbox_semantics():
    inbox = lockstep.RadioInbox("me")
    assert inbox.missing([("a", 0), ("a", 1)]) == 2
    inbox.add(radio("a", 1))
    inbox.add(radio("a", 0, dst="someone-else"))  # not for me: never filed
    inbox.add(radio("me", 0))  # my own: never filed
    assert inbox.missing([("a", 1)]) == 0 and inbox.missing([("a", 0)]) == 1
    inbox.add(radio("c", 0))
    row = {"a": Link(in_range=True, latency=2)}  # "c" is not in the row: out of range
    delivered, dropped = inbox.decide(5, [("a", 1), ("c", 0)], row, decide)
    assert delivered == [("a", 1, 1, 7)]
    assert dropped == [("c", 0, "out_of_range")]
    assert inbox.next_due(5) == 7 and inbox.due(6) == []
    assert [(m.src, m.seq) for m in inbox.due(7)] == [("a", 1)]
    assert inbox.next_due(7) is None


def test_partition_and_duplicates():
    inbox = lockstep.RadioInbox("me")
    for seq in range(200):
        inbox.add(radio("a", seq))
    wanted = [("a", seq) for seq in range(200)]
    delivered, dropped = inbox.decide(0, wanted, {"a": Link(in_range=True, duplicate=0.5)}, decide)
    copies = [d[2] for d in delivered]
    assert not dropped and set(copies) == {1, 2}
    assert len(inbox.due(0)) == sum(copies)
    inbox.add(radio("a", 200))
    _, dropped = inbox.decide(1, [("a", 200)], {"a": Link(in_range=True, partitioned=True)}, decide)
    assert dropped == [("a", 200, "partition")]


class _WatchedBus:
    """What :func:`lockstep.run_agent` uses of a bus, with the world's token under the test's hand."""

    def __init__(self) -> None:
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.watchers: list = []
        self.published: list[str] = []

    def watch_alive(self, callback, process=None) -> None:
        self.watchers.append(callback)

    def world(self, alive: bool) -> None:
        for callback in self.watchers:
            callback("world", alive)

    def publish(self, kind, name, message) -> None:
        self.published.append(kind)

    def flush_to_recorder(self, timeout: float = 10.0) -> bool:
        return True


class _WaitingCore:
    """An agent between two ticks: nothing pending, released by the sample ``b"end"``."""

    me, tick, senses, rows, final_done, finished = "b0", 3, {}, {}, False, False

    def start(self) -> None:
        pass

    def take(self, key: str, payload: bytes) -> None:
        self.finished = self.finished or payload == b"end"

    def poll(self) -> bool:
        return False

    def stats(self) -> str:
        return "stats"


def test_an_agent_outlives_a_flap_of_the_worlds_token():
    # The token vanishes and comes back (the world's session reconnected): the agent waits on
    # and is released as usual, however long the flap lasted within the grace.
    bus = _WatchedBus()
    core = _WaitingCore()

    def flap() -> None:
        bus.world(False)
        bus.world(True)
        bus.inbox.put(("swarm/r/control/end", b"end"))


    threading.Timer(0.05, flap).start()
    assert lockstep.run_agent(bus, core, world_grace_s=3600.0) == "final"
    assert bus.published == [keys.STATS]


def test_an_agent_ends_when_the_worlds_token_stays_away():
    bus = _WatchedBus()
    core = _WaitingCore()
    threading.Timer(0.05, bus.world, (False,)).start()
    assert lockstep.run_agent(bus, core, world_grace_s=0.01) == "world gone"
    assert bus.published == [keys.STATS] and not core.finished


def test_an_agent_that_answered_its_last_tick_ends_with_the_world_at_once():
    bus = _WatchedBus()
    core = _WaitingCore()
    core.final_done = True
    threading.Timer(0.05, bus.world, (False,)).start()
    assert lockstep.run_agent(bus, core, world_grace_s=3600.0) == "final"
