"""Exploration of an unknown mission space over a Voronoi tessellation (§5.4, Eqs. 41-47, 58-59).

A robot maximizes F1 (Eq. 41), F2 (Eq. 58) or F3 (Eq. 59): its own coverage term competes with
the interest of each cell not visited within the memory window,

    F1:  |V_j|                                  (Eq. 41, no growth: a rich spot can hold it for ever)
    F2:  |V_j| rho(t - k)                       (Eq. 58, P_v = 0 on V_j, rho uniform on V_j)
    F3:  |V_j| rho(t - k) / |z_j - s_i|          (Eq. 59)

with rho(t - k) = t - k and k the time the robot last visited a cell it had not visited
(within the memory window). Eq. 59 measures the distance from z_c, the centroid of the cell the
robot is in; we measure it from the robot itself (the two coincide right after a visit, and
in between s_i is what the robot knows), floored so that an unvisited cell the robot stands
in is very attractive rather than infinitely so. In a non-convex Omega the distance is the
geodesic one on the grid (``routes``).

A cell is *visited* when the robot is close enough to its centroid that its sensing disk holds
the whole cell (thesis §6.3.2: "each Voronoi partition can be completely measured by on-board
sensors when the agent is located on its centroid"), so visiting every cell means having sensed
all of Omega. The robot heads for the best cell once that cell's interest beats its own coverage
term int_{Omega_i} R P_i dx (Prop. 5.4.1); otherwise it climbs the coverage gradient.
"""

from __future__ import annotations

import numpy as np

STRATEGIES = ("gradient", "F1", "F2", "F3")


def interest(
    t: int,
    k: int,
    areas: np.ndarray,
    unvisited: np.ndarray,
    strategy: str,
    distances: np.ndarray | None = None,
) -> np.ndarray:
    """Per-cell interest term of F1, F2 or F3 (module docstring). -> (V,), 0 on visited cells."""
    if strategy not in ("F1", "F2", "F3"):
        raise ValueError(f"strategy must be 'F1', 'F2' or 'F3', got {strategy!r}")
    if t < k:
        raise ValueError(f"t ({t}) must not precede k ({k})")
    areas = np.asarray(areas, dtype=float)
    unvisited = np.asarray(unvisited, dtype=bool)
    if areas.shape != unvisited.shape:
        raise ValueError(f"areas {areas.shape} and unvisited {unvisited.shape} must match")
    rho = 1.0 if strategy == "F1" else float(t - k)
    score = areas * rho * unvisited
    if strategy == "F3":
        if distances is None:
            raise ValueError("F3 needs the distances from the robot to the cell centroids")
        d = np.asarray(distances, dtype=float)
        if d.shape != areas.shape or np.any(d <= 0):
            raise ValueError(f"distances must be {areas.shape} and > 0")
        score = score / d
    return score


def centroid_distances(position: np.ndarray, centroids: np.ndarray, floor: float) -> np.ndarray:
    """|z_j - s_i| for F3, at least ``floor`` (> 0). (2,), (V, 2) -> (V,)."""
    if not floor > 0:
        raise ValueError(f"floor must be > 0, got {floor}")
    return np.maximum(np.linalg.norm(np.asarray(centroids, dtype=float) - position, axis=1), floor)


def visit_radii(radii: np.ndarray, sensing_radius: float, minimum: float) -> np.ndarray:
    """How close to a centroid counts as a visit: D - (cell radius), so the disk holds the cell,
    but never less than ``minimum`` (a cell wider than the disk is visited at its centroid)."""
    return np.maximum(sensing_radius - np.asarray(radii, dtype=float), minimum)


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


def visit_bound_with_travel(
    areas: np.ndarray, r_bar: float, omega_area: float, diameter: float, max_step: float, strategy: str
) -> float:
    """Eq. 43 with the travel time the proposition leaves out (F2, F3; convex Omega).

    After each visit of a new cell, within w iterations some unvisited cell's interest exceeds
    any coverage term (w = R-bar |Omega| / min |V| for F2; for F3 the interest is divided by a
    distance of at most diam(Omega), so w grows by that factor), and rho only grows until the
    next new visit, so the robot then heads for a cell at full speed: at most
    diam / max_step + 1 iterations. N cells: t <= N (w + diam / max_step + 1).
    """
    if strategy not in ("F2", "F3"):
        raise ValueError(f"strategy must be 'F2' or 'F3', got {strategy!r}")
    if not diameter > 0 or not max_step > 0:
        raise ValueError(f"diameter and max_step must be > 0, got {diameter}, {max_step}")
    wait = visit_bound(areas, r_bar, omega_area) / len(areas)
    if strategy == "F3":
        wait *= max(diameter, 1.0)
    return float(len(areas) * (wait + diameter / max_step + 1.0))
