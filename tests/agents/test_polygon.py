"""`agents.polygon`: validation, areas, membership and sampling of Omega."""

import numpy as np
import pytest

from agents import polygon as P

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
