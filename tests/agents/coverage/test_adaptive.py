"""Density-adaptive tessellation (Gersho's law), Example 5.4.1's visit model, exploration on both (§5.4, §6.3.2)."""

import numpy as np
import pytest
from scipy.special import exp1

from beaconswarm.agents.coverage import params as P
from beaconswarm.agents.coverage.adaptive import (
    VisitModel,
    adaptive_tessellation,
    area_law_exponent,
    cell_means,
    density_weight,
    expected_interest,
    explore,
    gaussian_visit_probability,
    memory_visit_probability,
    visit_rank_correlation,
)
from beaconswarm.agents.coverage.density import thesis_density
from beaconswarm.agents.coverage.exploration import interest
from beaconswarm.agents.coverage.robot import CoverageContext
from beaconswarm.agents.coverage.space import MissionSpace, grid
from beaconswarm.agents.coverage.voronoi import tessellate

SQUARE = MissionSpace.unit_square()
ITERATIONS = 1000  # the thesis's run length (Fig. 58)


@pytest.fixture(scope="module")
def g():
    return grid(SQUARE, P.DEFAULT.grid_spacing)


@pytest.fixture(scope="module")
def runs(g):
    """The §6.3 setting (25 cells, one robot from (0.1, 0.1)): F2 and F3 on the uniform CVT, then,
    with the R-hat of the uniform F3 run (§5.4.2's two phases), on the adaptive CVT."""
    uniform = tessellate(g, P.DEFAULT.exploration.cells, np.random.default_rng(0), P.DEFAULT.exploration.lloyd_iterations)
    out = {"uniform": {"tess": uniform}}
    for s in ("F2", "F3"):
        out["uniform"][s] = explore(CoverageContext(SQUARE, g, uniform, P.DEFAULT, s), thesis_density, P.EXPLORATION_START, ITERATIONS)
    rhat = out["uniform"]["F3"].rhat
    adaptive = adaptive_tessellation(g, P.DEFAULT.exploration.cells, np.random.default_rng(0), rhat)
    out["adaptive"] = {"tess": adaptive, "rhat": rhat}
    for s in ("F2", "F3"):
        out["adaptive"][s] = explore(CoverageContext(SQUARE, g, adaptive, P.DEFAULT, s), thesis_density, P.EXPLORATION_START, ITERATIONS)
    return out


def test_weight_is_floored_power_of_rhat():
    w = density_weight(np.array([0.0, 1.0, 2.0, np.nan]), power=2.0, floor=0.1)
    np.testing.assert_allclose(w, [0.1, 0.1 + 0.9 * 0.25, 1.0, 0.1])
    np.testing.assert_array_equal(density_weight(np.zeros(3)), np.ones(3))  # nothing known: uniform


def test_two_level_density_gives_gersho_area_law(g):
    # w = 1/16 on the left half, 1 on the right: |V| ~ w^(-1/2), so right cells are 4x smaller
    # and hold sqrt(16) / (1 + sqrt(16)) = 0.8 of the generators.
    left = g.centres[:, 0] < 0.5
    values = np.where(left, 1.0, 16.0)
    tess = adaptive_tessellation(g, 60, np.random.default_rng(1), values, power=1.0, floor=0.0)
    exponent = area_law_exponent(tess, density_weight(values, 1.0, 0.0))
    assert exponent == pytest.approx(-0.5, abs=0.1)
    assert np.mean(tess.generators[:, 0] >= 0.5) == pytest.approx(0.8, abs=0.06)
    assert tess.areas.sum() == pytest.approx(1.0)


def test_adaptive_cells_shrink_at_the_peaks_and_stay_sensable(runs):
    tess, rhat = runs["adaptive"]["tess"], runs["adaptive"]["rhat"]
    assert np.all(np.isfinite(rhat))  # the uniform F3 sweep sensed all of Omega
    w = density_weight(rhat)
    assert area_law_exponent(tess, w) == pytest.approx(-0.5, abs=0.1)
    uniform = runs["uniform"]["tess"]
    assert uniform.areas.max() / uniform.areas.min() < 1.5 < 2.0 < tess.areas.max() / tess.areas.min()  # ~ floor^(-1/2) = 3.2
    # §6.3.2: each cell can be completely measured from its centroid (radius < D)
    assert tess.radii.max() < P.DEFAULT.sensing.radius
    peak = int(tess.cell_of(np.array([P.GLOBAL_MAXIMUM]))[0])
    assert tess.areas[peak] < np.median(tess.areas)
    assert cell_means(tess, w)[peak] == pytest.approx(cell_means(tess, w).max(), rel=0.3)


@pytest.mark.parametrize("kind", ["rate", "peak"])
def test_gaussian_visit_model_interest_lower_at_the_centre_by_the_analytic_ratio(kind):
    # A disk r < a around mu and the ring a <= r < b = a sqrt 2 of the same area. With
    # u(r) = exp(-r^2 / 2 sigma^2) and 2 pi r dr = -2 pi sigma^2 du / u, int (1 - P_v) dA over
    # r < R is 2 pi sigma^2 [E1(c u(R)) - E1(c)] for "rate" (c = tau * rate) and
    # pi R^2 - 2 pi sigma^2 (1 - u(R)) for "peak"; the ring is the difference of two disks.
    fine = grid(SQUARE, 0.0025)
    r = np.linalg.norm(fine.centres - 0.5, axis=1)
    a, b, sigma, tau = 0.35, 0.35 * np.sqrt(2.0), 0.25, 100
    labels = np.where(r < a, 0, np.where(r < b, 1, 2))
    model = VisitModel((0.5, 0.5), sigma, 0.01, kind)
    p = gaussian_visit_probability(fine.centres, tau, model)
    assert p.min() >= 0.0 and p.max() <= 1.0
    got = expected_interest(tau, 0, labels, 3, fine.cell_area, p, "F2")
    ua, ub, s2 = np.exp(-a * a / (2 * sigma**2)), np.exp(-b * b / (2 * sigma**2)), sigma**2
    if kind == "rate":
        c = tau * model.rate
        disk, ring = 2 * np.pi * s2 * (exp1(c * ua) - exp1(c)), 2 * np.pi * s2 * (exp1(c * ub) - exp1(c * ua))
    else:
        disk, ring = np.pi * a * a - 2 * np.pi * s2 * (1 - ua), np.pi * (b * b - a * a) - 2 * np.pi * s2 * (ua - ub)
    np.testing.assert_allclose(got[:2], [tau * disk, tau * ring], rtol=2e-3)
    assert got[0] / got[1] == pytest.approx(disk / ring, rel=2e-3)
    assert got[0] / got[1] == pytest.approx({"rate": 0.6806, "peak": 0.4766}[kind], abs=1e-3)


def test_rate_model_depends_on_the_window():
    x = np.array([[0.5, 0.5], [0.0, 0.0]])
    model = VisitModel((0.5, 0.5), 0.25, 0.01)
    np.testing.assert_array_equal(gaussian_visit_probability(x, 0, model), [0.0, 0.0])
    p = gaussian_visit_probability(x, 100, model)
    np.testing.assert_allclose(p, 1 - np.exp(-100 * 0.01 * np.exp(-np.array([0.0, 0.5]) / (2 * 0.25**2))))
    assert gaussian_visit_probability(x, 1e6, model) == pytest.approx([1.0, 1.0])


@pytest.mark.parametrize("strategy", ["F1", "F2", "F3"])
def test_memory_degenerates_to_the_deterministic_interest(runs, g, strategy):
    # Example 5.4.1: with memory P_v is 0/1 per cell and Eq. 42 is exploration.interest (Eqs. 41, 58, 59)
    tess = runs["uniform"]["tess"]
    visited = np.zeros(len(tess.areas), dtype=bool)
    visited[[0, 3, 7]] = True
    d = np.linspace(0.1, 1.0, len(tess.areas))
    got = expected_interest(40, 12, tess.labels, len(tess.areas), g.cell_area, memory_visit_probability(tess, visited), strategy, d)
    np.testing.assert_allclose(got, interest(40, 12, tess.areas, ~visited, strategy, d), rtol=1e-12)


def test_adaptive_tessellation_puts_visits_at_the_peaks(runs):
    # Figs. 58b / 60: peaks visited more often. Per unit area (visits / |V_j|) the rank
    # correlation with R at the centroids is higher on the adaptive CVT, for F2 and F3, and every
    # cell is still visited within the run.
    u, a = runs["uniform"], runs["adaptive"]
    for s in ("F2", "F3"):
        assert u[s].all_visited_at is not None and a[s].all_visited_at is not None
        assert np.all(a[s].visits >= 1)
        rho_u = visit_rank_correlation(u[s].visits, u["tess"], thesis_density)
        rho_a = visit_rank_correlation(a[s].visits, a["tess"], thesis_density)
        assert rho_u < 0.4 < 0.55 < rho_a, (s, rho_u, rho_a)
    # measured, seed 0: F2 uniform 0.15 / adaptive 0.60; F3 0.21 / 0.85; all visited at F2 531 / 375, F3 236 / 238
    assert a["F2"].all_visited_at < u["F2"].all_visited_at


def test_robot_without_memory_does_not_explore(runs, g):
    # The memoryless robot's interest ignores which cells it visited: it keeps returning to a few.
    tess = runs["uniform"]["tess"]
    e = explore(CoverageContext(SQUARE, g, tess, P.DEFAULT, "F2"), thesis_density, P.EXPLORATION_START, ITERATIONS, VisitModel())
    assert e.all_visited_at is None
    assert 1 <= np.count_nonzero(e.visits) <= 5
    assert np.count_nonzero(runs["uniform"]["F2"].visits) == len(tess.areas)


def test_bad_input_raises_naming_the_argument(runs, g):
    tess = runs["uniform"]["tess"]
    x = np.zeros((3, 2))
    with pytest.raises(ValueError, match="sigma"):
        gaussian_visit_probability(x, 1, VisitModel(sigma=0.0))
    with pytest.raises(ValueError, match="sigma"):
        gaussian_visit_probability(x, 1, VisitModel(sigma=-1.0))
    with pytest.raises(ValueError, match="rate"):
        gaussian_visit_probability(x, 1, VisitModel(rate=0.0))
    with pytest.raises(ValueError, match="kind"):
        gaussian_visit_probability(x, 1, VisitModel(kind="normal"))
    with pytest.raises(ValueError, match="centre"):
        gaussian_visit_probability(x, 1, VisitModel(centre=(0.5, 0.5, 0.5)))
    with pytest.raises(ValueError, match="points"):
        gaussian_visit_probability(np.zeros((3, 3)), 1)
    with pytest.raises(ValueError, match="tau"):
        gaussian_visit_probability(x, -1)
    with pytest.raises(ValueError, match="values"):
        adaptive_tessellation(g, 5, np.random.default_rng(0), np.ones(7))
    with pytest.raises(ValueError, match="power"):
        density_weight(np.ones(4), power=0.0)
    with pytest.raises(ValueError, match="floor"):
        density_weight(np.ones(4), floor=1.5)
    with pytest.raises(ValueError, match="values"):
        density_weight(np.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="restarts"):
        adaptive_tessellation(g, 5, np.random.default_rng(0), np.ones(len(g.centres)), restarts=0)
    n, labels = len(tess.areas), tess.labels
    with pytest.raises(ValueError, match="p_visited"):
        expected_interest(5, 0, labels, n, g.cell_area, np.zeros(4), "F2")
    with pytest.raises(ValueError, match="p_visited"):
        expected_interest(5, 0, labels, n, g.cell_area, np.full(len(labels), 2.0), "F2")
    with pytest.raises(ValueError, match="distances"):
        expected_interest(5, 0, labels, n, g.cell_area, np.zeros(len(labels)), "F3", np.ones(n - 1))
    with pytest.raises(ValueError, match="strategy"):
        expected_interest(5, 0, labels, n, g.cell_area, np.zeros(len(labels)), "F4")
    with pytest.raises(ValueError, match="visited"):
        memory_visit_probability(tess, np.zeros(n + 1, dtype=bool))
    with pytest.raises(ValueError, match="visits"):
        visit_rank_correlation(np.ones(n + 1), tess, thesis_density)
    with pytest.raises(ValueError, match="iterations"):
        explore(CoverageContext(SQUARE, g, tess, P.DEFAULT, "F2"), thesis_density, (0.1, 0.1), -1)
    with pytest.raises(ValueError, match="start"):
        explore(CoverageContext(SQUARE, g, tess, P.DEFAULT, "F2"), thesis_density, (1.5, 0.1), 3, VisitModel())
