"""Communication cost (Appendix A): radio energy per bit, G(s) and J(s) = w1 F(s) - w2 G(s)."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from beaconswarm.agents.coverage.params import RadioEnergyParams, SensingParams
from beaconswarm.agents.coverage.sensing import detection_at_distance
from beaconswarm.agents.coverage.space import Grid


def transmit_energy(distance: np.ndarray, params: RadioEnergyParams) -> np.ndarray:
    """E_tx = gamma + beta d^n per bit (J)."""
    d = np.asarray(distance, dtype=float)
    if np.any(d < 0):
        raise ValueError("distance must be >= 0")
    return params.gamma + params.beta * d**params.n


def receive_energy(params: RadioEnergyParams) -> float:
    """E_rx = eta per bit (J)."""
    return params.eta


def relay_energy(distance: np.ndarray, params: RadioEnergyParams) -> np.ndarray:
    """e(d) = (gamma + eta) + beta d^n: receive a bit, forward it over d (the printed formula
    repeats the beta d^n term and adds an undefined alpha)."""
    return transmit_energy(distance, params) + params.eta


def data_rates(sensors: np.ndarray, density_values: np.ndarray, grid: Grid, sensing: SensingParams, bits_per_detection: float = 1.0) -> np.ndarray:
    """r_i(s_i) = k int_Omega R p_i dx (bits per unit time). (N, 2) -> (N,)."""
    sensors = np.asarray(sensors, dtype=float).reshape(-1, 2)
    rates = np.zeros(len(sensors))
    for i, s in enumerate(sensors):
        idx = grid.cells_within(s, sensing.radius)
        p = detection_at_distance(np.linalg.norm(grid.centres[idx] - s, axis=1), sensing)
        rates[i] = bits_per_detection * float(np.sum(density_values[idx] * p)) * grid.cell_area
    return rates


def delivery_costs(sensors: np.ndarray, base: np.ndarray, params: RadioEnergyParams, radio_range: float | None = None) -> np.ndarray:
    """c_i(s): the least energy per bit to bring a bit from sensor i to the basestation, over
    multi-hop routes through other sensors (each hop u -> v costs E_tx(|u - v|) + E_rx).
    With ``radio_range`` None every pair is a link. (N, 2), (2,) -> (N,), inf if unreachable."""
    sensors = np.asarray(sensors, dtype=float).reshape(-1, 2)
    nodes = np.vstack([sensors, np.asarray(base, dtype=float).reshape(1, 2)])
    d = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=2)
    cost = transmit_energy(d, params) + params.eta
    if radio_range is not None:
        if not radio_range > 0:
            raise ValueError(f"radio_range must be > 0, got {radio_range}")
        cost = np.where(d <= radio_range, cost, 0.0)  # 0 = no edge for csgraph
    np.fill_diagonal(cost, 0.0)
    dist = dijkstra(csr_matrix(cost), directed=True, indices=len(sensors))  # from the base ...
    # ... is the same as to the base: the link cost is symmetric
    return dist[: len(sensors)]


def communication_cost(rates: np.ndarray, costs: np.ndarray) -> float:
    """G(s) = sum_i r_i(s_i) c_i(s)."""
    return float(np.dot(np.asarray(rates, dtype=float), np.asarray(costs, dtype=float)))


def combined_objective(coverage: float, communication: float, w1: float = 1.0, w2: float = 1.0) -> float:
    """J(s) = w1 F(s) - w2 G(s): coverage against the energy of reporting it."""
    return w1 * coverage - w2 * communication


def direct_cost_gradient(position: np.ndarray, base: np.ndarray, params: RadioEnergyParams) -> np.ndarray:
    """d c_i / d s_i for a direct link: c_i = E_tx(|s_i - b|) + E_rx, so n beta d^{n-2} (s_i - b). -> (2,)."""
    delta = np.asarray(position, dtype=float) - np.asarray(base, dtype=float)
    d = float(np.linalg.norm(delta))
    if d == 0.0:
        return np.zeros(2)
    return params.n * params.beta * d ** (params.n - 2.0) * delta


def combined_gradient(
    position: np.ndarray,
    neighbours: np.ndarray,
    base: np.ndarray,
    density,
    space,
    sensing: SensingParams,
    energy: RadioEnergyParams,
    bits_per_detection: float = 1.0,
    w1: float = 1.0,
    w2: float = 1.0,
) -> np.ndarray:
    """dJ/ds_i = w1 dF/ds_i - w2 d(r_i c_i)/ds_i with a direct link to the base (Appendix A).

    r_i = k int R p_i dx is F's formula for robot i alone, so its gradient is ``local_gradient``
    without neighbours; d(r_i c_i) = c_i dr_i + r_i dc_i. -> (2,).
    """
    from beaconswarm.agents.coverage.objective import local_coverage, local_gradient

    none = np.zeros((0, 2))
    rate = bits_per_detection * local_coverage(position, none, density, space, sensing)
    d_rate = bits_per_detection * local_gradient(position, none, density, space, sensing)
    cost = float(transmit_energy(np.linalg.norm(np.asarray(position, float) - base), energy)) + energy.eta
    d_cost = direct_cost_gradient(position, base, energy)
    dF = local_gradient(position, neighbours, density, space, sensing)
    return w1 * dF - w2 * (cost * d_rate + rate * d_cost)
