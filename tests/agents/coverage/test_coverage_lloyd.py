"""Voronoi / CVT on a grid: the N*H anchors on the uniform unit square, KD-tree vs dense,
non-convex domains."""

import numpy as np
import pytest

from beaconswarm.agents.coverage.space import MissionSpace, grid
from beaconswarm.agents.coverage.voronoi import (
    assign,
    assign_dense,
    hexagonal_bound,
    lloyd,
    lloyd_step,
    quantization_cost,
    tessellate,
)

SQUARE = MissionSpace.unit_square()


@pytest.fixture(scope="module")
def g100():
    return grid(SQUARE, 0.01)


def test_one_generator_at_the_centre_gives_one_sixth(g100):
    assert quantization_cost([[0.5, 0.5]], g100) == pytest.approx(1 / 6, rel=1e-12)


@pytest.mark.parametrize("k", [2, 4, 5, 10])  # cell sides that are whole grid cells
def test_square_lattice_gives_one_sixth_and_is_a_fixed_point(g100, k):
    c = (np.arange(k) + 0.5) / k
    z = np.array([[x, y] for y in c for x in c])
    assert quantization_cost(z, g100) == pytest.approx(1 / 6, rel=1e-9)
    new, _ = lloyd_step(z, g100)
    np.testing.assert_allclose(new, z, atol=1e-12)


@pytest.mark.parametrize("n", [4, 16, 64])
def test_lloyd_reaches_the_anchors_from_random_starts(g100, n):
    """Lloyd from random starts (best of 3): N*H within 3 % of 1/6, never below 5/(18 sqrt 3)."""
    values = [quantization_cost(tessellate(g100, n, np.random.default_rng([7, n, r]), 1000).generators, g100) for r in range(3)]
    assert min(values) == pytest.approx(1 / 6, rel=0.03)
    assert min(values) >= hexagonal_bound()
    start = np.random.default_rng(0).uniform(0, 1, size=(n, 2))
    assert quantization_cost(lloyd(start, g100, iterations=200).generators, g100) < quantization_cost(start, g100)


def test_hexagonal_bound_value():
    assert hexagonal_bound() == pytest.approx(0.16037507477489604, rel=1e-12)


def test_kdtree_assignment_equals_dense(g100):
    z = np.random.default_rng(2).uniform(0, 1, size=(37, 2))
    np.testing.assert_array_equal(assign(z, g100), assign_dense(z, g100))


def test_density_pulls_generators_towards_mass(g100):
    values = np.exp(-np.sum((g100.centres - [0.8, 0.8]) ** 2, axis=1) / 0.02)
    z = np.random.default_rng(4).uniform(0, 1, size=(10, 2))
    uniform = lloyd(z, g100, iterations=100).generators
    weighted = lloyd(z, g100, values, iterations=100).generators
    d = lambda p: np.mean(np.linalg.norm(p - [0.8, 0.8], axis=1))  # noqa: E731
    assert d(weighted) < d(uniform) - 0.1


def test_non_convex_domain_keeps_generators_and_cells_off_obstacles():
    space = MissionSpace.polygon(SQUARE.boundary, obstacles=[((0.3, 0.0), (0.4, 0.0), (0.4, 0.8), (0.3, 0.8))])
    g = grid(space, 0.01)
    tess = tessellate(g, 12, np.random.default_rng(0), 200)
    assert np.all(space.contains(tess.generators))
    assert np.all(tess.labels[~g.free] == -1) and np.all(tess.labels[g.free] >= 0)
    assert tess.areas.sum() == pytest.approx(g.area)
    assert g.area == pytest.approx(1.0 - 0.08, abs=1e-9)


def test_bad_input_raises(g100):
    with pytest.raises(ValueError, match="generators"):
        lloyd_step(np.zeros((3, 3)), g100)
    with pytest.raises(ValueError, match="density_values"):
        lloyd_step(np.zeros((3, 2)), g100, np.ones(5))
    with pytest.raises(ValueError, match="density_values"):
        quantization_cost([[0.5, 0.5]], g100, -np.ones(len(g100.centres)))
    with pytest.raises(ValueError, match="cells"):
        tessellate(g100, 0, np.random.default_rng(0))
