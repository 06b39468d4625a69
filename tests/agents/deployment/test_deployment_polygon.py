import numpy as np
import pytest

from agents.deployment import polygon as P


def test_validate_orients_counter_clockwise_and_keeps_area():
    cw = [(0, 0), (0, 2), (3, 2), (3, 0)]
    p = P.validate_polygon(cw)
    assert P._signed_area(p) > 0
    assert P.area(p) == pytest.approx(6.0)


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


def test_contains_non_convex_polygon():
    ell = P.validate_polygon([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)])
    pts = np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 1.5], [1.5, 1.5], [1.0, 1.5], [2.0, 0.5], [-0.1, 0.5]])
    assert P.contains(ell, pts).tolist() == [True, True, True, False, True, True, False]


def test_sample_fraction_matches_area():
    ell = P.validate_polygon([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)])
    pts = P.sample(ell, 100)
    assert len(pts) / 100**2 == pytest.approx(P.area(ell) / 4.0, rel=1e-9)
