"""Map merging (§5.4.3) is a join: commutative, associative, idempotent (hypothesis)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from beaconswarm.agents.coverage.maps import CoverageMap, empty_map, maps_equal, merge, record_samples, record_visit, visited_mask

CELLS, VORONOI = 6, 3

slot = st.one_of(
    st.just((np.nan, -1, -1)),
    st.tuples(st.floats(-5, 5, allow_nan=False), st.integers(0, 4), st.integers(0, 2)),
)


@st.composite
def maps(draw):
    slots = draw(st.lists(slot, min_size=CELLS, max_size=CELLS))
    visited = draw(st.lists(st.integers(-1, 9), min_size=VORONOI, max_size=VORONOI))
    value, stamp, writer = zip(*slots)
    return CoverageMap(np.array(value, float), np.array(stamp, np.int64), np.array(writer, np.int64), np.array(visited, np.int64))


@settings(max_examples=300, deadline=None)
@given(maps(), maps())
def test_merge_is_commutative(a, b):
    assert maps_equal(merge(a, b), merge(b, a))


@settings(max_examples=300, deadline=None)
@given(maps(), maps(), maps())
def test_merge_is_associative(a, b, c):
    assert maps_equal(merge(merge(a, b), c), merge(a, merge(b, c)))


@settings(max_examples=200, deadline=None)
@given(maps(), maps())
def test_merge_is_idempotent_and_repeats_are_harmless(a, b):
    assert maps_equal(merge(a, a), a)
    once = merge(a, b)
    assert maps_equal(merge(once, b), once)  # a repeated merge message
    assert maps_equal(merge(once, a), once)


@settings(max_examples=200, deadline=None)
@given(st.lists(maps(), min_size=1, max_size=5), st.randoms(use_true_random=False))
def test_any_delivery_order_gives_the_same_map(ms, rnd):
    def fold(seq):
        out = empty_map(CELLS, VORONOI)
        for m in seq:
            out = merge(out, m)
        return out

    shuffled = list(ms) + [rnd.choice(ms)]  # one duplicated message
    rnd.shuffle(shuffled)
    assert maps_equal(fold(ms), fold(shuffled))


def test_newest_sample_wins_and_visits_keep_the_latest_time():
    m = empty_map(4, 2)
    a = record_samples(m, [0, 1], [1.0, 2.0], t=3, robot=0)
    b = record_samples(m, [1, 2], [5.0, 6.0], t=7, robot=1)
    merged = merge(a, b)
    assert merged.value[:3].tolist() == [1.0, 5.0, 6.0] and np.isnan(merged.value[3])
    assert merged.stamp.tolist() == [3, 7, 7, -1]
    v = merge(record_visit(m, 0, 4), record_visit(record_visit(m, 0, 9), 1, 2))
    assert v.visited.tolist() == [9, 2]
    assert visited_mask(v, 10, memory=3).tolist() == [True, False]
    assert visited_mask(v, 100, memory=None).tolist() == [True, True]


def test_bad_map_input_raises():
    m = empty_map(4, 2)
    with pytest.raises(ValueError, match="shape"):
        merge(m, empty_map(5, 2))
    with pytest.raises(ValueError, match="same length"):
        record_samples(m, [0, 1], [1.0], 0, 0)
    with pytest.raises(ValueError, match="cells"):
        record_samples(m, [9], [1.0], 0, 0)
    with pytest.raises(ValueError, match="Voronoi"):
        record_visit(m, 2, 0)
    with pytest.raises(ValueError, match="grid_cells"):
        empty_map(0, 1)


def test_merge_entries_is_the_merge_of_a_map_holding_only_those_entries():
    """The sparse join robots use for deltas gives exactly the semilattice's merge (in place too)."""
    from beaconswarm.agents.coverage.maps import Entries, merge_entries

    rng = np.random.default_rng(8)
    for _ in range(30):
        m = empty_map(40, 6)
        m = record_samples(m, rng.choice(40, 20, replace=False), rng.integers(0, 3, 20).astype(float), int(rng.integers(1, 4)), 0)
        m = record_visit(m, int(rng.integers(6)), int(rng.integers(0, 5)))
        k = int(rng.integers(0, 15))
        cells = np.sort(rng.choice(40, k, replace=False))
        e = Entries(cells, rng.integers(0, 3, k).astype(float), rng.integers(0, 5, k), rng.integers(0, 3, k),
                    np.array([2, 4]), rng.integers(-1, 6, 2))
        other = empty_map(40, 6)
        other.value[cells], other.stamp[cells], other.writer[cells] = e.values, e.stamps, e.writers
        other.visited[[2, 4]] = e.visited
        out, taken, _ = merge_entries(m, e)
        assert maps_equal(out, merge(m, other))
        # the cells it reports taken are those whose entry is now the delta's
        mine = (out.stamp[cells] == e.stamps) & (out.writer[cells] == e.writers)
        assert set(taken.tolist()) <= set(cells[mine].tolist())
        copy = CoverageMap(m.value.copy(), m.stamp.copy(), m.writer.copy(), m.visited.copy())
        merge_entries(copy, e, inplace=True)
        assert maps_equal(copy, out)
