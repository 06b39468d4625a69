import math

import numpy as np
import pytest

from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment.network import self_localize
from beaconswarm.agents.deployment.refine import (
    corridor,
    corridor_anchors,
    corridor_network,
    frame_covariance,
    refine_anchors,
    refine_network,
    refine_step,
)

BV = P.BEARING_VAR


def bearing(p, q):
    return math.atan2(q[1] - p[1], q[0] - p[0])


def strip(columns=6):
    """A two-row triangle lattice along x (side 0.25 m), in deployment order; the first three are anchors."""
    h = 0.25 * math.sqrt(3) / 2
    pts = [(0.25 * i + 0.125 * r, h * r) for i in range(columns) for r in (0, 1)]
    pts = np.array(sorted(pts, key=lambda p: (p[0], p[1])))
    anchors = np.zeros(len(pts), dtype=bool)
    anchors[:3] = True
    return pts, anchors


def all_bearings(truth, rng=None, var=BV, reach=P.SELF_RANGE):
    out = {}
    for i, p in enumerate(truth):
        for j, q in enumerate(truth):
            if i != j and np.linalg.norm(p - q) <= reach + 1e-9:
                out[(i, j)] = bearing(p, q) + (0.0 if rng is None else rng.normal(0, math.sqrt(var)))
    return out


def test_noise_free_network_is_a_fixed_point():
    truth, anchors = strip()
    cov = np.broadcast_to(0.01 * np.eye(2), (len(truth), 2, 2)).copy()
    trace = []
    res = refine_network(truth, truth, cov, anchors, all_bearings(truth), BV, trace=trace)
    np.testing.assert_allclose(res.beliefs, truth, atol=1e-9)
    assert all(row["skipped"] == 0 for row in trace)
    # and one step alone, with a prior, from the truth
    me = truth[5]
    nb = {j: (truth[j], 0.003 * np.eye(2)) for j in (1, 2, 3, 7)}
    step = refine_step(me, (me, 0.01 * np.eye(2)), nb, {j: bearing(me, truth[j]) for j in nb},
                       {j: bearing(truth[j], me) for j in nb}, BV)
    np.testing.assert_allclose(step.position, me, atol=1e-12)
    assert step.residual < 1e-20 and step.directions == 4


def test_step_reduces_error():
    rng = np.random.default_rng(1)
    truth, _ = strip()
    me, nbrs = truth[6], [2, 3, 4, 5, 7, 8, 9]
    errs = []
    for _ in range(200):
        start = me + rng.normal(0, 0.1, 2)
        nb = {j: (truth[j], 1e-4 * np.eye(2)) for j in nbrs}
        out = {j: bearing(me, truth[j]) + rng.normal(0, math.sqrt(BV)) for j in nbrs}
        res = refine_step(start, None, nb, out, {}, BV)
        errs.append((np.linalg.norm(start - me), np.linalg.norm(res.position - me)))
    before, after = np.array(errs).T
    assert np.median(after) < 0.2 * np.median(before)


def hop_by_hop(truth, anchors, rng):
    """Each beacon triangulates from the previous three (a triangle of the strip), as deployed."""
    belief = truth.copy()
    cov = np.broadcast_to(P.BEACON_VAR * np.eye(2), (len(truth), 2, 2)).copy()
    for k in np.flatnonzero(~anchors):
        par = [k - 3, k - 2, k - 1]
        belief[k], cov[k] = self_localize(truth[k], truth[par], belief[par], cov[par], BV, rng)
    return belief, cov


def test_network_refinement_reduces_error():
    truth, anchors = strip(8)
    rms = lambda b: np.sqrt(np.mean(np.sum((b - truth) ** 2, axis=1)))  # noqa: E731
    before, after = [], []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        belief, cov = hop_by_hop(truth, anchors, rng)
        trace = []
        res = refine_network(truth, belief, cov, anchors, all_bearings(truth, rng), BV, trace=trace)
        assert 0 < res.rounds < 40 and res.rounds == max(r["round"] for r in trace if r["broadcasts"])
        before.append(rms(belief))
        after.append(rms(res.beliefs))
    assert np.median(after) < 0.3 * np.median(before)


def test_step_covariance_matches_monte_carlo():
    """Neighbours with independent (anisotropic) errors: the spread of the step is its covariance."""
    rng = np.random.default_rng(3)
    me = np.array([0.3, 0.2])
    nb_true = {1: np.array([0.1, 0.05]), 2: np.array([0.55, 0.1]), 3: np.array([0.35, 0.45]), 4: np.array([0.05, 0.35])}
    nb_cov = {
        1: np.diag([4e-4, 1e-4]),
        2: np.array([[2e-4, 1e-4], [1e-4, 3e-4]]),
        3: 1e-4 * np.eye(2),
        4: np.diag([1e-5, 5e-4]),
    }
    est, pred = [], []
    for _ in range(2000):
        nb = {j: (nb_true[j] + rng.multivariate_normal(np.zeros(2), nb_cov[j]), nb_cov[j]) for j in nb_true}
        out = {j: bearing(me, nb_true[j]) + rng.normal(0, math.sqrt(BV)) for j in nb_true}
        inn = {j: bearing(nb_true[j], me) + rng.normal(0, math.sqrt(BV)) for j in (1, 3)}
        res = refine_step(me + rng.normal(0, 0.02, 2), None, nb, out, inn, BV)
        est.append(res.position)
        pred.append(res.covariance)
    emp = np.cov(np.array(est).T)
    want = np.median(pred, axis=0)
    assert np.trace(emp) == pytest.approx(np.trace(want), rel=0.1)
    np.testing.assert_allclose(emp, want, atol=0.15 * np.trace(want))
    assert np.linalg.norm(np.mean(est, axis=0) - me) < 0.1 * math.sqrt(np.trace(emp))


def test_both_bearings_of_a_pair_merge():
    truth, _ = strip()
    me = truth[6]
    nb = {j: (truth[j], np.zeros((2, 2))) for j in (2, 3, 4)}  # exact: merging only rescales the weights
    start = me + np.array([0.03, -0.02])
    out = {j: bearing(me, truth[j]) + 0.01 for j in nb}
    only_in = refine_step(start, None, nb, {}, {j: a + math.pi for j, a in out.items()}, BV)
    only_out = refine_step(start, None, nb, out, {}, BV)
    both = refine_step(start, None, nb, out, {j: a + math.pi for j, a in out.items()}, BV)
    np.testing.assert_allclose(only_in.position, only_out.position, atol=1e-12)
    np.testing.assert_allclose(both.position, only_out.position, atol=1e-9)
    assert np.trace(both.covariance) < np.trace(only_out.covariance)


def test_degenerate_inputs_return_none():
    me = np.array([0.0, 0.0])
    cov = 1e-4 * np.eye(2)
    one = {1: (np.array([0.2, 0.0]), cov)}
    assert refine_step(me, None, one, {1: 0.0}, {}, BV) is None
    collinear = {1: (np.array([0.2, 0.0]), cov), 2: (np.array([0.4, 0.0]), cov)}
    assert refine_step(me, None, collinear, {1: 0.0, 2: 0.0}, {}, BV) is None
    good = {1: (np.array([0.2, 0.0]), cov), 2: (np.array([0.0, 0.2]), cov)}
    angles = {1: 0.0, 2: math.pi / 2}
    assert refine_step([np.nan, 0.0], None, good, angles, {}, BV) is None
    assert refine_step(me, None, good, angles, {}, 0.0) is None
    assert refine_step(me, (me, np.zeros((2, 2))), good, angles, {}, BV) is None
    assert refine_step(me, None, {}, {}, {}, BV) is None
    # a neighbour without any bearing, or with a broken packet, is ignored, not fatal
    broken = {**good, 3: (np.array([np.nan, 1.0]), cov), 4: (np.array([0.1, 0.1]), cov)}
    res = refine_step(me, None, broken, angles, {}, BV)
    assert res is not None and res.directions == 2
    # an anchor's prior alone is enough
    alone = refine_step(me, (me + 0.01, 0.01 * np.eye(2)), {}, {}, {}, BV)
    np.testing.assert_allclose(alone.position, me + 0.01, atol=1e-12)


def test_a_neighbour_believed_behind_is_recovered():
    truth, _ = strip()
    me = truth[6]
    nb = {j: (truth[j], 1e-4 * np.eye(2)) for j in (2, 3, 4, 7, 8, 9)}
    out = {j: bearing(me, truth[j]) for j in nb}
    far = me + np.array([3.0, -40.0])  # a transient far-off estimate
    res = refine_step(far, None, nb, out, {}, BV)
    np.testing.assert_allclose(res.position, me, atol=1e-9)


def test_anchor_cluster_keeps_the_bearings_shape_and_the_priors_frame():
    rng = np.random.default_rng(4)
    truth = corridor_anchors()
    prior = truth + rng.normal(0, 0.1, truth.shape)
    cov = np.broadcast_to(P.BEACON_VAR * np.eye(2), (3, 2, 2))
    x, rel = refine_anchors(prior, cov, all_bearings(truth), BV)
    def shape_error(y):  # largest bearing difference from the true triangle (0 for a similar one)
        return max(abs(math.remainder(bearing(y[i], y[j]) - bearing(truth[i], truth[j]), 2 * math.pi))
                   for i in range(3) for j in range(3) if i != j)

    # exact bearings: the refined triangle is nearly similar to the true one (the priors pull a little)
    assert shape_error(x) < 0.02 * shape_error(prior)
    # and its centroid and size are the priors' (least squares over translation and scale)
    np.testing.assert_allclose(x.mean(axis=0), prior.mean(axis=0), atol=1e-6)
    c = truth.mean(axis=0)
    scale = np.sum((prior - prior.mean(axis=0)) * (truth - c)) / np.sum((truth - c) ** 2)
    assert np.sum((x - x.mean(axis=0)) ** 2) == pytest.approx(scale**2 * np.sum((truth - c) ** 2), rel=1e-2)
    assert np.all(np.trace(rel, axis1=1, axis2=2) < 1e-2 * P.BEACON_VAR)  # a few mm against 0.1 m


def test_frame_covariance_is_the_spread_of_the_refined_network():
    """Noisy anchors, accurate bearings: the world-frame error is the frame's, and predicted."""
    rng = np.random.default_rng(5)
    truth, anchors = strip(6)
    cov = np.broadcast_to(1e-4 * np.eye(2), (len(truth), 2, 2)).copy()
    cov[anchors] = P.BEACON_VAR * np.eye(2)
    c = truth[anchors].mean(axis=0)
    spread = np.sum((truth[anchors] - c) ** 2)
    iso = P.BEACON_VAR / 3 * np.eye(2) + P.BEACON_VAR / spread * np.outer(truth[-1] - c, truth[-1] - c)
    np.testing.assert_allclose(frame_covariance(truth[-1:], truth[anchors], P.BEACON_VAR)[0], iso, rtol=1e-9)
    errs, preds = [], []
    for _ in range(150):
        belief = truth.copy()
        belief[anchors] += rng.normal(0, math.sqrt(P.BEACON_VAR), (3, 2))
        res = refine_network(None, belief, cov, anchors, all_bearings(truth, rng, var=1e-6), 1e-6)
        errs.append(res.beliefs[-1] - truth[-1])
        preds.append(res.covariances[-1] + frame_covariance(res.beliefs[-1:], res.beliefs[anchors], P.BEACON_VAR)[0])
    emp = np.cov(np.array(errs).T)
    assert np.trace(emp) == pytest.approx(np.trace(np.mean(preds, axis=0)), rel=0.3)


def test_lossy_radio_reaches_the_same_estimates():
    rng = np.random.default_rng(6)
    truth, anchors = strip(8)
    belief = truth + np.where(anchors[:, None], 0.0, rng.normal(0, 0.05, truth.shape))
    cov = np.broadcast_to(0.05**2 * np.eye(2), (len(truth), 2, 2)).copy()
    cov[anchors] = P.BEACON_VAR * np.eye(2)
    bearings = all_bearings(truth, rng)
    clean = refine_network(truth, belief, cov, anchors, bearings, BV, tol=1e-6)
    lossy = refine_network(truth, belief, cov, anchors, bearings, BV, tol=1e-6, loss=0.4, heartbeat=4,
                           rng=np.random.default_rng(7))
    np.testing.assert_allclose(lossy.beliefs, clean.beliefs, atol=1e-4)
    assert lossy.rounds > clean.rounds


@pytest.fixture(scope="module")
def corridor_net():
    return corridor_network()


def test_corridor_network(corridor_net):
    a = corridor_anchors()
    assert np.all((a[:, 1] > 0) & (a[:, 1] < 0.3))
    assert len(corridor_net) >= 25 and corridor_net.hops.max() >= 15


def test_noise_free_corridor_is_a_fixed_point(corridor_net):
    truth, anchors = corridor_net.positions, corridor_net.hops == 0
    cov = corridor_net.covariances.copy()
    cov[anchors] = P.BEACON_VAR * np.eye(2)
    res = refine_network(truth, truth, cov, anchors, all_bearings(truth), BV)
    np.testing.assert_allclose(res.beliefs, truth, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_corridor_refinement_halves_the_error(corridor_net, seed):
    """Anchors believed where they are: the refinement removes the hop-by-hop drift."""
    m = corridor(seed, anchor_error=False, per_side=30, network=corridor_net)
    assert m["refined"]["rms_m"] <= 0.5 * m["unrefined"]["rms_m"]
    assert m["refined"]["far_m"] <= 0.5 * m["unrefined"]["far_m"]
    assert m["refined"]["fraction_below"] > m["unrefined"]["fraction_below"]
    assert m["rounds"] < 60 and m["bearings"] > 10 * m["beacons"]


def test_corridor_with_anchors_drawn_from_their_prior(corridor_net):
    """The anchors' frame error stays (no sensing here observes it); the median seed still halves."""
    runs = [corridor(s, per_side=20, network=corridor_net) for s in range(5)]
    ratio = [m["refined"]["rms_m"] / m["unrefined"]["rms_m"] for m in runs]
    assert np.median(ratio) <= 0.5 and max(ratio) < 1.0
    # the world-frame covariances are honest on the median beacon, the frame-relative ones are not
    assert 0.3 < np.median([m["refined_world"]["nees"] for m in runs]) < 3.0
    assert np.median([m["refined"]["nees"] for m in runs]) > 10.0
