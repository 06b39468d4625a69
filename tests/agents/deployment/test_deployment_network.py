import numpy as np
import pytest

from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment.network import Network, self_localize
from beaconswarm.agents.deployment.quality import triplet_covariance
from beaconswarm.agents.localization import total_covariance, bearings_to


@pytest.mark.parametrize("anchors", [[[0, 0], [1, 0]], [[0, 0]], [[0, 0, 0], [1, 0, 0], [0, 1, 0]]])
def test_fewer_than_three_anchors(anchors):
    with pytest.raises(ValueError, match="anchors"):
        Network.from_anchors(anchors, 0.01)


def test_hops_and_carried_covariance():
    net = Network.from_anchors(P.ANCHORS, P.BEACON_VAR)
    p = np.array([0.5, 0.25])
    cov, tri = net.localize_at(p, P.BEARING_VAR, P.SELF_RANGE)
    assert sorted(tri.tolist()) == [0, 1, 2]
    want = total_covariance(net.positions[tri], bearings_to(np.r_[p, 0.0], net.positions[tri]), P.BEACON_VAR, P.BEARING_VAR)
    np.testing.assert_allclose(cov, want[:2, :2], rtol=1e-12)
    k = net.add(p, cov, tri)
    assert net.hops[k] == 1
    q = np.array([0.6, 0.2])
    cov2, tri2 = net.localize_at(q, P.BEARING_VAR, P.SELF_RANGE)
    k2 = net.add(q, cov2, tri2)
    assert net.hops[k2] == (2 if k in tri2 else 1)
    # the inherited uncertainty: a beacon localized from a noisier one is noisier than with anchors
    trip = np.array([0, 1, k])
    own = triplet_covariance(q[None], net.positions[trip][None], net.covariances[trip][None], P.BEARING_VAR)[0]
    as_if_anchor = triplet_covariance(q[None], net.positions[trip][None], np.broadcast_to(P.BEACON_VAR * np.eye(2), (1, 3, 2, 2)), P.BEARING_VAR)[0]
    assert (np.trace(own) > np.trace(as_if_anchor)) == (np.trace(net.covariances[k]) > 2 * P.BEACON_VAR)


def test_out_of_range_point_cannot_localize():
    net = Network.from_anchors(P.ANCHORS, P.BEACON_VAR)
    assert net.localize_at([0.02, 0.98], P.BEARING_VAR, P.SELF_RANGE) == (None, None)


def test_self_localize_matches_its_predicted_covariance():
    """Small noise: the Monte Carlo spread of the self-localization equals its covariance."""
    rng = np.random.default_rng(0)
    nb = np.asarray(P.ANCHORS)
    truth = np.array([0.5, 0.3])
    n, var = 50_000, 1e-6
    belief_nb = nb + rng.normal(0, np.sqrt(var), (n, 3, 2))
    est, cov = self_localize(np.broadcast_to(truth, (n, 2)), nb, belief_nb, np.broadcast_to(var * np.eye(2), (n, 3, 2, 2)), var, rng)
    emp = np.cov((est - truth).T)
    np.testing.assert_allclose(emp, np.median(cov, axis=0), rtol=0.05, atol=1e-3 * np.trace(emp))
    # ToTal is nonlinear: a second-order bias remains, small against the spread at this noise
    assert np.linalg.norm(est.mean(axis=0) - truth) < 0.05 * np.sqrt(np.trace(emp))
