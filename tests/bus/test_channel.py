"""The radio channel model: loss statistics, bursts, range, partitions, duplicates, determinism."""

import os
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from beaconswarm.bus import channel
from beaconswarm.bus.channel import OUT_OF_RANGE, Link, LinkModel, decide, link_table
from beaconswarm.agents.scenario import Bernoulli, GilbertElliott, NoLoss, Partition, Radio

RUN_SEED = 20261212


def bernoulli_decisions(p: float, n: int, duplicate: float = 0.0, latency: int = 0):
    """Decisions for messages 0..n-1 of a->b over a Bernoulli link built by link_table."""
    radio = Radio(range=1.0, loss=Bernoulli(p=p), duplicate=duplicate, latency=latency)
    table = link_table(np.array([[0.0, 0.0], [0.5, 0.0]]), ["a", "b"], radio)
    link = table["b"]["a"]
    assert link.in_range and link.loss == p and link.latency == latency
    return [decide(RUN_SEED, "a", "b", seq, link) for seq in range(n)]


def test_bernoulli_drop_rate_inside_binomial_99_interval():
    n, p = 20_000, 0.3
    decisions = bernoulli_decisions(p, n)
    dropped = sum(not d.delivered for d in decisions)
    low, high = stats.binom.interval(0.99, n, p)
    assert low <= dropped <= high, (dropped, low, high)
    assert {d.reason for d in decisions if not d.delivered} == {"loss"}
    assert all(d.copies == 0 for d in decisions if not d.delivered)


def test_bernoulli_zero_delivers_all_and_one_delivers_none():
    delivered = bernoulli_decisions(0.0, 5_000, latency=3)
    assert all(d.delivered and d.copies == 1 and d.deliver_tick_offset == 3 for d in delivered)
    assert not any(d.delivered for d in bernoulli_decisions(1.0, 2_000))


def test_duplicates_give_two_copies_at_the_duplicate_rate():
    n, q = 20_000, 0.2
    decisions = bernoulli_decisions(0.0, n, duplicate=q)
    doubled = sum(d.copies == 2 for d in decisions)
    low, high = stats.binom.interval(0.99, n, q)
    assert low <= doubled <= high, (doubled, low, high)
    assert {d.copies for d in decisions} == {1, 2}


def loss_runs(lost: np.ndarray) -> np.ndarray:
    """Lengths of the runs of True in a bool sequence."""
    padded = np.concatenate([[False], lost, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return edges[1::2] - edges[::2]


def test_gilbert_elliott_losses_come_in_bursts_of_mean_length_one_over_p_bg():
    p_gb, p_bg, ticks = 0.05, 0.25, 4_000
    radio = Radio(range=1.0, loss=GilbertElliott(p_gb=p_gb, p_bg=p_bg, loss_good=0.0, loss_bad=1.0))
    ids = ["a", "b", "c"]
    positions = np.array([[0.0, 0.0], [0.3, 0.0], [0.0, 0.3]])
    model = LinkModel(radio, 0.1, np.random.default_rng(5))
    lost = {(s, r): [] for s in ids for r in ids if s != r}
    reasons = set()
    for tick in range(ticks):
        table = model.step(tick, ids, positions)
        for (src, dst), seq in lost.items():
            decision = decide(RUN_SEED, src, dst, tick, table[dst][src])
            seq.append(not decision.delivered)
            if not decision.delivered:
                reasons.add(decision.reason)
    assert reasons == {"burst"}
    runs = np.concatenate([loss_runs(np.array(v)) for v in lost.values()])
    # Runs of the bad state are geometric: mean 1/p_bg, variance (1 - p_bg) / p_bg^2.
    mean, se = 1 / p_bg, np.sqrt((1 - p_bg) / p_bg**2 / len(runs))
    assert abs(runs.mean() - mean) < 3.3 * se, (runs.mean(), mean, se, len(runs))
    # Stationary loss fraction; the chain's autocorrelation lambda inflates the variance.
    pi, lam = p_gb / (p_gb + p_bg), 1 - p_gb - p_bg
    fraction = np.mean([np.mean(v) for v in lost.values()])
    se = np.sqrt(pi * (1 - pi) / (ticks * len(lost)) * (1 + lam) / (1 - lam))
    assert abs(fraction - pi) < 3.3 * se, (fraction, pi, se)


def test_gilbert_elliott_losses_are_burstier_than_bernoulli_at_equal_rate():
    """Same mean loss, but GE loss runs are long and Bernoulli ones are ~1/(1-p)."""
    p_gb, p_bg = 0.05, 0.25
    pi = p_gb / (p_gb + p_bg)
    rng = np.random.default_rng(9)
    bad = np.zeros(500, dtype=bool)
    states = []
    for _ in range(400):
        bad = channel.evolve_gilbert_elliott(bad, p_gb, p_bg, rng)
        states.append(bad)
    states = np.array(states)[50:]  # drop the start (all good) transient
    assert abs(states.mean() - pi) < 0.01
    ge_runs = np.concatenate([loss_runs(col) for col in states.T])
    bernoulli_runs = np.concatenate([loss_runs(col) for col in rng.random(states.shape).T < pi])
    assert abs(ge_runs.mean() - 1 / p_bg) < 0.15
    assert abs(bernoulli_runs.mean() - 1 / (1 - pi)) < 0.05


def brute_force_in_range(positions: np.ndarray, radio_range: float) -> set[tuple[int, int]]:
    n = len(positions)
    return {
        (i, j)
        for i in range(n)
        for j in range(n)
        if i != j and np.hypot(*(positions[i] - positions[j])) <= radio_range
    }


def test_in_range_pairs_match_brute_force_and_are_sorted_by_receiver():
    rng = np.random.default_rng(1)
    positions = rng.random((80, 2)) * 2.0
    pairs = channel.in_range_pairs(positions, 0.4)
    assert set(map(tuple, pairs.tolist())) == brute_force_in_range(positions, 0.4)
    assert len(pairs) == len(set(map(tuple, pairs.tolist())))
    keys = pairs[:, 1] * 1000 + pairs[:, 0]
    assert np.all(np.diff(keys) > 0)
    assert len(channel.in_range_pairs(positions, np.inf)) == 80 * 79


def test_no_radio_message_crosses_beyond_range():
    rng = np.random.default_rng(2)
    ids = [f"a{i}" for i in range(40)]
    radio = Radio(range=0.5, loss=NoLoss())
    model = LinkModel(radio, 0.1, np.random.default_rng(3))
    for tick in range(5):
        positions = rng.random((len(ids), 2)) * 2.0
        table = model.step(tick, ids, positions)
        reach = brute_force_in_range(positions, 0.5)
        for j, dst in enumerate(ids):
            for i, src in enumerate(ids):
                if i == j:
                    continue
                decision = decide(RUN_SEED, src, dst, tick * 100 + i, table[dst][src])
                if (i, j) in reach:
                    assert decision.delivered  # no loss model: every in-range message arrives
                else:
                    assert not decision.delivered and decision.reason == "out_of_range"
                    assert table[dst].get(src) is None
    assert not decide(RUN_SEED, "a", "b", 0, OUT_OF_RANGE).delivered


def test_partitions_cut_exactly_the_cross_group_links():
    ids = [f"a{i}" for i in range(12)]
    west, east = ids[:4], ids[4:8]  # a8..a11 are in no group: one more, implicit group
    radio = Radio(range=np.inf, partitions=(Partition(start=1.0, end=2.0, groups=(tuple(west), tuple(east))),))
    group = {a: 0 for a in west} | {a: 1 for a in east} | {a: 2 for a in ids[8:]}
    positions = np.random.default_rng(4).random((12, 2))
    model = LinkModel(radio, 0.1, np.random.default_rng(0))
    for tick, active in [(0, False), (9, False), (10, True), (19, True), (20, False)]:
        table = model.step(tick, ids, positions)
        for dst in ids:
            for src in ids:
                if src == dst:
                    continue
                link = table[dst][src]
                assert link.in_range
                assert link.partitioned == (active and group[src] != group[dst]), (tick, src, dst)
                decision = decide(RUN_SEED, src, dst, tick, link)
                assert decision.delivered != link.partitioned
                if link.partitioned:
                    assert decision.reason == "partition"


def test_overlapping_partitions_combine():
    ids = ["a", "b", "c", "d"]
    parts = (
        Partition(start=0.0, end=1.0, groups=(("a", "b"), ("c", "d"))),
        Partition(start=0.0, end=1.0, groups=(("a", "c"),)),
    )
    labels = channel.partition_labels(parts, ids, 0, 0.1)
    # a is with b in the first and with c in the second: connected to neither.
    assert len(set(labels.tolist())) == 4
    assert channel.partition_labels(parts, ids, 10, 0.1) is None


def test_dense_and_sparse_gilbert_elliott_state_give_the_same_table():
    ids = ["a", "b", "c"]
    positions = np.array([[0.0, 0.0], [0.2, 0.0], [5.0, 5.0]])
    radio = Radio(range=1.0, loss=GilbertElliott(p_gb=0.1, p_bg=0.1, loss_good=0.01, loss_bad=0.7))
    dense = np.zeros((3, 3), dtype=bool)
    dense[0, 1] = True  # a -> b is bad
    table = link_table(positions, ids, radio, bad=dense, labels=[["a"]])
    assert table["b"]["a"] == Link(in_range=True, partitioned=True, loss=0.7, burst=True)
    assert table["a"]["b"] == Link(in_range=True, partitioned=True, loss=0.01, burst=False)
    assert dict(table["c"]) == {} and table["c"]["a"] == OUT_OF_RANGE
    sparse = link_table(positions, ids, radio, bad=np.array([False, True]), labels=np.array([0, 1, 1]))
    assert dict(sparse["b"]) == dict(table["b"]) and dict(sparse["a"]) == dict(table["a"])


def test_link_model_is_a_function_of_its_seed():
    ids = [f"a{i}" for i in range(30)]
    radio = Radio(range=0.4, loss=GilbertElliott(p_gb=0.2, p_bg=0.3))

    def run(seed):
        model = LinkModel(radio, 0.1, np.random.default_rng(seed))
        walk = np.random.default_rng(7)
        return [model.step(k, ids, walk.random((30, 2))).burst.copy() for k in range(20)]

    a, b, c = run(1), run(1), run(2)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_decide_is_pure_and_depends_on_every_argument():
    link = Link(in_range=True, loss=0.5, duplicate=0.5)
    base = [decide(RUN_SEED, "a", "b", seq, link) for seq in range(200)]
    assert base == [decide(RUN_SEED, "a", "b", seq, link) for seq in range(200)]
    for other in (
        [decide(RUN_SEED + 1, "a", "b", seq, link) for seq in range(200)],
        [decide(RUN_SEED, "c", "b", seq, link) for seq in range(200)],
        [decide(RUN_SEED, "a", "c", seq, link) for seq in range(200)],
        [decide(RUN_SEED, "a", "b", seq + 1, link) for seq in range(200)],
    ):
        assert other != base


CHILD = """
import sys
from beaconswarm.bus.channel import Link, decide
link = Link(in_range=True, loss=0.4, burst=True, latency=2, duplicate=0.3)
for seq in range(300):
    d = decide(12345, "robot-1", "beacon.7", seq, link)
    print(int(d.delivered), d.reason, d.copies, d.deliver_tick_offset)
"""


@pytest.mark.parametrize("hash_seed", ["1", "987654"])
def test_decide_is_the_same_in_another_process(hash_seed):
    env = dict(os.environ, PYTHONHASHSEED=hash_seed)
    child = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=env, timeout=60, check=True)
    link = Link(in_range=True, loss=0.4, burst=True, latency=2, duplicate=0.3)
    here = []
    for seq in range(300):
        d = decide(12345, "robot-1", "beacon.7", seq, link)
        here.append(f"{int(d.delivered)} {d.reason} {d.copies} {d.deliver_tick_offset}")
    assert child.stdout.splitlines() == here
    assert {"1 None 1 2", "1 None 2 2", "0 burst 0 0"} == set(here)
