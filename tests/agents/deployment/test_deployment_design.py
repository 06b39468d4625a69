import numpy as np
import pytest

from beaconswarm.agents import polygon as Pg
from beaconswarm.agents.deployment import design as Dz
from beaconswarm.agents.deployment import params as P

UNIT = Pg.validate_polygon(Pg.UNIT_SQUARE)
ANCHORS = np.asarray(P.ANCHORS)
# a skewed triplet with per-beacon covariances and an extra taken beacon near the far side
SKEW = np.array([[0.30, 0.40], [0.52, 0.47], [0.38, 0.62]])
SKEW_COV = np.array([np.diag([0.01, 0.02]), np.diag([0.015, 0.01]), [[0.02, 0.005], [0.005, 0.01]]])
SKEW_TAKEN = np.vstack([SKEW, [[0.6, 0.3]]])
TIGHT_TAKEN = np.vstack([SKEW, [[0.45, 0.2]]])  # leaves an Omega-bar about 1 cm wide

CASES = [
    (ANCHORS[[0, 1, 2]], P.BEACON_VAR, ANCHORS),
    (ANCHORS[[1, 2, 0]], P.BEACON_VAR, ANCHORS),
    (SKEW, SKEW_COV, SKEW_TAKEN),
    (SKEW[[1, 0, 2]], SKEW_COV[[1, 0, 2]], SKEW_TAKEN),
    (SKEW, SKEW_COV, TIGHT_TAKEN),
]


def brute(tri, cov, taken, algorithm, spacing=1e-3):
    a, b = tri[:2]
    lo, hi = np.maximum(a, b) - P.D_MAX, np.minimum(a, b) + P.D_MAX
    g = np.stack(np.meshgrid(np.arange(lo[0], hi[0], spacing), np.arange(lo[1], hi[1], spacing)), -1).reshape(-1, 2)
    g = g[Dz.acceptable(g, a, b, tri[2], taken, UNIT, P.D_MAX, P.SEPARATION)]
    obj = Dz.objective(g, tri, cov, P.BEARING_VAR, algorithm)[0]
    return g, obj


@pytest.mark.parametrize("algorithm", [4, 5])
@pytest.mark.parametrize("case", range(len(CASES)))
def test_candidate_is_the_minimum_over_omega_bar(algorithm, case):
    tri, cov, taken = CASES[case]
    d = Dz.design_candidate(tri, cov, taken, UNIT, P.D_MAX, P.BEARING_VAR, P.SEPARATION, algorithm)
    g, obj = brute(tri, cov, taken, algorithm)
    assert len(g) > 100
    assert Dz.acceptable(d.position[None], *tri, taken, UNIT, P.D_MAX, P.SEPARATION)[0]
    best = np.min(obj)
    # no point of the 1 mm brute-force grid is better (by more than 0.01 %: the minima lie on
    # Omega-bar's boundary arcs, where the objective is flat and the grid misses the arc), and
    # the search cannot beat the continuum by more than the grid's resolution allows
    assert d.objective <= best * (1 + 1e-4)
    assert d.objective >= best * (1 - 0.02)
    assert d.objective == pytest.approx(Dz.objective(d.position[None], tri, cov, P.BEARING_VAR, algorithm)[0][0])


@pytest.mark.parametrize("algorithm", [4, 5])
def test_candidates_avoid_the_triplets_circle(algorithm):
    for tri, cov, taken in CASES:
        d = Dz.design_candidate(tri, cov, taken, UNIT, P.D_MAX, P.BEARING_VAR, P.SEPARATION, algorithm)
        assert d.position is not None
        assert Dz.circle_distance(d.position, tri) > 0.05 * P.D_MAX
        assert np.isfinite(d.variance)


@pytest.mark.parametrize("case", range(len(CASES)))
def test_each_algorithm_wins_its_own_objective(case):
    tri, cov, taken = CASES[case]
    d4 = Dz.design_candidate(tri, cov, taken, UNIT, P.D_MAX, P.BEARING_VAR, P.SEPARATION, 4)
    d5 = Dz.design_candidate(tri, cov, taken, UNIT, P.D_MAX, P.BEARING_VAR, P.SEPARATION, 5)
    assert d4.variance <= d5.variance * (1 + 1e-4)  # Algorithm 4 is the variance minimum
    o5_at_4 = Dz.objective(d4.position[None], tri, cov, P.BEARING_VAR, 5)[0][0]
    assert d5.objective <= o5_at_4 * (1 + 1e-4)
    # Algorithm 5 never designs nearer to its designer than Algorithm 4 does (beyond the search's
    # resolution): dividing by the distance rewards distance
    assert np.linalg.norm(d5.position - tri[0]) >= np.linalg.norm(d4.position - tri[0]) - 1e-3


def test_empty_omega_bar_gives_no_candidate():
    # designers at the square's bottom edge with the third beacon above: far side is outside
    tri = np.array([[0.3, 0.0], [0.55, 0.0], [0.42, 0.2]])
    d = Dz.design_candidate(tri, P.BEACON_VAR, tri, UNIT, P.D_MAX, P.BEARING_VAR, P.SEPARATION, 5)
    assert d.position is None and d.objective == np.inf


def test_bad_arguments():
    tri = ANCHORS
    with pytest.raises(ValueError, match="algorithm"):
        Dz.design_candidate(tri, 0.01, tri, UNIT, P.D_MAX, P.BEARING_VAR, P.SEPARATION, 3)
    with pytest.raises(ValueError, match="d_max"):
        Dz.design_candidate(tri, 0.01, tri, UNIT, 0.0, P.BEARING_VAR, P.SEPARATION, 4)


def test_singular_distances():
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # circle: centre (0.5, 0.5), r = sqrt(0.5)
    assert Dz.line_distance([0.5, -0.2], tri) == pytest.approx(0.2)
    assert Dz.circle_distance([0.5, 0.5], tri) == pytest.approx(np.sqrt(0.5))
    assert Dz.singular_distance([1.0, 1.0], tri) == pytest.approx(0.0, abs=1e-12)
