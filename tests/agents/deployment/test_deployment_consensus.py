import numpy as np
import pytest

from beaconswarm.agents.deployment import consensus as C


def lossy_run(a, b, loss, rng, step=C.step, make=C.start, ticks=500, duplicate=0.0):
    """An independent channel: each message dropped with `loss`, duplicated with `duplicate`,
    delivered next tick in a shuffled order."""
    nodes = {0: make(0, 1, a), 1: make(1, 0, b)}
    inbox = {0: [], 1: []}
    sent = delivered = 0
    for tick in range(ticks):
        out = []
        for i in (0, 1):
            nodes[i], o = step(nodes[i], inbox[i])
            out += o
        sent += len(out)
        inbox = {0: [], 1: []}
        for m in out:
            if rng.random() >= loss:
                copies = 2 if rng.random() < duplicate else 1
                inbox[m.dst] += [m] * copies
                delivered += copies
        for i in (0, 1):
            rng.shuffle(inbox[i])
        if not out:
            return nodes, tick, sent, delivered
    return nodes, ticks, sent, delivered


@pytest.mark.parametrize("loss", [0.0, 0.2, 0.5])
def test_both_designers_agree_exactly_on_the_average_under_loss(loss):
    rng = np.random.default_rng(42)
    ticks = []
    for _ in range(200):
        a, b = rng.random(2), rng.random(2)
        nodes, t, sent, delivered = lossy_run(a, b, loss, rng, duplicate=0.1)
        assert nodes[0].done and nodes[1].done
        x0, x1 = np.asarray(nodes[0].decided), np.asarray(nodes[1].decided)
        assert np.max(np.abs(x0 - x1)) <= 1e-9
        assert np.max(np.abs(x0 - 0.5 * (a + b))) <= 1e-12
        ticks.append(t)
    if loss == 0.0:
        # lossless: offer, acknowledgement, final acknowledgement; then silence
        assert set(ticks) == {3}
    else:
        assert np.mean(ticks) > 3


def test_message_count_without_loss():
    nodes, t, sent, delivered = lossy_run([0, 0], [1, 1], 0.0, np.random.default_rng(0))
    # tick 0: two offers; tick 1: two offers with "have yours"; tick 2: two final acks; tick 3: none
    assert sent == delivered == 6


def test_plain_averaging_settles_on_a_random_point_under_loss():
    rng = np.random.default_rng(1)
    off = []
    for _ in range(100):
        a, b = rng.random(2), rng.random(2)
        nodes, *_ = lossy_run(a, b, 0.5, rng, step=C.naive_step, make=lambda i, j, v: C.NaiveState(i, j, tuple(v)), ticks=60)
        x0, x1 = np.asarray(nodes[0].value), np.asarray(nodes[1].value)
        assert np.max(np.abs(x0 - x1)) < 1e-6  # they do converge ...
        off.append(np.linalg.norm(x0 - 0.5 * (a + b)))
    assert np.mean(off) > 0.02  # ... but not to the average


def test_simulate_is_deterministic_and_counts_messages():
    runs = []
    for _ in range(2):
        rng = np.random.default_rng(7)
        states, trace, sent = C.simulate([C.start(0, 1, [0.0, 0.0]), C.start(1, 0, [1.0, 2.0])], C.step, 0.5, rng, 100)
        runs.append((trace, sent))
        assert all(s.done for s in states)
        np.testing.assert_array_equal(trace[-1, 0], [0.5, 1.0])
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]


def test_ignores_strangers_and_bad_input():
    s = C.start(0, 1, [0.0, 0.0])
    s2, out = C.step(s, [C.Offer(5, 0, (9.0, 9.0), False, False), C.Offer(1, 3, (9.0, 9.0), False, False)])
    assert s2.decided is None and len(out) == 1
    with pytest.raises(ValueError, match="peer"):
        C.start(2, 2, [0, 0])
    with pytest.raises(ValueError, match="value"):
        C.start(0, 1, [np.nan, 0])
    with pytest.raises(ValueError, match="loss"):
        C.simulate([s], C.step, 1.0, np.random.default_rng(0), 10)
