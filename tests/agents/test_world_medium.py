"""The world's side of the radio models (agents.world.medium): queues, energy and contention,
against the pure models of bus.radio computed by hand."""

from __future__ import annotations

import numpy as np
import pytest

from beaconswarm.agents import scenario as sc
from beaconswarm.agents.world.medium import Medium, rows_with
from beaconswarm.bus import channel, radio


def table(positions: dict[str, tuple[float, float]], radio_section: sc.Radio) -> channel.LinkTable:
    model = channel.LinkModel(radio_section, 0.1, np.random.default_rng(0))
    return model.step(0, list(positions), np.array(list(positions.values())))


def test_a_links_own_fifo_follows_the_senders_with_messages_to_several_addressees():
    """Sender FIFO (3000 bits a tick) then the link r1 -> b1's own (1000 bits a tick): each
    message's wait is the sender's plus the link's at the tick it leaves the sender, as the pure
    queues give it, whatever the other messages' addressees."""
    s = sc.Radio(capacity=sc.Capacity(bits_per_tick=3000, queue=8),
                 links=(sc.LinkOverride(src=("r1",), dst=("b1",), bits_per_tick=1000),))
    medium = Medium(s)
    t = table({"r1": (0.0, 0.0), "b1": (1.0, 0.0), "b2": (0.0, 1.0)}, s)
    dsts = ["b1", "b2", "b1", "b1", "b2", "b1"]
    outbox, seq = [], 0
    got: dict[tuple[str, int], int] = {}
    for tick in range(1, 5):
        batch = [("r1", seq + i, dst, 900) for i, dst in enumerate(dsts)]
        seq += len(dsts)
        outbox += batch
        verdicts, _, _ = medium.transmit(tick, batch, {}, t)
        got.update({(m[0], m[1]): verdicts.get((m[0], m[1]), 0) for m in batch})
    sender = radio.SenderQueue(3000, 8)
    link = radio.SenderQueue(1000, 8)
    for src, q, dst, bits in outbox:
        sent_at = q // len(dsts)  # tick - 1
        w = sender.offer(sent_at, [bits])[0]
        if w >= 0 and dst == "b1":
            more = link.offer(sent_at + w, [bits])[0]
            w = channel.QUEUE_FULL if more < 0 else w + more
        assert got[(src, q)] == w, (q, dst)
    assert channel.QUEUE_FULL in got.values() and max(got.values()) > 1


def test_energy_is_appendix_as_costs_and_a_spent_sender_sends_no_more():
    e = sc.Energy(budget=5e-4)
    s = sc.Radio(energy=e)
    medium = Medium(s)
    t = table({"r1": (0.0, 0.0), "b1": (3.0, 0.0), "b2": (0.0, 4.0)}, s)
    bits = 1000
    spent, tick, sent = 0.0, 1, 0
    while "r1" not in medium.depleted:
        verdicts, _, depleted = medium.transmit(tick, [("r1", tick, "*", bits)], {("r1", tick): ["b1", "b2"]}, t)
        assert verdicts == {}
        spent += e.gamma * bits + e.beta * bits * 4.0 ** e.exponent  # a broadcast pays to the farthest, 4 m
        sent += 1
        tick += 1
    assert medium.spent_tx["r1"] == pytest.approx(spent, rel=1e-12) and spent >= e.budget > spent - e.gamma * bits - e.beta * bits * 16
    assert medium.spent_rx["b1"] == pytest.approx(sent * e.eta * bits, rel=1e-12) and medium.bits_rx["b2"] == sent * bits
    verdicts, _, _ = medium.transmit(tick, [("r1", tick, "b1", bits)], {("r1", tick): ["b1"]}, t)
    assert verdicts == {("r1", tick): channel.NO_ENERGY}
    assert medium.ledger()["r1"]["depleted"] == medium.depleted["r1"] == tick - 1


def test_contenders_count_every_transmission_a_receiver_hears():
    s = sc.Radio(range=1.5, collisions=sc.Collisions(per_contender=0.2))
    medium = Medium(s)
    t = table({"a": (0.0, 0.0), "b": (1.0, 0.0), "c": (2.0, 0.0)}, s)
    _, contenders, _ = medium.transmit(1, [("a", 0, "b", 8), ("a", 1, "*", 8), ("c", 0, "b", 8)], {}, t)
    # b hears all three (a's unicast to b, a's broadcast, c's unicast); a and c are out of each
    # other's range and hear nothing (b sends nothing)
    assert contenders == {"b": 3}
    _, contenders, _ = medium.transmit(2, [("b", 0, "a", 8), ("a", 2, "c", 8)], {}, t)
    assert contenders == {"a": 1, "c": 1, "b": 1}  # a unicast to c is heard by b only, c cannot hear a
    links = rows_with({"a": channel.Link(in_range=True)}, [("a", 0), ("a", 1)], {("a", 1): 2}, 3)
    assert links["a"].queue == (0, 2) and links["a"].contenders == 3
