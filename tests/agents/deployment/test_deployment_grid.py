import numpy as np
import pytest

from beaconswarm.agents import polygon as P
from beaconswarm.agents.deployment import grid as G
from beaconswarm.agents.deployment.quality import visible_counts

UNIT = [(0, 0), (1, 0), (1, 1), (0, 1)]


@pytest.mark.parametrize(
    "polygon, d_max, origin",
    [
        (UNIT, 0.25, None),
        (UNIT, 0.25, (0.375, 0.4278)),
        ([(0, 0), (1, 0), (1, 0.5), (0.5, 0.5), (0.5, 1), (0, 1)], 0.2, None),  # L shape
        ([(0, 0), (1.2, 0.1), (0.6, 0.9)], 0.3, (0.3, 0.3)),  # triangle, lattice off the vertices
    ],
)
def test_every_point_sees_three_beacons_within_d_max(polygon, d_max, origin):
    beacons, border = G.triangle_grid(polygon, d_max, origin=origin)
    poly = P.validate_polygon(polygon)
    assert P.contains(poly, beacons, 1e-9).all()
    pts = np.concatenate([P.sample(poly, 400), P.boundary_points(poly, d_max / 50)])
    assert visible_counts(pts, beacons, d_max).min() >= 3
    # no two beacons coincide (a doubled beacon adds no triplet)
    d = np.linalg.norm(beacons[:, None] - beacons[None], axis=-1) + np.eye(len(beacons))
    assert d.min() > 1e-6


def test_interior_density_is_the_lattice_density():
    d = 0.05
    beacons, border = G.triangle_grid(UNIT, d, check_per_side=60)
    expected = 2 / (np.sqrt(3) * d**2)
    assert expected == pytest.approx(G.lattice_density(d))
    inner = beacons[~border]
    window = np.all((inner >= 0.1) & (inner < 0.9), axis=1)
    assert window.sum() / 0.8**2 == pytest.approx(expected, rel=0.05)
    # the border beacons only add a strip: total density above the lattice's, below twice it
    assert expected < len(beacons) < 2 * expected


def test_lattice_points_are_d_max_apart():
    pts = G.lattice(UNIT, 0.25)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    np.testing.assert_allclose(d.min(axis=1), 0.25, atol=1e-12)


@pytest.mark.parametrize("d_max", [0.0, -0.1])
def test_bad_d_max(d_max):
    with pytest.raises(ValueError, match="d_max"):
        G.triangle_grid(UNIT, d_max)


def test_non_simple_polygon():
    with pytest.raises(ValueError, match="not simple"):
        G.triangle_grid([(0, 0), (1, 1), (1, 0), (0, 1)], 0.25)
