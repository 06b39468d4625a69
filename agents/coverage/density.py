"""Event densities R(x) (Eq. 31), the thesis's mixture (Eqs. 55-56) and a drifting variant."""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from beaconswarm.agents.coverage.params import THESIS_PEAKS

Density = Callable[[np.ndarray], np.ndarray]
"""(M, 2) points -> (M,) R(x) >= 0."""


def gaussian_mixture(
    points: np.ndarray, peaks: Sequence[tuple[Sequence[float], float]] = THESIS_PEAKS
) -> np.ndarray:
    """Eq. 55: R(x) = (1/K) sum_k N(x; mu_k, var_k I). (M, 2) -> (M,).

    The Gaussians are normalized on the plane, so R integrates to a little under 1 on the
    unit square (mass outside it is cut off).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if not peaks:
        raise ValueError("peaks must name at least one (centre, variance)")
    total = np.zeros(len(points))
    for centre, variance in peaks:
        if not variance > 0:
            raise ValueError(f"peak variance must be > 0, got {variance}")
        d2 = np.sum((points - np.asarray(centre, dtype=float)) ** 2, axis=1)
        total += np.exp(-0.5 * d2 / variance) / (2.0 * np.pi * variance)
    return total / len(peaks)


def thesis_density(points: np.ndarray) -> np.ndarray:
    """R(x) of §6.3 (Eqs. 55-56)."""
    return gaussian_mixture(points, THESIS_PEAKS)


def peak_value(peaks: Sequence[tuple[Sequence[float], float]] = THESIS_PEAKS) -> float:
    """R-bar = max_x R(x), found on the peak centres then refined by a local search."""
    from scipy.optimize import minimize

    best = 0.0
    for centre, _ in peaks:
        result = minimize(lambda p: -gaussian_mixture(p[None, :], peaks)[0], np.asarray(centre, float))
        best = max(best, -float(result.fun))
    return best


def drifting_density(speed: Sequence[float] = (0.0, -0.0005)) -> Callable[[np.ndarray, float], np.ndarray]:
    """A slowly time-varying R(x, t): the thesis's peaks translated by ``speed`` m per iteration."""
    v = np.asarray(speed, dtype=float)

    def density(points: np.ndarray, t: float) -> np.ndarray:
        moved = tuple((tuple(np.asarray(c) + v * t), var) for c, var in THESIS_PEAKS)
        return gaussian_mixture(points, moved)

    return density


def bumps_density(
    points: np.ndarray,
    t: float,
    centres: np.ndarray,
    spreads: np.ndarray,
    weights: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    velocities: np.ndarray,
) -> np.ndarray:
    """R(x, t) = sum_k w_k N(x; c_k + v_k t, s_k^2 I) / sum_k w_k over the bumps with
    start_k <= t < end_k (Eq. 55 with weights; a bump gone leaves the others' scale unchanged).

    ``points`` (M, 2); ``centres``, ``velocities`` (K, 2); ``spreads`` (standard deviations, m),
    ``weights``, ``starts``, ``ends`` (K,) (``inf`` for ever). -> (M,).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    weights = np.asarray(weights, dtype=float)
    total = np.zeros(len(points))
    for c, s, w, a, b, v in zip(centres, spreads, weights, starts, ends, velocities):
        if not a <= t < b:
            continue
        variance = float(s) ** 2
        d2 = np.sum((points - (np.asarray(c, dtype=float) + np.asarray(v, dtype=float) * t)) ** 2, axis=1)
        total += w * np.exp(-0.5 * d2 / variance) / (2.0 * np.pi * variance)
    return total / float(np.sum(weights))
