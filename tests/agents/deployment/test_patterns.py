import numpy as np
import pytest
from scipy.spatial import cKDTree

from beaconswarm.agents.deployment import grid as G
from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment import patterns as Pt

NEIGHBOURS = {"triangle": 6, "square": 4, "hexagonal": 3}
VORONOI_CIRCUMRADIUS = {"triangle": 1 / np.sqrt(3), "square": 1 / np.sqrt(2), "hexagonal": 1.0}
"""Farthest point of a beacon's Voronoi cell, in units of a: hexagon, square, and for the
honeycomb the triangle spanned by the centres of the three hexagons around the vertex."""


@pytest.mark.parametrize("name", Pt.PATTERNS)
@pytest.mark.parametrize("a", [0.1, 0.137, 0.25])
def test_count_in_the_unit_square_is_density_within_the_border_strip(name, a):
    """Every beacon's Voronoi cell (area 1 / rho) lies within R of it, so N / rho is between the
    area of the box shrunk by R and the area of the box grown by R (Minkowski sum with a disc)."""
    b = Pt.pattern(name, a)
    assert b.shape[1] == 2 and np.all((b >= -1e-12) & (b <= 1 + 1e-12))
    rho, r = Pt.density(name, a), VORONOI_CIRCUMRADIUS[name] * a * (1 + 1e-6)
    assert (1 - 2 * r) ** 2 <= len(b) / rho <= 1 + 4 * r + np.pi * r**2


@pytest.mark.parametrize("name", Pt.PATTERNS)
def test_analytic_density_matches_a_count_over_a_large_region(name):
    a = 0.1
    b = Pt.pattern(name, a, ((-10.0, -10.0), (10.0, 10.0)))
    # border strip: 4 * 20 m * R / 400 m^2 <= 1 % for R <= a
    assert len(b) / 400.0 == pytest.approx(Pt.density(name, a), rel=0.011)


def test_density_formulas_and_inverse():
    a = 0.2
    assert Pt.density("triangle", a) == pytest.approx(2 / (np.sqrt(3) * a**2), rel=1e-15)
    assert Pt.density("triangle", a) == pytest.approx(G.lattice_density(a), rel=1e-15)
    assert Pt.density("square", a) == pytest.approx(1 / a**2, rel=1e-15)
    assert Pt.density("hexagonal", a) == pytest.approx(4 / (3 * np.sqrt(3) * a**2), rel=1e-15)
    for name in Pt.PATTERNS:
        for rho in (3.0, 24.0, 1e4):
            assert Pt.density(name, Pt.spacing_for_density(name, rho)) == pytest.approx(rho, rel=1e-12)


@pytest.mark.parametrize("name", Pt.PATTERNS)
@pytest.mark.parametrize("a", [0.07, 0.1, 0.25])
def test_nearest_neighbours_are_spacing_apart_with_the_pattern_s_count(name, a):
    b = Pt.pattern(name, a, ((0.0, 0.0), (2.0, 1.5)))
    d, _ = cKDTree(b).query(b, 2)
    np.testing.assert_allclose(d[:, 1], a, rtol=0, atol=1e-12)
    interior = np.all((b > a * 1.5) & (b < np.array([2.0, 1.5]) - a * 1.5), axis=1)
    assert interior.sum() >= 3
    at_a = cKDTree(b).query_ball_point(b[interior], a * (1 + 1e-9), return_length=True) - 1
    assert np.all(at_a == NEIGHBOURS[name])
    # and nothing else within 1.4 a: the next shell is at sqrt(3) a, sqrt(2) a, sqrt(3) a
    second = cKDTree(b).query_ball_point(b[interior], a * 1.4, return_length=True) - 1
    assert np.all(second == NEIGHBOURS[name])


def test_triangle_pattern_is_the_grid_module_s_lattice():
    box = [(0, 0), (1, 0), (1, 1), (0, 1)]
    np.testing.assert_array_equal(Pt.pattern("triangle", 0.1), G.lattice(box, 0.1, origin=(0.0, 0.0)))


def test_bounds_are_respected_and_include_their_border():
    b = Pt.square_grid(0.25, ((1.0, 2.0), (2.0, 2.5)))
    assert len(b) == 5 * 3
    np.testing.assert_allclose(b.min(axis=0), [1.0, 2.0])
    np.testing.assert_allclose(b.max(axis=0), [2.0, 2.5])
    h = Pt.hexagonal_grid(0.1, ((0.5, 0.5), (1.5, 1.0)))
    assert len(h) > 30 and np.all((h >= [0.5, 0.5]) & (h <= np.array([1.5, 1.0]) + 1e-12))


@pytest.mark.parametrize("name", Pt.PATTERNS)
def test_coverage_density_is_where_every_point_first_sees_three_beacons(name):
    """Example 4.3.1 measured: the triangle grid needs the fewest beacons per m^2 for 3 within d_max."""
    rho = Pt.coverage_density(name, P.D_MAX)
    below, above = Pt.quality_versus_density([name], [0.85 * rho, 1.01 * rho], per_side=40).covered[0]
    assert below < 0.99
    assert above == 1.0
    c = {n: Pt.coverage_density(n, 1.0) for n in Pt.PATTERNS}
    assert c["triangle"] < c["square"] < c["hexagonal"]
    np.testing.assert_allclose([c["triangle"], c["square"], c["hexagonal"]], [2 / np.sqrt(3), 1.25, 7 / (3 * np.sqrt(3))])


@pytest.fixture(scope="module")
def curves():
    return Pt.quality_versus_density(densities=(19.0, 24.0, 32.0, 48.0, 64.0), per_side=40)


def test_quality_versus_density_shapes_and_determinism(curves):
    assert curves.names == Pt.PATTERNS
    for f in ("spacing", "mean_variance", "median_variance", "U", "fraction_below", "covered"):
        assert getattr(curves, f).shape == (3, 5)
    for i, name in enumerate(Pt.PATTERNS):
        np.testing.assert_allclose(curves.spacing[i], [Pt.spacing_for_density(name, r) for r in curves.densities])
    again = Pt.quality_versus_density(densities=(24.0,), per_side=40)
    np.testing.assert_array_equal(again.mean_variance[:, 0], curves.mean_variance[:, 1])


def test_variance_falls_as_density_grows(curves):
    """Docstring of `quality_versus_density`: more beacons within d_max, and a smaller bearing term."""
    assert np.all(np.diff(curves.mean_variance, axis=1) < 0)
    # from 24 to 64 per m^2 every pattern gains at least 5 %
    assert np.all(curves.mean_variance[:, -1] < 0.95 * curves.mean_variance[:, 1])
    # the floor is the beacons' own uncertainty, sigma_B^2 = 0.01 m^2 shrunk by the best geometry
    assert np.all((curves.mean_variance[:, 1:] > 0.6 * P.BEACON_VAR) & (curves.mean_variance[:, 1:] < P.BEACON_VAR))


def test_at_equal_density_the_triangle_grid_is_best_in_the_worst_case(curves):
    """The ordering triangle < square < hexagonal, where it is clear.

    rho = 19 per m^2 lies between the triangle's coverage density (18.5) and the square's (20.0):
    only the triangle grid covers the square (the others' holes count as the 1 m^2 cap), so its
    mean is at least twice lower. At rho = 24 all three cover; the worst point's variance (U,
    Eq. 30) is still ordered, with margins > 15 % (measured 0.0090, 0.0111, 0.0192 m^2).

    Why: a point is localized from a triangle of beacons around it, and the beacon-error term of
    its variance (the dominant one, sigma_B^2 = 0.01 m^2) depends on that triangle's shape
    relative to the point, not on its size. The triangle grid's cells are equilateral triangles
    with all three vertices within a <= d_max of any point inside. The square grid's roundest
    triangles are right isosceles halves of a cell, and the honeycomb has no triangle of mutually
    adjacent beacons at all. So their worst points lie beside the middle of an edge (~0.12 a off
    it, near the line through its two beacons, the thesis's high-variance lines of Fig. 50), where
    the best usable triplet is flat: the edge's two beacons at 0.51 a and a third one at 1.01 a
    (square: the far corner of the cell) or 1.25 a (honeycomb: the next vertex). The triangle
    grid's worst point is 0.3 a from a beacon, and its triplet is at 0.30, 1.03 and 1.06 a.
    The mean over the region is not ordered this way. Once all three cover, their means agree
    within 10 % (the square's is even ~1 % below the triangle's), so no ordering is claimed there.
    """
    tri, sq, hexa = 0, 1, 2
    cov, mean, u = curves.covered[:, 0], curves.mean_variance[:, 0], curves.U
    assert cov[tri] == 1.0 and cov[sq] < 1.0 and cov[hexa] < cov[sq]
    assert 2 * mean[tri] < mean[sq] < mean[hexa]
    assert 1.15 * u[tri, 1] < u[sq, 1] and 1.15 * u[sq, 1] < u[hexa, 1]
    m = curves.mean_variance[:, 1:]
    assert np.all(m.max(axis=0) < 1.1 * m.min(axis=0))


@pytest.mark.parametrize(
    "call, arg",
    [
        (lambda: Pt.pattern("pentagon", 0.1), "name"),
        (lambda: Pt.pattern("square", 0.0), "spacing"),
        (lambda: Pt.pattern("hexagonal", -0.1), "spacing"),
        (lambda: Pt.pattern("triangle", float("nan")), "spacing"),
        (lambda: Pt.square_grid(np.inf), "spacing"),
        (lambda: Pt.pattern("square", 0.1, ((1, 1), (0, 2))), "bounds"),
        (lambda: Pt.pattern("triangle", 0.1, (0, 0, 1, 1)), "bounds"),
        (lambda: Pt.density("hex", 0.1), "name"),
        (lambda: Pt.density("square", 0), "spacing"),
        (lambda: Pt.spacing_for_density("square", -1.0), "rho"),
        (lambda: Pt.coverage_density("square", 0.0), "d_max"),
        (lambda: Pt.quality_versus_density(["square", "circle"], [24.0]), "name"),
        (lambda: Pt.quality_versus_density(["square"], [24.0, 0.0]), "densities"),
        (lambda: Pt.quality_versus_density(["square"], []), "densities"),
        (lambda: Pt.quality_versus_density(["square"], [24.0], d_max=0.0), "d_max"),
        (lambda: Pt.quality_versus_density(["square"], [24.0], per_side=0), "per_side"),
        (lambda: Pt.quality_versus_density(["square"], [24.0], rule="nearest"), "rule"),
    ],
)
def test_bad_inputs_name_the_argument(call, arg):
    with pytest.raises(ValueError, match=rf"^{arg}:"):
        call()
