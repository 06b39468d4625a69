import numpy as np
import pytest

from agents import polygon as Pg
from agents.deployment import consensus as C
from agents.deployment import node as N
from agents.deployment import params as P
from agents.deployment.design import design_candidate


def anchors_states():
    a = np.asarray(P.ANCHORS)
    cov = P.BEACON_VAR * np.eye(2)
    # each anchor designs with each of its two neighbours, opposite the third (Fig. 29)
    return [N.beacon(i, a[i], cov, [((i + 1) % 3, (i + 2) % 3), ((i + 2) % 3, (i + 1) % 3)]) for i in range(3)]


def run(states, loss, seed, ticks=300):
    """Broadcast radio: every message reaches every other beacon unless dropped."""
    rng = np.random.default_rng(seed)
    inbox = {s.me: [] for s in states}
    deploys = []
    for t in range(ticks):
        out = []
        for i, s in enumerate(states):
            states[i], o = N.beacon_step(s, inbox[s.me])
            out += [(s.me, m) for m in o]
        inbox = {s.me: [] for s in states}
        for src, m in out:
            if isinstance(m, N.Deploy):
                deploys.append(m)
                continue
            for s in states:
                if s.me != src and rng.random() >= loss:
                    inbox[s.me].append(m)
        if not out:
            return states, deploys, t
    return states, deploys, ticks


@pytest.mark.parametrize("loss", [0.0, 0.2, 0.5])
def test_three_anchors_design_three_new_beacons_over_a_lossy_radio(loss):
    states, deploys, t = run(anchors_states(), loss, seed=3)
    assert all(s.finished for s in states)
    assert sorted((d.src, d.partner) for d in deploys) == [(0, 1), (0, 2), (1, 2)]
    a = np.asarray(P.ANCHORS)
    poly = Pg.validate_polygon(Pg.UNIT_SQUARE)
    for d in deploys:
        i, j = d.src, d.partner
        k = 3 - i - j
        own = [design_candidate(a[[m, n, k]], P.BEACON_VAR, a, poly, P.D_MAX, P.BEARING_VAR, P.SEPARATION, 5).position
               for m, n in ((i, j), (j, i))]
        np.testing.assert_allclose(d.position, 0.5 * (own[0] + own[1]), atol=1e-12)
        # both designers hold the same decision, bit for bit
        ai = dict(states[i].agreements)[j].decided
        aj = dict(states[j].agreements)[i].decided
        assert ai == aj


def test_step_is_deterministic():
    r1 = run(anchors_states(), 0.3, seed=9)
    r2 = run(anchors_states(), 0.3, seed=9)
    assert r1[0] == r2[0] and r1[1] == r2[1] and r1[2] == r2[2]


def test_bad_tasks():
    with pytest.raises(ValueError, match="tasks"):
        N.beacon(0, [0, 0], np.eye(2), [(1, 2), (1, 3)])
    with pytest.raises(ValueError, match="tasks"):
        N.beacon(0, [0, 0], np.eye(2), [(0, 2)])


def test_ignores_offers_for_others():
    s = anchors_states()[0]
    s2, out = N.beacon_step(s, [C.Offer(1, 2, (0.0, 0.0), False, False)])
    assert isinstance(out[0], N.Position) and not s2.agreements
