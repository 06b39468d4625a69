"""Exploration of an unknown mission space over a Voronoi tessellation (§5.4, Eqs. 41-47, 58-59).

A robot maximizes F2 (Eq. 58) or F3 (Eq. 59): its own coverage term competes with the interest
of each cell not visited within the memory window,

    F2:  |V_j| rho(t - k)                       (Eq. 58, P_v = 0 on V_j, rho uniform on V_j)
    F3:  |V_j| rho(t - k) / |z_j - z_c|,  j != c  (Eq. 59, z_c the centroid of the robot's cell)

with rho(t - k) = t - k and k the time the robot last entered a cell it had not visited.
The robot heads for the best cell once that cell's interest beats its coverage term
int_{Omega_i} R P_i dx; otherwise it climbs the coverage gradient.
"""

from __future__ import annotations

import numpy as np

STRATEGIES = ("gradient", "F2", "F3")


def interest(
    t: int,
    k: int,
    areas: np.ndarray,
    unvisited: np.ndarray,
    strategy: str,
    centroids: np.ndarray | None = None,
    current: int | None = None,
) -> np.ndarray:
    """Per-cell interest term of F2 or F3 (module docstring). -> (V,), 0 on visited cells."""
    if strategy not in ("F2", "F3"):
        raise ValueError(f"strategy must be 'F2' or 'F3', got {strategy!r}")
    if t < k:
        raise ValueError(f"t ({t}) must not precede k ({k})")
    areas = np.asarray(areas, dtype=float)
    unvisited = np.asarray(unvisited, dtype=bool)
    if areas.shape != unvisited.shape:
        raise ValueError(f"areas {areas.shape} and unvisited {unvisited.shape} must match")
    score = areas * float(t - k) * unvisited
    if strategy == "F3":
        if centroids is None or current is None:
            raise ValueError("F3 needs the cell centroids and the current cell")
        d = np.linalg.norm(np.asarray(centroids, dtype=float) - centroids[current], axis=1)
        score = np.divide(score, d, out=np.zeros_like(score), where=d > 0)
        score[current] = 0.0  # Eq. 59 sums over i != j
    return score


def choose_target(stay_value: float, scores: np.ndarray) -> int:
    """Index of the cell to head for, or -1 to keep climbing the coverage gradient.

    Ties go to the lowest index, so the choice is deterministic.
    """
    j = int(np.argmax(scores))
    return j if scores[j] > stay_value else -1


def visit_bound(areas: np.ndarray, r_bar: float, omega_area: float) -> float:
    """Proposition 5.4.1 (Eq. 43) with k = 0, rho(t) = t: t* = N R-bar |Omega| / min_i |V_i|.

    The proposition's reading: once rho exceeds R-bar |Omega| / |V_i| (Eq. 46) the unvisited
    cell V_i beats any coverage term (which is at most R-bar |Omega_i| <= R-bar |Omega|, Eq. 44);
    N cells, each at most that long. Travel time is not in the statement: the experiment checks
    the bound numerically.
    """
    areas = np.asarray(areas, dtype=float)
    if len(areas) == 0 or np.any(areas <= 0):
        raise ValueError("every Voronoi cell must have a positive area")
    if not r_bar > 0 or not omega_area > 0:
        raise ValueError(f"r_bar and omega_area must be > 0, got {r_bar}, {omega_area}")
    return float(len(areas) * r_bar * omega_area / areas.min())
