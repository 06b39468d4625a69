"""F2 / F3 interest (Eqs. 58-59), Proposition 5.4.1's bound, and the robot step API."""

import numpy as np
import pytest

from beaconswarm.agents.coverage.density import thesis_density
from beaconswarm.agents.coverage.exploration import (
    centroid_distances,
    choose_target,
    interest,
    visit_bound,
    visit_bound_with_travel,
    visit_radii,
)
from beaconswarm.agents.coverage.maps import maps_equal
from beaconswarm.agents.coverage.params import DEFAULT
from beaconswarm.agents.coverage.robot import (
    CoverageContext,
    MapMessage,
    PositionMessage,
    Received,
    initial_state,
    sense,
    step,
)
from beaconswarm.agents.coverage.simulate import first_all_visited, path_length, simulate
from beaconswarm.agents.coverage.space import MissionSpace, grid
from beaconswarm.agents.coverage.voronoi import tessellate

SQUARE = MissionSpace.unit_square()


@pytest.fixture(scope="module")
def context():
    g = grid(SQUARE, DEFAULT.grid_spacing)
    tess = tessellate(g, 9, np.random.default_rng(0), 100)
    return CoverageContext(SQUARE, g, tess, DEFAULT, "F3")


def test_interest_grows_as_rho_and_is_zero_on_visited_cells():
    areas = np.array([0.2, 0.3, 0.5])
    unvisited = np.array([True, False, True])
    s = interest(12, 2, areas, unvisited, "F2")
    np.testing.assert_allclose(s, [0.2 * 10, 0.0, 0.5 * 10])
    np.testing.assert_allclose(interest(12, 2, areas, unvisited, "F1"), [0.2, 0.0, 0.5])  # Eq. 41: no growth
    c = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    d = centroid_distances(np.array([0.0, 0.0]), c, floor=0.5)
    np.testing.assert_allclose(d, [0.5, 1.0, 2.0])
    s3 = interest(12, 2, areas, np.array([False, True, True]), "F3", d)
    np.testing.assert_allclose(s3, [0.0, 0.3 * 10 / 1.0, 0.5 * 10 / 2.0])
    assert choose_target(2.9, s3) == 1 and choose_target(3.0, s3) == -1


def test_visit_radius_lets_the_disk_hold_the_cell():
    np.testing.assert_allclose(visit_radii(np.array([0.05, 0.15, 0.3]), 0.2, 0.02), [0.15, 0.05, 0.02])


def test_bound_is_n_rbar_omega_over_smallest_cell():
    assert visit_bound(np.array([0.25, 0.25, 0.5]), 2.0, 1.0) == pytest.approx(3 * 2.0 / 0.25)


def test_interest_and_bound_reject_bad_input():
    with pytest.raises(ValueError, match="strategy"):
        interest(1, 0, np.ones(2), np.ones(2, bool), "F9")
    with pytest.raises(ValueError, match="precede"):
        interest(0, 5, np.ones(2), np.ones(2, bool), "F2")
    with pytest.raises(ValueError, match="distances"):
        interest(3, 0, np.ones(2), np.ones(2, bool), "F3")
    with pytest.raises(ValueError, match="distances"):
        interest(3, 0, np.ones(2), np.ones(2, bool), "F3", np.zeros(2))
    with pytest.raises(ValueError, match="positive area"):
        visit_bound(np.array([0.0, 1.0]), 1.0, 1.0)


def test_step_returns_state_command_and_messages(context):
    a = initial_state(0, [0.3, 0.3], context)
    b = initial_state(1, [0.45, 0.35], context)
    received = Received(sense(thesis_density, context.grid, a.position, DEFAULT), positions=(PositionMessage(1, 0, b.position),))
    state, command, outgoing = step(a, received, context)
    assert state.t == 1 and command.displacement.shape == (2,)
    assert np.linalg.norm(command.displacement) <= DEFAULT.motion.max_step + 1e-12
    kinds = [type(m) for m in outgoing]
    assert kinds == [PositionMessage, MapMessage]  # a neighbour is near: share the map
    assert np.count_nonzero(state.map.known) == len(received.reading.cells)
    _, _, outgoing_alone = step(a, received._replace(positions=()), context)
    assert [type(m) for m in outgoing_alone] == [PositionMessage]


def test_neighbour_changes_the_gradient_direction(context):
    ctx = context._replace(strategy="gradient")
    a = initial_state(0, [0.36, 0.46], ctx)
    reading = sense(thesis_density, ctx.grid, a.position, DEFAULT)
    _, alone, _ = step(a, Received(reading), ctx)
    _, crowded, _ = step(a, Received(reading, positions=(PositionMessage(1, 0, np.array([0.42, 0.5])),)), ctx)
    # alone it climbs towards the peak at (0.4, 0.5); next to a robot sitting there it backs off
    assert alone.displacement @ np.array([0.04, 0.04]) > 0
    assert crowded.displacement @ np.array([0.06, 0.04]) < 0


def test_merging_received_maps_is_insensitive_to_duplicates_and_order(context):
    x = initial_state(0, [0.2, 0.2], context)
    y = initial_state(1, [0.7, 0.7], context)
    _, _, out_x = step(x, Received(sense(thesis_density, context.grid, x.position, DEFAULT), positions=(PositionMessage(1, 0, y.position),)), context)
    _, _, out_y = step(y, Received(sense(thesis_density, context.grid, y.position, DEFAULT), positions=(PositionMessage(0, 0, x.position),)), context)
    mx, my = out_x[1], out_y[1]
    z = initial_state(2, [0.5, 0.5], context)
    reading = sense(thesis_density, context.grid, z.position, DEFAULT)
    s1, _, _ = step(z, Received(reading, maps=(mx, my)), context)
    s2, _, _ = step(z, Received(reading, maps=(my, mx, my, mx)), context)
    assert maps_equal(s1.map, s2.map)
    assert np.count_nonzero(s1.map.known) > np.count_nonzero(mx.map.known)


def test_exploration_visits_every_cell_within_the_bound_with_travel(context):
    """Nine big cells: Eq. 43 as printed (no travel time) is too tight here; with travel it holds."""
    from beaconswarm.agents.coverage.density import peak_value

    areas, r_bar = context.tessellation.areas, peak_value()
    times = {}
    for strategy in ("F2", "F3"):
        run = simulate([(0.1, 0.1)], context._replace(strategy=strategy), thesis_density, 600)
        t = first_all_visited(run.visits, len(areas))
        assert t is not None
        assert t <= visit_bound_with_travel(areas, r_bar, 1.0, np.sqrt(2.0), DEFAULT.motion.max_step, strategy)
        assert path_length(run.positions, t) > 0
        times[strategy] = t
    assert max(times.values()) > visit_bound(areas, r_bar, 1.0)  # the printed bound fails here


def test_f1_without_growth_gets_stuck_on_a_peak(context):
    """Eq. 41's motivation for Eq. 42: a constant interest never beats a rich spot."""
    run = simulate([(0.8, 0.75)], context._replace(strategy="F1"), thesis_density, 150)
    assert first_all_visited(run.visits, len(context.tessellation.areas)) is None
    assert np.linalg.norm(run.positions[-1, 0] - [0.8, 0.8]) < 0.06


def test_same_inputs_same_run(context):
    a = simulate([(0.1, 0.1), (0.9, 0.9)], context, thesis_density, 60)
    b = simulate([(0.1, 0.1), (0.9, 0.9)], context, thesis_density, 60)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_bad_robot_input_raises(context):
    with pytest.raises(ValueError, match="start position"):
        initial_state(0, [1.5, 0.5], context)
    with pytest.raises(ValueError, match="robot id"):
        initial_state(-1, [0.5, 0.5], context)
    s = initial_state(0, [0.5, 0.5], context)
    with pytest.raises(ValueError, match="strategy"):
        step(s, Received(sense(thesis_density, context.grid, s.position, DEFAULT)), context._replace(strategy="F7"))
