"""Iterative update of the mission-space model (§5.4.2, Fig. 37) for a slowly varying R(x, t).

Phases alternate: (1) the robots forget which cells they visited (not what they sensed) and
explore (F3) again, refreshing R-hat, merging their maps; (2) they
take up coverage positions chosen on the merged R-hat (greedy maximization of F, Eq. 33).
R(x, t) is frozen within a phase (it changes slowly against the robots' dynamics).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from beaconswarm.agents.coverage.maps import merge
from beaconswarm.agents.coverage.objective import coverage_objective
from beaconswarm.agents.coverage.robot import CoverageContext
from beaconswarm.agents.coverage.simulate import simulate
from beaconswarm.agents.coverage.params import SensingParams
from beaconswarm.agents.coverage.space import Grid


def greedy_placement(model_values: np.ndarray, grid: Grid, count: int, sensing: SensingParams, stride: int = 4) -> np.ndarray:
    """``count`` positions maximizing F on R-hat one robot at a time over every ``stride``-th
    free cell. -> (count, 2)."""
    if count < 1 or stride < 1:
        raise ValueError(f"count and stride must be >= 1, got {count}, {stride}")
    values = np.where(grid.free, np.nan_to_num(np.asarray(model_values, dtype=float), nan=0.0), 0.0)
    ny, nx = grid.shape
    iy, ix = np.mgrid[0:ny:stride, 0:nx:stride]
    candidates = (iy * nx + ix).ravel()
    candidates = grid.centres[candidates[grid.free[candidates]]]
    chosen: list[np.ndarray] = []
    for _ in range(count):
        gains = [coverage_objective(np.vstack(chosen + [c]), values, grid, sensing) for c in candidates]
        chosen.append(candidates[int(np.argmax(gains))])
    return np.array(chosen)


def iterative_update(
    context: CoverageContext,
    density_t: Callable[[np.ndarray, float], np.ndarray],
    starts: Sequence[Sequence[float]],
    phases: int,
    explore_iterations: int,
) -> list[dict]:
    """Run ``phases`` explore-then-cover cycles. Per phase: time, the merged model's mean absolute
    error against R(., t), and F under the true R(., t) of the placement from the fresh model and
    of the placement kept from the previous phase's model (the value of updating)."""
    if phases < 1 or explore_iterations < 1:
        raise ValueError(f"phases and explore_iterations must be >= 1, got {phases}, {explore_iterations}")
    grid, sensing = context.grid, context.params.sensing
    states, positions, previous = None, [tuple(s) for s in starts], None
    report = []
    for phase in range(phases):
        t = phase * explore_iterations
        truth = lambda x, t=t: density_t(x, t)  # noqa: E731
        if states is not None:  # a new sweep: every cell is interesting again, rho restarts
            states = [s._replace(map=s.map._replace(visited=np.full_like(s.map.visited, -1)), k=s.t) for s in states]
        run = simulate(positions, context, truth, explore_iterations, states=states)
        states, positions = run.states, [tuple(p) for p in run.positions[-1]]
        merged = states[0].map
        for s in states[1:]:
            merged = merge(merged, s.map)
        true_values = np.where(grid.free, truth(grid.centres), 0.0)
        known = merged.known & grid.free
        placement = greedy_placement(merged.value, grid, len(states), sensing)
        entry = {
            "phase": phase,
            "t": t,
            "model_error": float(np.mean(np.abs(np.nan_to_num(merged.value[known]) - true_values[known]))),
            "known_fraction": float(np.count_nonzero(known) / np.count_nonzero(grid.free)),
            "F_updated": coverage_objective(placement, true_values, grid, sensing),
            "F_stale": None if previous is None else coverage_objective(previous, true_values, grid, sensing),
        }
        report.append(entry)
        previous = placement
    return report
