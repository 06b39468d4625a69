"""The J(s) = w1 F - w2 G controller (Appendix A) over multi-hop least-energy routes: dG/ds
against central differences, the route tree against Dijkstra, the ascent, and the trade-off
curve (run with -s to see it)."""

from dataclasses import replace

import numpy as np
import pytest

from beaconswarm.agents.coverage.communication import (
    combined_gradient,
    communication_cost,
    data_rates,
    delivery_costs,
    transmit_energy,
)
from beaconswarm.agents.coverage.density import thesis_density
from beaconswarm.agents.coverage.objective import gradient_step, local_coverage
from beaconswarm.agents.coverage.params import DEFAULT, MotionParams, RadioEnergyParams, SensingParams
from beaconswarm.agents.coverage.robot import CoverageContext, gradient_move
from beaconswarm.agents.coverage.simulate import apply_move
from beaconswarm.agents.coverage.space import MissionSpace, grid
from beaconswarm.agents.coverage.tradeoff import (
    UNREACHABLE,
    communication_energy,
    communication_gradient,
    hop_counts,
    link_flows,
    maximize_j,
    objective_gradient,
    radio_routes,
    sensor_rates,
    tradeoff_curve,
)

SQUARE = MissionSpace.unit_square()
BASE = np.zeros(2)
# Energy per unit of data with the distance term large enough to matter on the unit square:
# relaying over two hops beats one hop of d once beta d^2 / 2 > gamma + eta, i.e. d > 0.28 m.
# (With the thesis's gamma = 180 nJ/bit, beta = 10 pJ/bit/m^2 that happens only beyond 268 m.)
ENERGY = RadioEnergyParams(gamma=0.02, beta=1.0, n=2, eta=0.02)
START = np.array([[0.3, 0.35], [0.55, 0.5], [0.7, 0.7], [0.25, 0.7]])
FAST = replace(DEFAULT, motion=MotionParams(max_step=0.04, gain=0.1))
OMEGA2 = (0.0, 0.5, 1.0, 2.0, 4.0, 8.0)
CURVE_STEPS = 120


def _fd_g(s, sensing, radio_range, h=1e-5):
    out = np.zeros_like(s)
    for i in range(len(s)):
        for a in range(2):
            up, down = s.copy(), s.copy()
            up[i, a] += h
            down[i, a] -= h
            g_up = communication_energy(up, BASE, thesis_density, SQUARE, sensing, ENERGY, 1.0, radio_range)
            g_down = communication_energy(down, BASE, thesis_density, SQUARE, sensing, ENERGY, 1.0, radio_range)
            out[i, a] = (g_up - g_down) / (2 * h)
    return out


def test_route_tree_is_dijkstras_and_relays_beat_long_hops():
    routes = radio_routes(START, BASE, ENERGY)
    np.testing.assert_array_equal(routes.next_hop, [4, 0, 1, 0])  # a chain and a branch, not a star
    np.testing.assert_array_equal(hop_counts(routes), [1, 2, 3, 2])
    nodes = np.vstack([START, BASE])
    c = np.append(routes.cost, 0.0)
    for i, v in enumerate(routes.next_hop):  # Bellman: c_i = w(i, v(i)) + c_v(i)
        w = transmit_energy(np.linalg.norm(nodes[i] - nodes[v]), ENERGY) + ENERGY.eta
        assert routes.cost[i] == pytest.approx(w + c[v], rel=1e-14)
    direct = transmit_energy(np.linalg.norm(START, axis=1), ENERGY) + ENERGY.eta
    assert np.all(routes.cost[1:] < direct[1:]) and routes.margin > 0.05
    # flows: everything a sensor sends, its own and its relays'; G is the sum over the links
    rates, _ = sensor_rates(START, thesis_density, SQUARE, DEFAULT.sensing)
    flows = link_flows(routes.next_hop, rates)
    np.testing.assert_allclose(flows, [rates.sum(), rates[1] + rates[2], rates[2], rates[3]], rtol=1e-14)
    link_cost = np.array([transmit_energy(np.linalg.norm(nodes[u] - nodes[v]), ENERGY) + ENERGY.eta for u, v in enumerate(routes.next_hop)])
    G = communication_energy(START, BASE, thesis_density, SQUARE, DEFAULT.sensing, ENERGY)
    assert G == pytest.approx(float(flows @ link_cost), rel=1e-12)
    # the polar-quadrature rates are the grid's data_rates (communication.py) to < 1 %
    g = grid(SQUARE, 0.002)
    values = np.where(g.free, thesis_density(g.centres), 0.0)
    on_grid = communication_cost(data_rates(START, values, g, DEFAULT.sensing), delivery_costs(START, BASE, ENERGY))
    assert G == pytest.approx(on_grid, rel=0.01)


def test_out_of_range_sensors_are_unreachable():
    s = np.array([[0.3, 0.0], [0.9, 0.0]])
    routes = radio_routes(s, BASE, ENERGY, radio_range=0.4)
    np.testing.assert_array_equal(routes.next_hop, [2, UNREACHABLE])
    assert np.isinf(routes.cost[1]) and routes.range_slack == pytest.approx(0.1)
    assert np.isinf(communication_energy(s, BASE, thesis_density, SQUARE, DEFAULT.sensing, ENERGY, radio_range=0.4))
    with pytest.raises(ValueError, match="cannot reach"):
        communication_gradient(s, BASE, thesis_density, SQUARE, DEFAULT.sensing, ENERGY, radio_range=0.4)


@pytest.mark.parametrize("sensing", [DEFAULT.sensing, SensingParams(lam=2.0)], ids=["thesis-lambda", "lambda-2"])
@pytest.mark.parametrize(
    "positions, radio_range",
    [
        (START, None),
        (np.array([[0.25, 0.25], [0.5, 0.45], [0.7, 0.7], [0.3, 0.65]]), 0.45),
    ],
    ids=["chain", "within-range"],
)
def test_g_gradient_matches_central_differences(sensing, positions, radio_range):
    routes = radio_routes(positions, BASE, ENERGY, radio_range)
    assert routes.margin > 1e-3 and routes.range_slack > 1e-3  # away from route switches
    analytic = communication_gradient(positions, BASE, thesis_density, SQUARE, sensing, ENERGY, 1.0, radio_range)
    numeric = _fd_g(positions, sensing, radio_range)
    scale = np.max(np.abs(numeric))
    error = np.max(np.abs(analytic - numeric)) / scale
    print(f"\ndG/ds vs central differences (h = 1e-5): relative error {error:.1e}, hops {hop_counts(routes).tolist()}")
    assert scale > 0.01
    assert error < 1e-7  # measured 1e-9 .. 1e-8 (the O(h^2) truncation of the differences)


def test_g_gradient_with_disks_cut_by_the_border():
    """Where Omega cuts a disk, dr_i/ds_i (objective.local_terms: Eq. 37 + rim, the integrand
    masked by Omega) is only as exact as the polar quadrature of the mask: the existing F
    gradient's limit, not the routes'. Dense quadrature, h = 5 mm: measured 0.8 % (3 % is
    test_coverage_objective's tolerance for the same reason)."""
    sensing = SensingParams(lam=2.0, radial_nodes=24, angular_nodes=128)
    s = np.array([[0.1, 0.6], [0.62, 0.18], [0.45, 0.82]])
    routes = radio_routes(s, BASE, ENERGY)
    assert routes.margin > 1e-2
    analytic = communication_gradient(s, BASE, thesis_density, SQUARE, sensing, ENERGY)
    numeric = _fd_g(s, sensing, None, h=0.005)
    error = np.max(np.abs(analytic - numeric)) / np.max(np.abs(numeric))
    print(f"\ndG/ds at the border (h = 5e-3): relative error {error:.1e}")
    assert error < 0.02


def test_one_direct_link_agrees_with_the_existing_combined_gradient():
    s = np.array([[0.3, 0.4]])
    sensing = SensingParams(lam=2.0)
    assert radio_routes(s, BASE, ENERGY).next_hop[0] == 1  # the base
    mine = communication_gradient(s, BASE, thesis_density, SQUARE, sensing, ENERGY, bits_per_detection=3.0)
    theirs = combined_gradient(s[0], np.zeros((0, 2)), BASE, thesis_density, SQUARE, sensing, ENERGY, 3.0, w1=0.0, w2=1.0)
    np.testing.assert_allclose(mine[0], -theirs, rtol=1e-12, atol=1e-15)


def test_j_gradient_is_w1_df_minus_w2_dg():
    sensing = DEFAULT.sensing
    combined = objective_gradient(START, BASE, thesis_density, SQUARE, sensing, ENERGY, omega1=1.5, omega2=2.5)
    d_f = gradient_step(START, thesis_density, SQUARE, sensing)
    d_g = communication_gradient(START, BASE, thesis_density, SQUARE, sensing, ENERGY)
    np.testing.assert_allclose(combined, 1.5 * d_f - 2.5 * d_g, rtol=1e-14, atol=1e-16)
    np.testing.assert_array_equal(objective_gradient(START, BASE, thesis_density, SQUARE, sensing, ENERGY, 2.0, 0.0), 2.0 * d_f)
    # one robot: F = its own detection mass (local_coverage), so J has a tight central difference
    s, h = np.array([[0.35, 0.45]]), 1e-5

    def J(p):
        f = local_coverage(p[0], np.zeros((0, 2)), thesis_density, SQUARE, sensing)
        return 1.5 * f - 2.5 * communication_energy(p, BASE, thesis_density, SQUARE, sensing, ENERGY)

    numeric = np.array([(J(s + h * e) - J(s - h * e)) / (2 * h) for e in np.eye(2)[:, None, :]])
    analytic = objective_gradient(s, BASE, thesis_density, SQUARE, sensing, ENERGY, 1.5, 2.5)[0]
    np.testing.assert_allclose(analytic, numeric, rtol=1e-7)


def test_j_never_decreases_along_a_small_step_ascent():
    small = replace(DEFAULT, motion=MotionParams(max_step=0.002, gain=0.01))
    run = maximize_j(START, 1.0, 1.0, 40, energy=ENERGY, params=small, grid=grid(SQUARE, 0.002))
    assert run.steps == 40 and run.positions.shape == (41, 4, 2)
    np.testing.assert_allclose(run.J, run.F - run.G, rtol=1e-15)
    increments = np.diff(run.J)
    print(f"\nJ along the ascent: {run.J[0]:.5f} -> {run.J[-1]:.5f}, smallest increment {increments.min():.1e}")
    assert np.all(increments >= 0.0)  # measured: every increment >= 5e-4


def test_the_ascent_is_deterministic_and_stays_in_the_square():
    a = maximize_j(START, 1.0, 2.0, 15, energy=ENERGY, params=FAST)
    b = maximize_j(START, 1.0, 2.0, 15, energy=ENERGY, params=FAST)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.J, b.J)
    assert np.all(SQUARE.contains(a.positions.reshape(-1, 2)))


def test_a_radio_range_keeps_every_robot_connected():
    start = np.array([[0.25, 0.25], [0.5, 0.45], [0.7, 0.7], [0.3, 0.65]])
    run = maximize_j(start, 1.0, 0.0, 40, energy=ENERGY, params=FAST, radio_range=0.45)
    assert np.all(np.isfinite(run.G)) and np.all(run.next_hop != UNREACHABLE)
    free = maximize_j(start, 1.0, 0.0, 40, energy=ENERGY, params=FAST)
    assert np.any(np.isinf([communication_energy(p, BASE, thesis_density, SQUARE, DEFAULT.sensing, ENERGY, radio_range=0.45) for p in free.positions]))
    with pytest.raises(ValueError, match="cut off"):
        maximize_j(np.array([[0.9, 0.9]]), 1.0, 1.0, 5, energy=ENERGY, radio_range=0.45)


@pytest.fixture(scope="module")
def curve():
    return tradeoff_curve(OMEGA2, START, 1.0, CURVE_STEPS, energy=ENERGY, params=FAST)


def test_w2_zero_is_the_pure_f_ascent_of_the_existing_gradient_step(curve):
    context = CoverageContext(SQUARE, grid(SQUARE, FAST.grid_spacing), None, FAST)  # apply_move needs only the space
    p = START.copy()
    for _ in range(CURVE_STEPS):
        d_f = gradient_step(p, thesis_density, SQUARE, FAST.sensing)
        moves = [gradient_move(d_f[i], FAST.motion) for i in range(len(p))]
        if all(stopped for _, stopped in moves):
            break
        p = np.array([apply_move(p[i], m, context) for i, (m, _) in enumerate(moves)])
    np.testing.assert_allclose(curve.positions[0], p, rtol=0.0, atol=1e-9)


def test_detection_is_traded_for_energy_as_w2_grows(curve):
    lines = ["", f"J(s) = F - w2 G, {len(START)} robots, base (0, 0), {CURVE_STEPS} steps from the same start:"]
    lines.append("    w2        F         G         J      mean hops")
    for w2, f, g, j, hops in zip(curve.omega2, curve.F, curve.G, curve.J, curve.hops):
        lines.append(f"{w2:6.2f}  {f:8.5f}  {g:8.5f}  {j:8.5f}  {hops:6.2f}")
    print("\n".join(lines))
    assert np.all(np.diff(curve.F) <= 0.0) and np.all(np.diff(curve.G) <= 0.0)
    # measured: F 0.662 -> 0.020, G 0.372 -> 0.003
    assert curve.F[0] - curve.F[-1] > 0.3 and curve.G[0] - curve.G[-1] > 0.18
    assert curve.G[-1] < 0.05 * curve.G[0]
    assert np.all(np.isfinite(curve.J)) and np.all(np.diff(curve.J) < 0.0)


def test_within_a_radio_range_the_trade_holds_for_moderate_weights():
    """Links only within 0.5 m: every configuration stays connected and F, G fall with w2 up to
    w2 = 4. (Measured beyond: at w2 = 6, 8 the finals' F and G rise again, robots held at the
    range's edge end in constrained local maxima; reported, not asserted.)"""
    c = tradeoff_curve((0.0, 1.0, 2.0, 4.0), START, 1.0, 80, energy=ENERGY, params=FAST, radio_range=0.5)
    print("\nradio range 0.5 m:  " + ",  ".join(f"w2 {w:.0f}: F {f:.4f} G {g:.4f}" for w, f, g in zip(c.omega2, c.F, c.G)))
    assert np.all(np.isfinite(c.G))
    assert np.all(np.diff(c.F) <= 0.0) and np.all(np.diff(c.G) <= 0.0)
    assert c.F[0] - c.F[-1] > 0.25 and c.G[0] - c.G[-1] > 0.15  # measured 0.52, 0.30 (80 steps)
