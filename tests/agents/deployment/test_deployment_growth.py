import numpy as np
import pytest

from beaconswarm.agents.deployment import growth as G
from beaconswarm.agents.deployment.grid import triangle_grid
from beaconswarm.agents.deployment.quality import point_variance

CFG = G.Config(per_side=30, budget=30)


@pytest.mark.parametrize("strategy", ["random", "max", "grid"])
def test_growth_is_deterministic_and_consistent(strategy):
    g1 = G.grow(strategy, CFG, seed=11)
    g2 = G.grow(strategy, CFG, seed=11)
    np.testing.assert_array_equal(g1.network.positions, g2.network.positions)
    net = g1.network
    assert len(net) == CFG.budget or g1.covered_at is not None
    for k in range(3, len(net)):
        par = net.parents[k]
        assert (par < k).all() and net.hops[k] == 1 + net.hops[par].max()
        assert np.all(np.linalg.norm(net.positions[par] - net.positions[k], axis=1) <= CFG.self_range + 1e-12)
    # the incrementally kept map is the map of the final network
    full = point_variance(g1.points, net.positions, net.covariances, CFG.bearing_var, CFG.d_max)
    np.testing.assert_allclose(g1.variance, full, rtol=1e-12)
    # the trajectory has one row per beacon count
    assert [r["beacons"] for r in g1.trajectory] == list(range(3, len(net) + 1))


def test_triangle_grid_strategy_deploys_the_grid():
    cfg = G.Config(per_side=30, budget=80)
    g = G.grow("triangle_grid", cfg, seed=0)
    a = np.asarray(cfg.anchors)
    grid, _ = triangle_grid(cfg.polygon, cfg.d_max, origin=a[0], angle=0.0)
    assert g.covered_at == len(grid) == len(g.network)
    d = np.linalg.norm(grid[:, None] - g.network.positions[None], axis=-1)
    assert d.min(axis=1).max() < 1e-9


def test_self_configuring_grows_to_coverage_with_distinct_designers():
    g = G.grow("algorithm5", G.Config(per_side=30, budget=60, loss=0.5), seed=2)
    assert g.covered_at is not None and np.isfinite(g.variance).all()
    for st in g.steps:
        assert st.designers[0] != st.designers[1] and st.consensus_ticks >= 3


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"d_max": 0.0}, "d_max"),
        ({"budget": 2}, "budget"),
        ({"anchors": ((0, 0), (1, 0))}, "anchors"),
        ({"polygon": ((0, 0), (1, 1), (1, 0), (0, 1))}, "not simple"),
    ],
)
def test_bad_configuration(kwargs, match):
    with pytest.raises(ValueError, match=match):
        G.grow("algorithm4", G.Config(**kwargs), seed=0)


def test_unknown_strategy():
    with pytest.raises(ValueError, match="strategy"):
        G.grow("lloyd", CFG, seed=0)
