"""`agents.polygon`: validation, areas, membership and sampling of Omega."""

import numpy as np
import pytest

from beaconswarm.agents import polygon as P

ELL = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]


def test_validate_orients_counter_clockwise_and_keeps_area():
    cw = [(0, 0), (0, 2), (3, 2), (3, 0)]
    p = P.validate_polygon(cw)
    assert P.signed_area(p) > 0
    assert P.area(p) == pytest.approx(6.0)


def test_unit_square_is_valid_and_counter_clockwise():
    p = P.validate_polygon(P.UNIT_SQUARE)
    np.testing.assert_array_equal(p, np.asarray(P.UNIT_SQUARE))
    assert P.signed_area(p) == pytest.approx(1.0)


@pytest.mark.parametrize(
    "vertices, reason",
    [
        ([(0, 0), (1, 1), (1, 0), (0, 1)], "not simple"),  # bow tie
        ([(0, 0), (1, 0)], "at least 3"),
        ([(0, 0), (1, 0), (2, 0)], "zero area"),
        ([(0, 0), (1, 0), (1, 0), (0, 1)], "repeated"),
        ([(0, 0), (1, 0), (np.nan, 1)], "finite"),
        ([(0, 0), (2, 0), (2, 2), (1, 0), (0, 2)], "not simple"),  # edge touches a vertex
    ],
)
def test_bad_polygons_raise_value_error_with_reason(vertices, reason):
    with pytest.raises(ValueError, match=reason):
        P.validate_polygon(vertices)


def test_signed_area_of_a_concave_polygon_follows_its_orientation():
    assert P.signed_area(np.asarray(ELL, dtype=float)) == pytest.approx(3.0)
    assert P.signed_area(np.asarray(ELL[::-1], dtype=float)) == pytest.approx(-3.0)
    l_shape = np.array([(0, 0), (1, 0), (1, 0.5), (0.5, 0.5), (0.5, 1), (0, 1)])
    assert P.area(l_shape) == pytest.approx(0.75)


def test_as_vertices_keeps_the_given_order():
    cw = [(0, 0), (0, 2), (3, 2), (3, 0)]
    np.testing.assert_array_equal(P.as_vertices(cw), np.asarray(cw, dtype=float))


@pytest.mark.parametrize(
    "vertices, reason",
    [
        ([(0, 0), (1, 0)], "obstacles\\[0\\]: needs at least 3"),
        ([(0, 0), (1, 0), (2, 0)], "obstacles\\[0\\]: zero area"),
        ([(0, 0), (1, 0), (np.nan, 1)], "obstacles\\[0\\]: vertices must be finite"),
    ],
)
def test_as_vertices_refuses_what_no_space_can_be(vertices, reason):
    with pytest.raises(ValueError, match=reason):
        P.as_vertices(vertices, "obstacles[0]")


def test_contains_non_convex_polygon():
    ell = P.validate_polygon(ELL)
    pts = np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 1.5], [1.5, 1.5], [1.0, 1.5], [2.0, 0.5], [-0.1, 0.5]])
    assert P.contains(ell, pts).tolist() == [True, True, True, False, True, True, False]


def test_inside_is_contains_without_the_boundary_tolerance():
    square = P.validate_polygon(P.UNIT_SQUARE)
    pts = np.random.default_rng(0).uniform(-0.5, 1.5, size=(500, 2))
    np.testing.assert_array_equal(P.inside(square, pts), P.contains(square, pts))
    top = np.array([[0.5, 1.0]])  # on an edge: ray casting leaves it out, contains counts it in
    assert not P.inside(square, top)[0] and P.contains(square, top)[0]


def test_membership_keeps_the_leading_shape():
    ell = P.validate_polygon(ELL)
    pts = np.random.default_rng(1).uniform(-0.5, 2.5, size=(3, 4, 2))
    assert P.inside(ell, pts).shape == P.contains(ell, pts).shape == (3, 4)
    np.testing.assert_array_equal(P.contains(ell, pts), P.contains(ell, pts.reshape(-1, 2)).reshape(3, 4))


def test_sample_fraction_matches_area():
    ell = P.validate_polygon(ELL)
    pts = P.sample(ell, 100)
    assert len(pts) / 100**2 == pytest.approx(P.area(ell) / 4.0, rel=1e-9)


# --------------------------------------------------------------------------- the simplicity sweep
#
# `_crossing_pair` (a Shamos-Hoey sweep, O(K log K)) must say "not simple" for exactly the
# polygons the all-pairs `_crossing_pair_quadratic` does, degenerate ones included; the pair it
# names must itself meet (non-adjacent, and `_segments_intersect` says so).

import time  # noqa: E402 - the sweep's section of the file

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def _agree(vertices) -> bool:
    """Assert that the sweep and the quadratic oracle agree on ``vertices``; True if simple."""
    p = np.asarray(vertices, dtype=float)
    fast, slow = P._crossing_pair(p), P._crossing_pair_quadratic(p)
    assert (fast is None) == (slow is None), (p.tolist(), fast, slow)
    if fast is not None:
        i, j = fast
        assert i < j and not P._adjacent(i, j, len(p))
        assert P._segments_intersect(p[i], p[(i + 1) % len(p)], p[j], p[(j + 1) % len(p)])
    return fast is None


def _no_repeated_consecutive(p: np.ndarray) -> bool:
    """`validate_polygon` refuses these before the crossing check (a zero-length edge)."""
    return bool(np.all(np.any(np.roll(p, -1, axis=0) != p, axis=1)))


def _random_polygon(rng: np.random.Generator) -> np.ndarray:
    """A polygon from one of several families, most of them full of degeneracies."""
    k = int(rng.integers(4, 30))
    kind = int(rng.integers(0, 7))
    if kind == 0:  # random floats: nearly always self-intersecting, in general position
        return rng.uniform(0, 1, (k, 2))
    if kind == 1:  # a 4x4 integer grid: collinear overlaps, touching vertices, repeated points
        return rng.integers(0, 4, (k, 2)).astype(float)
    if kind == 2:  # star-shaped (simple), with up to two vertices moved anywhere
        a = np.sort(rng.uniform(0, 2 * np.pi, k))
        q = rng.uniform(0.3, 1, k)[:, None] * np.c_[np.cos(a), np.sin(a)]
        for _ in range(int(rng.integers(0, 3))):
            q[rng.integers(k)] = rng.uniform(-1, 1, 2)
        return q
    if kind == 3:  # rectilinear walk on a grid: vertical edges, overlaps, spikes doubling back
        steps = rng.integers(-2, 3, (k, 2))
        steps[rng.random(k) < 0.5, 0] = 0
        return np.cumsum(steps, axis=0).astype(float)
    if kind == 4:  # star on an integer grid, one vertex moved onto another vertex or an edge midpoint
        a = np.sort(rng.uniform(0, 2 * np.pi, k))
        q = np.round(rng.integers(3, 8, k)[:, None] * np.c_[np.cos(a), np.sin(a)])
        i, j = rng.integers(k, size=2)
        q[i] = q[j] if rng.random() < 0.5 else (q[j] + q[(j + 1) % k]) / 2
        return q
    if kind == 5:  # a comb of long teeth: many edges cut by the sweep line at once
        xs = np.where(np.arange(k) % 2 == 0, 0, rng.integers(1, 4, k)).astype(float)
        return np.c_[xs, np.cumsum(rng.integers(-1, 3, k))].astype(float)
    return rng.integers(0, 3, (k, 2)).astype(float) * 0.1  # a grid of non-representable 0.1s


def test_sweep_agrees_with_the_quadratic_check_on_thousands_of_random_polygons():
    rng = np.random.default_rng(20240611)
    simple = crossing = 0
    while simple + crossing < 4000:
        p = _random_polygon(rng)
        if not _no_repeated_consecutive(p):
            continue
        if _agree(p):
            simple += 1
        else:
            crossing += 1
    assert simple > 400 and crossing > 400  # both answers well represented


def test_sweep_agrees_on_larger_polygons():
    rng = np.random.default_rng(7)
    answers = []
    for k in (60, 150, 300):
        for _ in range(6):
            a = np.sort(rng.uniform(0, 2 * np.pi, k))
            star = np.round(rng.integers(60, 90, k)[:, None] * np.c_[np.cos(a), np.sin(a)])
            star = star[np.any(star != np.roll(star, 1, axis=0), axis=1)]  # rounding repeats some
            answers.append(_agree(star))
            bent = star.copy()
            bent[rng.integers(len(bent))] = bent[rng.integers(len(bent))]  # a pinch, a spike or a jump
            if _no_repeated_consecutive(bent):
                answers.append(_agree(bent))
    assert True in answers and False in answers


@settings(max_examples=400, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 3)), min_size=4, max_size=12))
def test_sweep_agrees_on_small_integer_polygons(points):
    p = np.asarray(points, dtype=float)
    if _no_repeated_consecutive(p):
        _agree(p)


@pytest.mark.parametrize(
    "vertices, simple",
    [
        # an edge starting on a vertical edge that a collinear spike hides from it (found by the
        # comparison with the oracle: neighbours-only testing missed it)
        ([(0, 0), (0, -1), (2, 1), (2, -1), (2, -3), (0, -5)], False),
        ([(0, 0), (2, 0), (2, 2), (1, 0), (0, 2)], False),  # a vertex on another edge
        ([(0, 0), (2, 0), (1, 1), (2, 2), (0, 2), (1, 1)], False),  # a point visited twice
        ([(0, 0), (3, 0), (3, 1), (1, 0), (0, 1)], False),  # a vertex on an edge, from the other side
        ([(0, 0), (4, 0), (4, 1), (3, 1), (3, 0), (1, 0), (1, 1), (0, 1)], False),  # collinear overlap
        ([(0, 0), (2, 0), (1, 0), (1, 1)], False),  # a spike doubling back along its own edge
        ([(0, 0), (1, 0), (2, 0), (2, 1), (0, 1)], True),  # adjacent collinear edges, same direction
        ([(0, 0), (1, 0), (1, 1), (0, 1)], True),
        ([(0, 0), (0, 2), (1, 2), (1, 1), (2, 1), (2, 0)], True),  # an L with vertical edges
    ],
)
def test_degenerate_cases(vertices, simple):
    assert _agree(vertices) is simple


def test_a_6000_vertex_polygon_validates_in_well_under_a_second():
    rng = np.random.default_rng(0)
    a = np.sort(rng.uniform(0, 2 * np.pi, 6000))
    star = 0.5 + 0.4 * rng.uniform(0.5, 1.0, 6000)[:, None] * np.c_[np.cos(a), np.sin(a)]
    start = time.perf_counter()
    p = P.validate_polygon(star)
    elapsed = time.perf_counter() - start
    assert P.area(p) > 0 and elapsed < 2.0, elapsed  # ~0.15 s; the quadratic check took 65 s


def test_a_crossing_in_a_large_polygon_is_found():
    rng = np.random.default_rng(1)
    a = np.sort(rng.uniform(0, 2 * np.pi, 5000))
    star = rng.uniform(0.5, 1.0, 5000)[:, None] * np.c_[np.cos(a), np.sin(a)]
    star[2500] = -star[2500]  # the vertex jumps across the centre: its edges cross many others
    with pytest.raises(ValueError, match=r"not simple \(edge \d+ crosses edge \d+\)"):
        P.validate_polygon(star)


def test_coordinates_whose_cross_products_overflow_are_refused():
    with pytest.raises(ValueError, match="within"):
        P.validate_polygon([(0, 0), (1e200, 0), (0, 1e200)])
    assert P.area(P.validate_polygon([(0, 0), (1e150, 0), (0, 1e150)])) > 0
