"""Geodesic routes on the grid: exploration behind a wall (non-convex Omega, §5.3.4)."""

import numpy as np
import pytest

from beaconswarm.agents.coverage.density import thesis_density
from beaconswarm.agents.coverage.params import DEFAULT
from beaconswarm.agents.coverage.robot import CoverageContext
from beaconswarm.agents.coverage.routes import route_distances, route_fields
from beaconswarm.agents.coverage.simulate import first_all_visited, simulate
from beaconswarm.agents.coverage.space import MissionSpace, grid
from beaconswarm.agents.coverage.voronoi import tessellate

WALL = ((0.48, 0.0), (0.52, 0.0), (0.52, 0.8), (0.48, 0.8))  # a door above y = 0.8


def test_open_square_gives_octile_distances():
    g = grid(MissionSpace.unit_square(), 0.1)
    target = np.array([[0.05, 0.05]])
    d = route_distances(route_fields(g, target), g, np.array([0.75, 0.35]))[0]
    # 7 cells across, 3 up: 3 diagonal + 4 straight steps
    assert d == pytest.approx(0.1 * (3 * np.sqrt(2) + 4))


def test_the_route_goes_round_the_wall():
    space = MissionSpace.polygon(MissionSpace.unit_square().boundary, obstacles=[WALL])
    g = grid(space, 0.01)
    d = route_distances(route_fields(g, np.array([[0.8, 0.2]])), g, np.array([0.2, 0.2]))[0]
    detour = 2 * np.hypot(0.28, 0.6) + 0.04  # up to the door, across the wall's top, down again
    assert detour <= d <= detour * 1.09  # 8-connected paths are at most 8.2 % longer than straight


def test_exploration_behind_a_wall_needs_routes():
    space = MissionSpace.polygon(MissionSpace.unit_square().boundary, obstacles=[WALL])
    g = grid(space, 0.01)
    tess = tessellate(g, 16, np.random.default_rng(0), 200)
    straight = CoverageContext(space, g, tess, DEFAULT, "F3")
    routed = straight._replace(routes=route_fields(g, tess.centroids))
    stuck = simulate([(0.1, 0.1)], straight, thesis_density, 500)
    done = simulate([(0.1, 0.1)], routed, thesis_density, 500)
    assert first_all_visited(stuck.visits, 16) is None  # straight moves stop at the wall
    assert first_all_visited(done.visits, 16) is not None
    assert np.all(space.contains(done.positions[:, 0]))


def test_centroid_on_an_obstacle_is_refused():
    space = MissionSpace.polygon(MissionSpace.unit_square().boundary, obstacles=[WALL])
    g = grid(space, 0.01)
    with pytest.raises(ValueError, match="free grid cell"):
        route_fields(g, np.array([[0.5, 0.4]]))
