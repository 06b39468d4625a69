"""Delta map exchange with acks over a lossy radio (agents.coverage.exchange, §5.4.3).

Real outcomes: which cells a delta carries, that a merged delta gives the same map as a merged
full map, that two robots writing through a lossy, partitioned channel end with bit-identical
maps equal to the join of everything written (and soon), what the deltas cost, resends on a
gap or a silent peer, order/duplicate independence, and refusal of malformed deltas.
"""

from __future__ import annotations

import itertools

import msgspec
import numpy as np
import pytest

from beaconswarm.agents.coverage.exchange import RETRY_TICKS, MapExchange
from beaconswarm.agents.coverage.maps import CoverageMap, empty_map, maps_equal, merge, record_samples, record_visit
from beaconswarm.agents.coverage.messages import MapAck, MapDelta

C, V = 60, 8
A, B = 0, 1  # map ids (writers) of the two robots


def unpack(d: MapDelta) -> dict[str, np.ndarray]:
    return {
        "cells": np.frombuffer(d.cells, "<i4"), "values": np.frombuffer(d.values, "<f8"),
        "stamps": np.frombuffer(d.stamps, "<i4"), "writers": np.frombuffer(d.writers, "<i2"),
        "visits": np.frombuffer(d.visits, "<i4"), "visited": np.frombuffer(d.visited, "<i4"),
    }


def pack(**arrays: np.ndarray) -> dict[str, bytes]:
    dtypes = {"cells": "<i4", "values": "<f8", "stamps": "<i4", "writers": "<i2", "visits": "<i4", "visited": "<i4"}
    return {k: np.asarray(v, dtype=dtypes[k]).tobytes() for k, v in arrays.items()}


def scribble(rng: np.random.Generator, m: CoverageMap, t: int, robot: int, k: int = 4) -> CoverageMap:
    """``k`` random cells sensed with random values at ``t`` (some re-sensed with the value the map
    already holds: no news) and, half the time, a visit of a random Voronoi cell."""
    cells = rng.choice(len(m.value), size=k, replace=False)
    values = rng.random(k)
    same = rng.random(k) < 0.25
    values[same & m.known[cells]] = m.value[cells][same & m.known[cells]]
    m = record_samples(m, cells, values, t, robot)
    if rng.random() < 0.5:
        m = record_visit(m, int(rng.integers(len(m.visited))), t)
    return m


def changed_cells(before: CoverageMap, after: CoverageMap) -> set[int]:
    diff = (before.stamp != after.stamp) | (before.writer != after.writer) | ~(
        (before.value == after.value) | (np.isnan(before.value) & np.isnan(after.value))
    )
    return set(np.nonzero(diff)[0].tolist())


# --------------------------------------------------------------------------- what a delta carries


def test_first_contact_sends_the_whole_map_then_deltas_only_what_changed():
    x, peer = MapExchange(C, V), MapExchange(C, V)
    m0 = empty_map(C, V)
    m1 = record_visit(record_visit(record_samples(m0, np.arange(0, 30, 2), np.linspace(0.1, 1.5, 15), 1, A), 3, 1), 5, 1)
    assert x.note(m0, m1, 1) == 15

    d1 = x.delta("b", m1, 1, 1)
    assert (d1.base, d1.upto) == (-1, 1)
    u = unpack(d1)
    assert sorted(u["cells"].tolist()) == np.nonzero(m1.known)[0].tolist()  # every known cell
    assert np.array_equal(u["values"], m1.value[u["cells"]])
    assert np.array_equal(u["stamps"], m1.stamp[u["cells"]]) and np.array_equal(u["writers"], m1.writer[u["cells"]])
    assert sorted(u["visits"].tolist()) == [3, 5] and np.array_equal(u["visited"], [1, 1])
    partial, ack = peer.receive("a", d1)
    assert maps_equal(partial, m1) and (ack.upto, ack.have) == (1, 1)
    x.acknowledged("b", ack, 1)

    # version 2: one new cell, one re-sensed with a new value, one re-sensed with the same value (no news)
    m2 = record_samples(m1, [41, 4, 6], [0.7, 9.0, m1.value[6]], 2, A)
    assert x.note(m1, m2, 2) == 2
    d2 = x.delta("b", m2, 2, 2)
    assert (d2.base, d2.upto) == (1, 2)
    assert sorted(unpack(d2)["cells"].tolist()) == [4, 41] and len(d2.visits) == 0

    # version 3 (no ack for 2 yet: pipelined, the delta starts from what was sent) — a visit only
    m3 = record_visit(m2, 7, 3)
    assert x.note(m2, m3, 3) == 0
    d3 = x.delta("b", m3, 3, 3)
    assert (d3.base, d3.upto) == (2, 3) and len(d3.cells) == 0 and unpack(d3)["visits"].tolist() == [7]

    # nothing changed since: nothing to send; a new peer still gets the whole map
    assert x.delta("b", m3, 4, 4) is None
    dc = x.delta("c", m3, 4, 4)
    assert dc.base == -1 and len(unpack(dc)["cells"]) == int(np.count_nonzero(m3.known)) == 16
    assert sorted(unpack(dc)["visits"].tolist()) == [3, 5, 7]


def test_delta_counts_match_the_changes_over_many_versions():
    rng = np.random.default_rng(11)
    x = MapExchange(C, V)
    m = empty_map(C, V)
    acked, last_sent = m, -1
    for t in range(1, 40):
        before = m
        m = scribble(rng, m, t, A)
        assert x.note(before, m, t) == len(changed_cells(before, m))
        d = x.delta("b", m, t, t)
        if d is None:
            assert changed_cells(acked, m) == set() and np.array_equal(acked.visited, m.visited)
            continue
        # acked every time: the delta holds exactly what changed since the previous version
        assert d.base == last_sent
        assert set(unpack(d)["cells"].tolist()) == changed_cells(acked, m)
        assert set(unpack(d)["visits"].tolist()) == set(np.nonzero(acked.visited != m.visited)[0].tolist())
        x.acknowledged("b", MapAck(upto=d.upto, have=d.upto), t)
        acked, last_sent = m, t


# --------------------------------------------------------------------------- a delta is as good as the map


@pytest.mark.parametrize("seed", range(5))
def test_merging_a_delta_equals_merging_the_senders_full_map(seed):
    """Receiver already holds the sender's map at ``base``: merge(R, partial) == merge(R, S)."""
    rng = np.random.default_rng(seed)
    sx, rx = MapExchange(C, V), MapExchange(C, V)
    s, r = empty_map(C, V), empty_map(C, V)
    for t in range(1, 30):
        before = s
        s = scribble(rng, s, t, A, k=int(rng.integers(1, 8)))
        sx.note(before, s, t)
        r = scribble(rng, r, t + int(rng.integers(-1, 2)), B)  # the receiver writes too (competing stamps)
        d = sx.delta("r", s, t, t)
        if d is None:
            continue
        assert rx.peer("s").have >= d.base  # the precondition: R holds S at version base
        partial, ack = rx.receive("s", d)
        merged = merge(r, partial)
        assert maps_equal(merged, merge(r, s))
        assert (ack.upto, ack.have) == (t, t)
        r = merged
        sx.acknowledged("r", ack, t)


# --------------------------------------------------------------------------- two robots, lossy radio


def run_pair(seed: int, loss: float = 0.3, change_ticks: int = 150, partition: range = range(50, 80), quiet_ticks: int = 60):
    """Robots A and B change their maps for ``change_ticks`` and exchange every tick (one tick of
    latency) over a channel dropping each message sent in those ticks with probability ``loss``,
    and every message sent in ``partition``; then no changes and a lossless channel. Returns what
    the test checks."""
    rng = np.random.default_rng(seed)
    names = ("a", "b")
    ex = {n: MapExchange(C, V) for n in names}
    maps = {n: empty_map(C, V) for n in names}
    truth = empty_map(C, V)
    in_flight: list[tuple[str, str, object]] = []  # (src, dst, body) sent last tick, not dropped
    sent_bytes = full_bytes = 0
    converged_at = None
    deltas_sent_at: list[int] = []
    for tick in range(change_ticks + quiet_ticks):
        lossy = tick < change_ticks

        def send(src, dst, body):
            if not (lossy and (tick in partition or rng.random() < loss)):
                in_flight.append((src, dst, body))

        arriving, in_flight = in_flight, []
        for name, other in (("a", "b"), ("b", "a")):
            mine = [(src, body) for src, dst, body in arriving if dst == name]
            for src, body in mine:
                if isinstance(body, MapAck):
                    ex[name].acknowledged(src, body, tick)
            before = maps[name]
            m = before
            for src, body in mine:
                if isinstance(body, MapDelta):
                    partial, ack = ex[name].receive(src, body)
                    m = merge(m, partial)
                    send(name, src, ack)
            if lossy:
                m = scribble(rng, m, tick, names.index(name), k=3)
            maps[name] = m
            truth = merge(truth, m)
            ex[name].note(before, m, tick)
            d = ex[name].delta(other, m, tick, tick)
            if d is not None:
                send(name, other, d)
                sent_bytes += len(msgspec.json.encode(d))
                full_bytes += d.full
                deltas_sent_at.append(tick)
        if not lossy and converged_at is None and maps_equal(maps["a"], maps["b"]) and maps_equal(maps["a"], truth):
            converged_at = tick - change_ticks
    return maps, truth, converged_at, sent_bytes, full_bytes, deltas_sent_at


@pytest.mark.parametrize("partition", [range(50, 80), range(120, 150)], ids=["partition_mid", "partition_at_end"])
@pytest.mark.parametrize("seed", range(6))
def test_two_robots_converge_through_loss_and_a_partition(seed, partition):
    change_ticks, quiet_ticks = 150, 60
    maps, truth, converged_at, sent_bytes, full_bytes, deltas_sent_at = run_pair(
        seed, change_ticks=change_ticks, partition=partition, quiet_ticks=quiet_ticks)
    assert maps_equal(maps["a"], maps["b"])  # bit-identical
    assert maps_equal(maps["a"], truth)  # and the join of everything ever written
    assert np.count_nonzero(truth.known) > C // 2  # a real workload: most cells written
    assert converged_at is not None and converged_at <= 2 * RETRY_TICKS + 5, converged_at
    assert sent_bytes <= 0.5 * full_bytes, (sent_bytes, full_bytes)
    # quiescent once converged and acknowledged: no delta in the last ticks
    assert not [t for t in deltas_sent_at if t >= change_ticks + converged_at + 2 * RETRY_TICKS + 5]


def test_without_loss_the_robots_converge_in_two_ticks():
    """Lossless, no partition: the last changes cross in one tick and the echo settles in the next."""
    maps, truth, converged_at, *_ = run_pair(3, loss=0.0, partition=range(0))
    assert maps_equal(maps["a"], maps["b"]) and maps_equal(maps["a"], truth)
    assert converged_at is not None and converged_at <= 2


# --------------------------------------------------------------------------- resends


def test_an_ack_with_a_gap_makes_the_next_delta_start_from_have():
    x2, y = MapExchange(C, V), MapExchange(C, V)  # sender, receiver
    m = empty_map(C, V)
    deltas = []
    for t in (1, 2, 3):  # one version per tick, two new cells each
        nxt = record_samples(m, [10 * t, 10 * t + 1], [float(t), t + 0.5], t, A)
        x2.note(m, nxt, t)
        m = nxt
        deltas.append(x2.delta("y", m, t, t))
    assert [(d.base, d.upto) for d in deltas] == [(-1, 1), (1, 2), (2, 3)]  # pipelined

    r = empty_map(C, V)
    p1, ack1 = y.receive("x", deltas[0])
    r = merge(r, p1)
    x2.acknowledged("y", ack1, 1)
    assert (ack1.upto, ack1.have) == (1, 1)
    # deltas[1] is lost; deltas[2] arrives over a gap: merged, but have stays at 1
    p3, ack3 = y.receive("x", deltas[2])
    r = merge(r, p3)
    assert (ack3.upto, ack3.have) == (3, 1)
    assert not r.known[20] and r.known[30]  # version 2's cells are missing
    x2.acknowledged("y", ack3, 3)

    m4 = record_samples(m, [50], [4.0], 4, A)
    x2.note(m, m4, 4)
    d4 = x2.delta("y", m4, 4, 4)
    assert d4.base == 1 and d4.upto == 4  # resent from have
    assert sorted(unpack(d4)["cells"].tolist()) == [20, 21, 30, 31, 50]  # versions 2, 3 and 4
    p4, ack4 = y.receive("x", d4)
    r = merge(r, p4)
    assert (ack4.upto, ack4.have) == (4, 4)
    assert maps_equal(r, m4)


def test_no_ack_progress_for_retry_ticks_resends_from_the_acked_version():
    x = MapExchange(C, V)
    m0 = empty_map(C, V)
    m1 = record_samples(m0, [1, 2], [0.1, 0.2], 1, A)
    x.note(m0, m1, 1)
    d1 = x.delta("y", m1, 1, 1)
    x.acknowledged("y", MapAck(upto=1, have=1), 1)
    m2 = record_samples(m1, [3], [0.3], 2, A)
    x.note(m1, m2, 2)
    d2 = x.delta("y", m2, 2, 2)  # lost, and so is every ack after it
    assert (d1.base, d2.base) == (-1, 1)
    for tick in range(3, 2 + RETRY_TICKS):
        assert x.delta("y", m2, 2, tick) is None  # already sent, waiting for the ack
    again = x.delta("y", m2, 2, 2 + RETRY_TICKS)
    assert again is not None and again.base == 1 and unpack(again)["cells"].tolist() == [3]
    for tick in range(3 + RETRY_TICKS, 2 + 2 * RETRY_TICKS):
        assert x.delta("y", m2, 2, tick) is None
    assert x.delta("y", m2, 2, 2 + 2 * RETRY_TICKS).base == 1  # and again, RETRY_TICKS later
    # the ack finally arrives: silence
    x.acknowledged("y", MapAck(upto=2, have=2), 3 + 2 * RETRY_TICKS)
    for tick in range(3 + 2 * RETRY_TICKS, 4 + 4 * RETRY_TICKS):
        assert x.delta("y", m2, 2, tick) is None


def test_unacknowledged_first_contact_is_resent_whole():
    x = MapExchange(C, V)
    m0 = empty_map(C, V)
    m1 = record_samples(m0, [1, 2], [0.1, 0.2], 1, A)
    x.note(m0, m1, 1)
    assert x.delta("y", m1, 1, 1).base == -1
    m = m1
    for tick in range(2, 1 + RETRY_TICKS):  # changes keep coming: pipelined deltas, no acks
        nxt = record_samples(m, [tick + 10], [0.5], tick, A)
        x.note(m, nxt, tick)
        m = nxt
        assert x.delta("y", m, tick, tick).base == tick - 1
    d = x.delta("y", m, RETRY_TICKS, 1 + RETRY_TICKS)
    assert d.base == -1 and len(unpack(d)["cells"]) == int(np.count_nonzero(m.known))


def test_a_peer_that_restarts_cold_gets_the_whole_map_again():
    x = MapExchange(C, V)
    m0 = empty_map(C, V)
    m = record_samples(m0, [1, 2, 3], [0.1, 0.2, 0.3], 1, A)
    x.note(m0, m, 1)
    y = MapExchange(C, V)
    _, ack = y.receive("x", x.delta("y", m, 1, 1))
    x.acknowledged("y", ack, 1)
    assert x.delta("y", m, 1, 2) is None  # y holds everything
    # y restarts: a fresh exchange and an empty map; x's next delta, from what y acknowledged
    # before, carries nothing y can use, and y's ack says it holds nothing of x's map
    m4 = record_samples(m, [4], [0.4], 4, A)
    x.note(m, m4, 4)
    fresh = MapExchange(C, V)
    d = x.delta("y", m4, 4, 4)
    assert d.base == 1
    got, ack = fresh.receive("x", d)
    assert ack.have == -1
    x.acknowledged("y", ack, 4)
    whole = x.delta("y", m4, 4, 5)
    assert whole.base == -1 and sorted(unpack(whole)["cells"].tolist()) == [1, 2, 3, 4]
    r, ack = fresh.receive("x", whole)
    assert ack.have == 4 and maps_equal(merge(merge(empty_map(C, V), got), r), m4)


# --------------------------------------------------------------------------- semilattice: order and repeats


def test_duplicates_and_any_delivery_order_give_the_in_order_map():
    rng = np.random.default_rng(5)
    x = MapExchange(C, V)
    m = empty_map(C, V)
    deltas, versions = [], [empty_map(C, V)]
    for t in range(1, 5):
        before = m
        m = scribble(rng, m, t, A, k=6)
        x.note(before, m, t)
        deltas.append(x.delta("y", m, t, t))
        versions.append(m)
    r0 = scribble(rng, scribble(rng, empty_map(C, V), 2, B, k=10), 4, B, k=10)  # the receiver's own entries

    def deliver(order):
        y = MapExchange(C, V)
        r = r0
        for i in order:
            partial, _ = y.receive("x", deltas[i])
            r = merge(r, partial)
            # have is safe: the receiver holds the sender's map at version have
            have = y.peer("x").have
            if have >= 0:
                assert maps_equal(merge(r, versions[have]), r)
        return r, y.peer("x").have

    in_order, have = deliver(range(4))
    assert have == 4 and maps_equal(in_order, merge(r0, m))
    for order in itertools.permutations(range(4)):
        assert maps_equal(deliver(order)[0], in_order), order
    assert maps_equal(deliver([0, 0, 1, 1, 2, 3, 3, 2, 0])[0], in_order)
    assert deliver([0, 0, 1, 1, 2, 3, 3, 2, 0])[1] == 4  # a repeat after the end does not lower have
    assert deliver([3, 2, 1, 0])[1] == 1  # reversed: only the first delta extends have


# --------------------------------------------------------------------------- malformed deltas


def good_delta() -> MapDelta:
    x = MapExchange(C, V)
    m0 = empty_map(C, V)
    m = record_visit(record_samples(m0, [1, 2, 3], [0.1, 0.2, 0.3], 4, A), 2, 4)
    x.note(m0, m, 4)
    return x.delta("y", m, 4, 4)


def malformed() -> list[tuple[str, MapDelta, str]]:
    d = good_delta()
    u = unpack(d)
    r = msgspec.structs.replace
    return [
        ("short_values", r(d, **pack(values=u["values"][:2])), "differ in length"),
        ("long_stamps", r(d, **pack(stamps=np.append(u["stamps"], 4))), "differ in length"),
        ("short_writers", r(d, **pack(writers=u["writers"][:1])), "differ in length"),
        ("visited_without_visits", r(d, **pack(visits=[])), "differ in length"),
        ("cell_too_large", r(d, **pack(cells=[1, 2, C])), f"outside 0..{C - 1}"),
        ("cell_negative", r(d, **pack(cells=[-1, 2, 3])), f"outside 0..{C - 1}"),
        ("visit_too_large", r(d, **pack(visits=[V])), f"Voronoi cells outside 0..{V - 1}"),
        ("negative_stamp", r(d, **pack(stamps=[4, -1, 4])), "negative stamps"),
        ("negative_writer", r(d, **pack(writers=[0, 0, -2])), "negative stamps or writers"),
    ]


@pytest.mark.parametrize("name, bad, message", malformed(), ids=[c[0] for c in malformed()])
def test_malformed_deltas_are_refused_and_change_nothing(name, bad, message):
    y = MapExchange(C, V)
    # a known peer with some history, and one never heard from
    y.receive("x", good_delta())
    assert y.peer("x").have == 4
    with pytest.raises(ValueError, match="map delta") as info:
        y.receive("x", bad)
    assert message in str(info.value)
    assert y.peer("x").have == 4
    with pytest.raises(ValueError, match="map delta"):
        y.receive("stranger", bad)
    assert "stranger" not in y.peers


def test_a_delta_whose_bytes_are_not_whole_items_is_refused():
    d = good_delta()
    y = MapExchange(C, V)
    with pytest.raises(ValueError):
        y.receive("x", msgspec.structs.replace(d, values=d.values[:-3]))
    assert "x" not in y.peers


def test_the_exchange_survives_a_malformed_delta_between_good_ones():
    x, y = MapExchange(C, V), MapExchange(C, V)
    m0 = empty_map(C, V)
    m1 = record_samples(m0, [1, 2], [0.1, 0.2], 1, A)
    x.note(m0, m1, 1)
    d1 = x.delta("y", m1, 1, 1)
    with pytest.raises(ValueError):
        y.receive("x", msgspec.structs.replace(d1, **pack(cells=[1, C + 7])))
    partial, ack = y.receive("x", d1)
    assert maps_equal(partial, m1) and (ack.upto, ack.have) == (1, 1)


# --------------------------------------------------------------------------- what full maps would cost


@pytest.mark.parametrize("known", [0, 1, 7, 40, C])
def test_full_is_the_size_of_a_first_contact_delta(known):
    x = MapExchange(C, V)
    m0 = empty_map(C, V)
    m = record_samples(m0, np.arange(known), np.linspace(0, 1, known), 3, A)
    if known:
        m = record_visit(m, 1, 3)
    x.note(m0, m, 3)
    d = x.delta("y", m, 3, 3)
    assert d.base == -1
    assert d.full == len(msgspec.json.encode(d))


def test_full_of_a_partial_delta_prices_the_whole_map():
    """``full`` of a small delta is about the size of the whole-map delta at the same version."""
    rng = np.random.default_rng(2)
    x = MapExchange(C, V)
    m = empty_map(C, V)
    for t in range(1, 20):
        before = m
        m = scribble(rng, m, t, A, k=5)
        x.note(before, m, t)
        d = x.delta("y", m, t, t)
        x.acknowledged("y", MapAck(upto=t, have=t), t)
    whole = MapExchange(C, V)
    whole.note(empty_map(C, V), m, 19)
    first = whole.delta("z", m, 19, 19)
    assert d.base == 18 and len(msgspec.json.encode(d)) < 0.5 * d.full
    assert abs(d.full - len(msgspec.json.encode(first))) <= 8  # base and full digits only


def test_the_digest_is_of_the_map_not_of_its_history():
    """Equal maps reached by different histories have equal digests; one entry apart, they differ."""
    rng = np.random.default_rng(11)
    a, xa = empty_map(C, V), MapExchange(C, V)
    for t in range(1, 25):
        cells = rng.choice(C, 8, replace=False)
        new = record_visit(record_samples(a, cells, rng.random(8), t, A), int(rng.integers(V)), t)
        xa.note(a, new, t)
        a = new
    xb = MapExchange(C, V)
    xb.note(empty_map(C, V), merge(empty_map(C, V), a), 1)  # the same map in one step
    assert xa.digest == xb.digest and len(xa.digest) == 32
    c = record_samples(a, [int(np.nonzero(~a.known)[0][0])], [0.5], 99, A)
    xc = MapExchange(C, V)
    xc.note(empty_map(C, V), c, 1)
    assert xc.digest != xa.digest
    assert MapExchange(C, V).digest == "0" * 32  # the empty map
