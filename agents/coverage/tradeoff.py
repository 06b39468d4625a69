"""Detection against energy (thesis Appendix A): climb J(s) = w1 F(s) - w2 G(s) over multi-hop routes.

Appendix A, as derived here (the printed text is checked, not copied):

* One hop of length d costs E_tx(d) = gamma + beta d^n to send a bit and E_rx = eta to receive
  it; a relay pays e(d) = (gamma + eta) + beta d^n (the printed e(d) repeats beta d^n and adds
  an undefined alpha: ``communication.relay_energy``).
* c_i(s) is the least energy **per bit** (J/bit; the thesis calls it a "power") that the
  network spends to bring one bit from sensor i to the base b at s_0: the sum over the hops
  u -> v of the route of E_tx(|s_u - s_v|) + E_rx (the source only sends, each relay receives
  and sends, the base only receives), minimized over the routes through the links within
  radio range (``communication.delivery_costs``, Dijkstra).
* r_i(s_i) = k int_Omega R p_i dx is sensor i's data rate (bits per unit time): every detection
  of i, with k bits per detection. It depends on s_i alone (an event several sensors detect is
  reported by each; it is not i's marginal share of F).
* G(s) = sum_i r_i(s_i) c_i(s) (J per unit time: a power) and J(s) = w1 F(s) - w2 G(s).

Gradient of G (new here; the thesis states no controller). On a route tree fixed by s (every
sensor u forwards to its next hop v(u), the base is node N), G is a sum over the tree's links:

    G = sum_u f_u w(|s_u - s_{v(u)}|),   w(d) = gamma + beta d^n + eta,

where the flow f_u = r_u + sum of f over the sensors that forward to u (everything u sends).
Then, with dw/ds_u = n beta d^{n-2} (s_u - s_v) = -dw/ds_v (``communication.direct_cost_gradient``)
and dr_k/ds_k the gradient of F for sensor k alone (Eq. 37 with its rim term, no neighbours),

    dG/ds_k = c_k dr_k/ds_k + sum_{links u -> v} f_u dw/ds_u (delta_{ku} - delta_{kv}).

The routes are piecewise constant in s, and c(s) is continuous where the best next hop changes
(two routes cost the same there) but not differentiable; it jumps where a used link leaves the
radio range. ``RadioRoutes.margin`` and ``range_slack`` say how far a configuration is from
both kinds of switch. F is ``objective.coverage_objective`` (Eq. 33), its gradient
``objective.gradient_step`` (Eq. 37 with the rim term); r_i and dr_i/ds_i come from
``objective.local_terms`` without neighbours, the same polar quadrature as dF/ds.

Shapes: N sensors (robots); positions (N, 2); the base (2,).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from beaconswarm.agents.coverage.communication import (
    combined_objective,
    communication_cost,
    delivery_costs,
    direct_cost_gradient,
    receive_energy,
    transmit_energy,
)
from beaconswarm.agents.coverage.density import Density, thesis_density
from beaconswarm.agents.coverage.objective import coverage_objective, gradient_step, local_terms
from beaconswarm.agents.coverage.params import DEFAULT, CoverageParams, RadioEnergyParams, SensingParams
from beaconswarm.agents.coverage.robot import gradient_move
from beaconswarm.agents.coverage.space import Grid, MissionSpace, grid as make_grid

UNREACHABLE = -1


class RadioRoutes(NamedTuple):
    """The least-energy route tree to the base.

    ``next_hop`` (N,) int: the node sensor i forwards to (a sensor index, N for the base,
    ``UNREACHABLE`` if no route); ``cost`` (N,) c_i(s) in J/bit (inf if unreachable);
    ``margin``: the least gap, over the sensors, between the best next hop's route cost and
    the runner-up's (J/bit; 0 at a route switch, inf if no sensor has a second choice);
    ``range_slack``: the least | |s_u - s_v| - radio_range | over all pairs of nodes (m; inf
    without a range), how far any link is from appearing or vanishing.
    """

    next_hop: np.ndarray
    cost: np.ndarray
    margin: float
    range_slack: float


class Ascent(NamedTuple):
    """``positions`` (T + 1, N, 2); ``F``, ``G``, ``J`` (T + 1,) at each of them; ``steps`` the
    number of steps taken (T; fewer than asked when every robot stopped); ``next_hop`` (T + 1, N)
    the route tree at each configuration (``RadioRoutes.next_hop``)."""

    positions: np.ndarray
    F: np.ndarray
    G: np.ndarray
    J: np.ndarray
    steps: int
    next_hop: np.ndarray


class Tradeoff(NamedTuple):
    """One point per w2: ``omega2`` (K,); final ``F``, ``G``, ``J`` (K,); final ``positions``
    (K, N, 2); ``hops`` (K,) the mean number of hops from a sensor to the base at the end."""

    omega2: np.ndarray
    F: np.ndarray
    G: np.ndarray
    J: np.ndarray
    positions: np.ndarray
    hops: np.ndarray


def _positions(positions: np.ndarray) -> np.ndarray:
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 2 or not np.all(np.isfinite(positions)):
        raise ValueError(f"positions must be finite (N, 2), got shape {np.shape(positions)}")
    return positions


def _link_costs(nodes: np.ndarray, energy: RadioEnergyParams, radio_range: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Per-bit cost w(|u - v|) = E_tx + E_rx of every ordered pair of nodes (inf: no link, and
    on the diagonal), and the distances. (M, 2) -> (M, M), (M, M)."""
    d = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=2)
    w = transmit_energy(d, energy) + receive_energy(energy)
    if radio_range is not None:
        w = np.where(d <= radio_range, w, np.inf)
    np.fill_diagonal(w, np.inf)
    return w, d


def radio_routes(
    positions: np.ndarray, base: np.ndarray, energy: RadioEnergyParams, radio_range: float | None = None
) -> RadioRoutes:
    """The route tree of ``communication.delivery_costs``: c_i from Dijkstra there, and each
    sensor's next hop by Bellman's equation, v(i) = argmin_j [w(|s_i - s_j|) + c_j] with
    c_base = 0 (ties go to the lowest index; the base is index N). (N, 2), (2,) -> RadioRoutes."""
    positions = _positions(positions)
    base = np.asarray(base, dtype=float).reshape(2)
    n = len(positions)
    cost = delivery_costs(positions, base, energy, radio_range)
    w, d = _link_costs(np.vstack([positions, base[None, :]]), energy, radio_range)
    through = w[:n, :] + np.append(cost, 0.0)[None, :]  # (N, N + 1): route cost via each neighbour
    next_hop = np.where(np.isfinite(cost), np.argmin(through, axis=1), UNREACHABLE).astype(np.int64)
    margin = np.inf
    if n and np.isfinite(through).sum(axis=1).max() >= 2:
        ordered = np.sort(through, axis=1)
        usable = np.isfinite(cost) & np.isfinite(ordered[:, 1])
        gaps = ordered[usable, 1] - ordered[usable, 0]
        margin = float(gaps.min()) if len(gaps) else np.inf
    slack = np.inf
    if radio_range is not None and n:
        pairs = d[np.triu_indices(n + 1, k=1)]
        slack = float(np.min(np.abs(pairs - radio_range)))
    return RadioRoutes(next_hop, cost, margin, slack)


def _depths(next_hop: np.ndarray) -> np.ndarray:
    """Hops from each sensor to the base along ``next_hop`` (-1 if unreachable). (N,) -> (N,)."""
    n = len(next_hop)
    depth = np.full(n, -2, dtype=np.int64)  # -2: not yet known
    for i in range(n):
        path, j = [], i
        while j != n and j != UNREACHABLE and depth[j] == -2:
            if len(path) > n:
                raise ValueError("next_hop has a cycle: not a route tree")
            path.append(j)
            j = int(next_hop[j])
        tail = 0 if j == n else (-1 if j == UNREACHABLE else int(depth[j]))
        for k, node in enumerate(reversed(path)):
            depth[node] = -1 if tail < 0 else tail + k + 1
    return depth


def hop_counts(routes: RadioRoutes) -> np.ndarray:
    """Hops from each sensor to the base on its route (-1 if unreachable). -> (N,)."""
    return _depths(routes.next_hop)


def link_flows(next_hop: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """f_u = r_u + sum of f_v over the sensors v with next_hop[v] = u: the bits per unit time
    sensor u sends on its outgoing link, its own and those it relays. (N,), (N,) -> (N,)."""
    next_hop = np.asarray(next_hop, dtype=np.int64)
    flow = np.asarray(rates, dtype=float).copy()
    n = len(next_hop)
    depth = _depths(next_hop)
    for u in np.argsort(-depth, kind="stable"):  # leaves first: a child is deeper than its parent
        v = int(next_hop[u])
        if 0 <= v < n:
            flow[v] += flow[u]
    return flow


def sensor_rates(
    positions: np.ndarray, density: Density, space: MissionSpace, sensing: SensingParams, bits_per_detection: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """r_i(s_i) = k int_Omega R p_i dx and dr_i/ds_i: F's local terms for sensor i alone
    (``objective.local_terms`` with no neighbours). (N, 2) -> (N,), (N, 2)."""
    positions = _positions(positions)
    none = np.zeros((0, 2))
    rates, gradients = np.zeros(len(positions)), np.zeros((len(positions), 2))
    for i, s in enumerate(positions):
        gradient, rate = local_terms(s, none, density, space, sensing)
        rates[i], gradients[i] = bits_per_detection * rate, bits_per_detection * gradient
    return rates, gradients


def communication_energy(
    positions: np.ndarray,
    base: np.ndarray,
    density: Density,
    space: MissionSpace,
    sensing: SensingParams,
    energy: RadioEnergyParams,
    bits_per_detection: float = 1.0,
    radio_range: float | None = None,
) -> float:
    """G(s) = sum_i r_i(s_i) c_i(s) over the least-energy multi-hop routes (module docstring);
    inf if a sensor with data cannot reach the base. (N, 2), (2,) -> float."""
    rates, _ = sensor_rates(positions, density, space, sensing, bits_per_detection)
    cost = delivery_costs(_positions(positions), base, energy, radio_range)
    return _g(rates, cost)


def _g(rates: np.ndarray, cost: np.ndarray) -> float:
    if np.any(np.isinf(cost) & (rates > 0)):
        return np.inf
    return communication_cost(rates, np.where(np.isfinite(cost), cost, 0.0))


def _route_gradient(positions: np.ndarray, base: np.ndarray, routes: RadioRoutes, flows: np.ndarray, energy: RadioEnergyParams) -> np.ndarray:
    """sum over links u -> v of f_u dw/ds (routes fixed). -> (N, 2)."""
    n = len(positions)
    out = np.zeros((n, 2))
    for u in range(n):
        v = int(routes.next_hop[u])
        if v == UNREACHABLE:
            raise ValueError(f"sensor {u} cannot reach the base: G and its gradient are undefined")
        target = base if v == n else positions[v]
        dw = flows[u] * direct_cost_gradient(positions[u], target, energy)
        out[u] += dw
        if v < n:
            out[v] -= dw
    return out


def communication_gradient(
    positions: np.ndarray,
    base: np.ndarray,
    density: Density,
    space: MissionSpace,
    sensing: SensingParams,
    energy: RadioEnergyParams,
    bits_per_detection: float = 1.0,
    radio_range: float | None = None,
) -> np.ndarray:
    """dG/ds_k = c_k dr_k/ds_k + sum_{u -> v} f_u dw/ds_k with the routes of ``s`` held fixed
    (module docstring): exact between route switches, one-sided at them. (N, 2) -> (N, 2)."""
    positions = _positions(positions)
    base = np.asarray(base, dtype=float).reshape(2)
    rates, d_rates = sensor_rates(positions, density, space, sensing, bits_per_detection)
    return _g_gradient(positions, base, radio_routes(positions, base, energy, radio_range), rates, d_rates, energy)


def _g_gradient(positions: np.ndarray, base: np.ndarray, routes: RadioRoutes, rates: np.ndarray, d_rates: np.ndarray, energy: RadioEnergyParams) -> np.ndarray:
    flows = link_flows(routes.next_hop, rates)
    return _route_gradient(positions, base, routes, flows, energy) + routes.cost[:, None] * d_rates


def objective_gradient(
    positions: np.ndarray,
    base: np.ndarray,
    density: Density,
    space: MissionSpace,
    sensing: SensingParams,
    energy: RadioEnergyParams,
    omega1: float = 1.0,
    omega2: float = 1.0,
    bits_per_detection: float = 1.0,
    radio_range: float | None = None,
) -> np.ndarray:
    """dJ/ds = w1 dF/ds - w2 dG/ds: ``objective.gradient_step`` (Eq. 37 + rim) and
    :func:`communication_gradient`; with w2 = 0, w1 times the former exactly. (N, 2) -> (N, 2)."""
    positions = _positions(positions)
    d_f = gradient_step(positions, density, space, sensing)
    if omega2 == 0.0:
        return omega1 * d_f
    d_g = communication_gradient(positions, base, density, space, sensing, energy, bits_per_detection, radio_range)
    return omega1 * d_f - omega2 * d_g


def _travel(space: MissionSpace, positions: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """Each robot's straight move, stopped where it would leave Omega. (N, 2), (N, 2) -> (N, 2)."""
    return np.array([space.travel(p, p + m) for p, m in zip(positions, displacement)]).reshape(-1, 2)


def _keep_connected(
    space: MissionSpace,
    current: np.ndarray,
    displacement: np.ndarray,
    proposal: np.ndarray,
    base: np.ndarray,
    energy: RadioEnergyParams,
    radio_range: float,
    halvings: int = 10,
) -> np.ndarray:
    """``proposal`` if it leaves every robot a route to the base; otherwise the robots' moves are
    taken one at a time in index order, each halved (up to ``halvings`` times, then dropped)
    until the configuration so far stays connected. From a connected ``current`` the result is
    connected; a robot held at the edge of the range holds back only the moves that would cut
    it off, not the whole swarm. (N, 2) each -> (N, 2)."""
    if np.all(np.isfinite(delivery_costs(proposal, base, energy, radio_range))):
        return proposal
    accepted = current.copy()
    for i in range(len(current)):
        move = displacement[i]
        for _ in range(halvings + 1):
            trial = accepted.copy()
            trial[i] = space.travel(current[i], current[i] + move)
            if np.all(np.isfinite(delivery_costs(trial, base, energy, radio_range))):
                accepted = trial
                break
            move = 0.5 * move
    return accepted


def _objective(f: float, g: float, omega1: float, omega2: float) -> float:
    return omega1 * f if omega2 == 0.0 else combined_objective(f, g, omega1, omega2)


def maximize_j(
    s0: np.ndarray,
    omega1: float,
    omega2: float,
    steps: int,
    *,
    base: Sequence[float] = (0.0, 0.0),
    density: Density = thesis_density,
    space: MissionSpace | None = None,
    grid: Grid | None = None,
    params: CoverageParams = DEFAULT,
    energy: RadioEnergyParams | None = None,
    bits_per_detection: float = 1.0,
    radio_range: float | None = None,
    keep_connected: bool = True,
) -> Ascent:
    """Gradient ascent on J(s) = w1 F(s) - w2 G(s) from ``s0`` (N, 2), synchronous, deterministic.

    Each step recomputes the routes and dJ/ds (:func:`objective_gradient`), moves every robot by
    ``robot.gradient_move`` (min(max_step, gain |dJ/ds_i|) along dJ/ds_i, ``params.motion``) and
    stops the move where it would leave Omega (``MissionSpace.travel``, as the coverage world
    does). With w2 = 0 this is the pure-F ascent of ``objective.gradient_step`` + ``gradient_move``
    (w1 = 1: the same numbers). With a ``radio_range`` and ``keep_connected``, a step that would
    cut a robot off the base (G = inf) is shortened (:func:`_keep_connected`): J is defined only
    on connected configurations. F per step is ``coverage_objective`` on ``grid`` (default:
    ``params.grid_spacing``); ``energy`` defaults to ``params.energy`` (the thesis's values).
    Stops early when every robot stopped (``gradient_move``).
    """
    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    if omega1 < 0 or omega2 < 0:
        raise ValueError(f"weights must be >= 0, got w1={omega1}, w2={omega2}")
    space = MissionSpace.unit_square() if space is None else space
    grid = make_grid(space, params.grid_spacing) if grid is None else grid
    energy = params.energy if energy is None else energy
    sensing, motion = params.sensing, params.motion
    base_ = np.asarray(base, dtype=float).reshape(2)
    values = np.where(grid.free, density(grid.centres), 0.0)
    current = _positions(np.array(s0, dtype=float))
    if not np.all(space.contains(current)):
        raise ValueError("every start must be a point of the mission space")

    def evaluate(s: np.ndarray) -> tuple[float, float, RadioRoutes, np.ndarray, np.ndarray]:
        rates, d_rates = sensor_rates(s, density, space, sensing, bits_per_detection)
        routes = radio_routes(s, base_, energy, radio_range)
        return coverage_objective(s, values, grid, sensing), _g(rates, routes.cost), routes, rates, d_rates

    f, g, routes, rates, d_rates = evaluate(current)
    if omega2 != 0.0 and not np.isfinite(g):
        raise ValueError("a start is cut off from the base (no route within radio range): G is infinite")
    trajectory, fs, gs, hops = [current], [f], [g], [routes.next_hop]
    taken = 0
    guard = keep_connected and radio_range is not None
    for _ in range(steps):
        # objective_gradient, with the rates and routes of this configuration computed once
        d_j = omega1 * gradient_step(current, density, space, sensing)
        if omega2 != 0.0:
            d_j = d_j - omega2 * _g_gradient(current, base_, routes, rates, d_rates, energy)
        moves = [gradient_move(d_j[i], motion) for i in range(len(current))]
        if all(stopped for _, stopped in moves):
            break
        displacement = np.array([m for m, _ in moves])
        proposal = _travel(space, current, displacement)
        if guard:
            proposal = _keep_connected(space, current, displacement, proposal, base_, energy, radio_range)
        state = evaluate(proposal)
        current = proposal
        f, g, routes, rates, d_rates = state
        trajectory.append(current)
        fs.append(f)
        gs.append(g)
        hops.append(routes.next_hop)
        taken += 1
    fs_, gs_ = np.array(fs), np.array(gs)
    js = np.array([_objective(a, b, omega1, omega2) for a, b in zip(fs_, gs_)])
    return Ascent(np.array(trajectory), fs_, gs_, js, taken, np.array(hops))


def tradeoff_curve(
    omega2_values: Sequence[float],
    s0: np.ndarray,
    omega1: float = 1.0,
    steps: int = 400,
    **options,
) -> Tradeoff:
    """Final F, G and J of :func:`maximize_j` from the same ``s0`` for each w2 (w1 fixed);
    ``options`` are :func:`maximize_j`'s keywords. -> Tradeoff with K = len(omega2_values)."""
    omega2 = np.asarray(omega2_values, dtype=float).reshape(-1)
    if len(omega2) == 0:
        raise ValueError("omega2_values must name at least one weight")
    f, g, j, finals, hops = [], [], [], [], []
    for w2 in omega2:
        run = maximize_j(s0, omega1, float(w2), steps, **options)
        f.append(run.F[-1])
        g.append(run.G[-1])
        j.append(run.J[-1])
        finals.append(run.positions[-1])
        depth = _depths(run.next_hop[-1])
        hops.append(float(np.mean(depth[depth >= 0])) if np.any(depth >= 0) else np.nan)
    return Tradeoff(omega2, np.array(f), np.array(g), np.array(j), np.array(finals), np.array(hops))


__all__ = [
    "Ascent", "RadioRoutes", "Tradeoff", "UNREACHABLE", "communication_energy", "communication_gradient",
    "hop_counts", "link_flows", "maximize_j", "objective_gradient", "radio_routes", "sensor_rates", "tradeoff_curve",
]
