"""Mission space and grid: point-in-polygon, disk windows, interpolation."""

import numpy as np
import pytest

from beaconswarm.agents.coverage.space import MissionSpace, grid


def test_contains_with_an_obstacle_and_a_concave_boundary():
    l_shape = MissionSpace.polygon(((0, 0), (1, 0), (1, 0.5), (0.5, 0.5), (0.5, 1), (0, 1)), obstacles=[((0.1, 0.1), (0.2, 0.1), (0.2, 0.2), (0.1, 0.2))])
    pts = np.array([[0.25, 0.75], [0.75, 0.75], [0.75, 0.25], [0.15, 0.15], [1.5, 0.2]])
    assert l_shape.contains(pts).tolist() == [True, False, True, False, False]
    g = grid(l_shape, 0.01)
    assert g.area == pytest.approx(0.75 - 0.01, abs=1e-9)


def test_cells_within_equals_brute_force():
    g = grid(MissionSpace.unit_square(), 0.01)
    for p, r in (([0.5, 0.5], 0.2), ([0.02, 0.97], 0.13), ([1.3, 0.5], 0.35)):
        got = np.sort(g.cells_within(np.array(p), r))
        want = np.nonzero((np.linalg.norm(g.centres - p, axis=1) <= r) & g.free)[0]
        np.testing.assert_array_equal(got, want)


def test_interpolation_is_exact_for_linear_fields_and_zero_where_unknown():
    g = grid(MissionSpace.unit_square(), 0.02)
    values = 2.0 * g.centres[:, 0] - 3.0 * g.centres[:, 1] + 1.0
    pts = np.random.default_rng(0).uniform(0.05, 0.95, size=(50, 2))
    np.testing.assert_allclose(g.interpolate(values, pts), 2 * pts[:, 0] - 3 * pts[:, 1] + 1, atol=1e-12)
    assert np.all(g.interpolate(np.full(len(g.centres), np.nan), pts) == 0)


def test_bad_space_and_grid_raise():
    with pytest.raises(ValueError, match="boundary"):
        MissionSpace.polygon(((0, 0), (1, 0)))
    with pytest.raises(ValueError, match="zero area"):
        MissionSpace.polygon(((0, 0), (1, 0), (2, 0)))
    with pytest.raises(ValueError, match="obstacles"):
        MissionSpace.polygon(((0, 0), (1, 0), (1, 1)), obstacles=[((np.nan, 0), (1, 0), (1, 1))])
    with pytest.raises(ValueError, match="spacing"):
        grid(MissionSpace.unit_square(), 0.0)
