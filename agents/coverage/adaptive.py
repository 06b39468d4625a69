"""Exploration on a density-adaptive tessellation, and Example 5.4.1's probabilistic visit model (§5.4, §6.3.2).

Adaptive tessellation. §6.3.2 notes that a Voronoi tessellation can "adapt [its cells'] size
according to the informativeness of the associated part of mission space", and the conclusions
ask for regions "adapted in size so as to consider R(x, t) as a key factor". We build a
centroidal Voronoi tessellation (Eq. 39 with a density, Lloyd's algorithm of §5.3.3, reused
from ``voronoi``) whose Lloyd weight is

    w(x) = floor + (1 - floor) (R-hat(x) / max R-hat)^power                    (weight, in [floor, 1])

Asymptotic law (Gersho 1979; Du, Faber & Gunzburger 1999): for a CVT in 2-D with density w the
generators' point density is proportional to w^(d / (d + 2)) = w^(1/2), so a cell's area goes as

    |V_j| ~ w(z_j)^(-1/2)        (cells are smaller where R-hat is large)

With ``power = 2`` (the default) and a negligible floor, |V_j| ~ 1 / R-hat: every cell holds
about the same expected number of events, int_{V_j} R dx. The ``floor`` keeps empty regions
(R-hat ~ 0 or unknown) in cells of bounded size: asymptotically the largest-to-smallest area
ratio is at most floor^(-1/2) (25 cells on the thesis's R with floor 0.1: 2.6 to 3.6, since
boundary cells do not follow the law exactly). Unknown R-hat (NaN) counts as 0, as in
``Grid.interpolate``.

Probabilistic visit model (Example 5.4.1). Eq. 42's interest of cell V_j is
int_{V_j} [1 - P_v(x, t - k)] rho(x, t - k) dx with P_v(x, t - k) "the probability that x has
been visited by at least one agent during the last t - k steps"; Example 5.4.1 says only that
P_v(x) ~ N(mu, sigma) for a robot without memory of the visited cells (centre visited more
often than the periphery). As written that is not a probability (the density peaks at
1 / (2 pi sigma^2), > 1 for sigma < 0.4), and it has no window t - k. We read sigma as the
standard deviation per axis (isotropic) and offer two normalizations:

* ``kind = "rate"`` (default): visits of x arrive at random (Poisson) at a rate that follows the
  Gaussian, lambda(x) = rate exp(-|x - mu|^2 / (2 sigma^2)) = rate 2 pi sigma^2 N(x; mu, sigma^2 I),
  so P_v(x, tau) = 1 - exp(-tau lambda(x)), tau = t - k: literally "visited at least once in
  the last t - k steps", a probability for every window, -> 1 where visits are frequent.
  Its drawback: (t - k) exp(-(t - k) lambda) grows only while (t - k) lambda < 1, so Eq. 42's
  requirement that [1 - P_v] rho increase with t holds only there;
* ``kind = "peak"``: the Gaussian scaled to peak 1, P_v(x) = exp(-|x - mu|^2 / (2 sigma^2)),
  independent of the window (so [1 - P_v] rho does grow with t), but 1 at mu whatever happened.

With memory (the existing ``exploration``), P_v degenerates to the deterministic case
(Example 5.4.1): 1 on the cells visited within the memory, 0 elsewhere
(:func:`memory_visit_probability`), and :func:`expected_interest` then equals
``exploration.interest``. rho(x, t - k) = t - k (Eq. 58), uniform on V_j, so the F2 interest is
(t - k) int_{V_j} (1 - P_v) dx; F3 divides it by the distance (Eq. 59); F1 leaves out rho
(Eq. 41).

Without memory the interest does not depend on which cells were visited, so nothing stops the
robot from choosing the same cell again: Proposition 5.4.1's premise (1 - P_v = 1 on every
unvisited cell, Eq. 45) fails, and :func:`explore` with a visit model shows it (on the §6.3
setting, 4 of 25 cells with F2 and 1 with F3 in 1000 iterations, against all 25 with memory).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from beaconswarm.agents.coverage.density import Density
from beaconswarm.agents.coverage.exploration import centroid_distances, choose_target, visit_radii
from beaconswarm.agents.coverage.maps import empty_map, record_samples
from beaconswarm.agents.coverage.objective import local_terms
from beaconswarm.agents.coverage.robot import CoverageContext, gradient_move, move_towards, sense
from beaconswarm.agents.coverage.simulate import apply_move, first_all_visited, path_length, simulate
from beaconswarm.agents.coverage.space import Grid
from beaconswarm.agents.coverage.voronoi import Tessellation, lloyd, quantization_cost

VISIT_KINDS = ("rate", "peak")


def density_weight(values: np.ndarray, power: float = 2.0, floor: float = 0.1) -> np.ndarray:
    """The Lloyd weight w = floor + (1 - floor) (R-hat / max R-hat)^power (module docstring).

    ``values`` (M,) R-hat per grid cell, NaN unknown (taken as 0). -> (M,) in [floor, 1].
    An all-zero R-hat gives the uniform weight 1 (nothing known: no reason to refine anywhere).
    """
    if not power > 0 or not np.isfinite(power):
        raise ValueError(f"power must be finite and > 0, got {power}")
    if not 0.0 <= floor <= 1.0:
        raise ValueError(f"floor must be in [0, 1], got {floor}")
    v = np.nan_to_num(np.asarray(values, dtype=float).reshape(-1), nan=0.0)
    if v.size == 0 or np.any(v < 0) or not np.all(np.isfinite(v)):
        raise ValueError("values must be a non-empty (M,) array of finite R-hat >= 0 (NaN = unknown)")
    top = float(v.max())
    if top == 0.0:
        return np.ones_like(v)
    return floor + (1.0 - floor) * (v / top) ** power


def adaptive_tessellation(
    grid: Grid,
    cells: int,
    rng: np.random.Generator,
    values: np.ndarray,
    power: float = 2.0,
    floor: float = 0.1,
    iterations: int = 500,
    restarts: int = 4,
) -> Tessellation:
    """A CVT of the free grid cells weighted by :func:`density_weight` of ``values`` (M,).

    Lloyd is ``voronoi.lloyd`` with ``density_values = w``. Its generators are started at free
    grid cells drawn with probability ~ w^(1/2), the asymptotic generator density: Lloyd moves
    generators across Omega only slowly and stops in local minima, so from uniform starts it
    leaves the dense regions with too few cells (exponent ~ -0.15 instead of -0.5 on a
    16:1 two-level weight). Of ``restarts`` runs the one with the lowest weighted N*H (Eq. 40,
    ``voronoi.quantization_cost``) is kept. The returned areas are the plain |V_j| and the
    centroids the uniform-density ones (Eq. 39 with rho = 1), because a robot visits a cell to
    sense all of it (``exploration``). Cells shrink as w^(-1/2) (Gersho).
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.shape != (len(grid.centres),):
        raise ValueError(f"values must have one R-hat per grid cell ({len(grid.centres)}), got {v.shape}")
    if restarts < 1:
        raise ValueError(f"restarts must be >= 1, got {restarts}")
    if cells < 1:
        raise ValueError(f"cells must be >= 1, got {cells}")
    free = np.nonzero(grid.free)[0]
    if len(free) < cells:
        raise ValueError(f"the grid has {len(free)} free cells, fewer than cells={cells}")
    w = density_weight(v, power, floor)
    p = np.sqrt(w[free])
    best, best_cost = None, np.inf
    for _ in range(restarts):
        start = grid.centres[rng.choice(free, size=cells, replace=False, p=p / p.sum())]
        tess = lloyd(start, grid, w, iterations)
        cost = quantization_cost(tess.generators, grid, w)
        if cost < best_cost:
            best, best_cost = tess, cost
    return best


def cell_means(tess: Tessellation, values: np.ndarray) -> np.ndarray:
    """Mean of per-grid-cell ``values`` (M,) over each Voronoi cell. -> (N,) (NaN on an empty cell)."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.shape != tess.labels.shape:
        raise ValueError(f"values must be {tess.labels.shape}, got {v.shape}")
    ok = tess.labels >= 0
    n = len(tess.generators)
    count = np.bincount(tess.labels[ok], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.bincount(tess.labels[ok], weights=v[ok], minlength=n) / count


def area_law_exponent(tess: Tessellation, weight: np.ndarray) -> float:
    """Least-squares slope of log |V_j| against log (mean of ``weight`` (M,) on V_j): -1/2 for Gersho's law."""
    w = cell_means(tess, weight)
    ok = (tess.areas > 0) & (w > 0)
    if ok.sum() < 2 or np.ptp(np.log(w[ok])) == 0:
        raise ValueError("weight must take at least two positive levels over the cells")
    return float(np.polyfit(np.log(w[ok]), np.log(tess.areas[ok]), 1)[0])


class VisitModel(NamedTuple):
    """Example 5.4.1: P_v(x) ~ N(mu, sigma) (module docstring). ``centre`` mu (2,), ``sigma`` (m),
    ``rate`` lambda(mu) in visits per iteration (``kind = "rate"`` only), ``kind`` "rate" | "peak"."""

    centre: tuple[float, float] = (0.5, 0.5)
    sigma: float = 0.25
    rate: float = 0.01
    kind: str = "rate"


def _check_model(model: VisitModel) -> np.ndarray:
    mu = np.asarray(model.centre, dtype=float)
    if mu.shape != (2,) or not np.all(np.isfinite(mu)):
        raise ValueError(f"centre must be a finite (2,) point, got {model.centre!r}")
    if not model.sigma > 0 or not np.isfinite(model.sigma):
        raise ValueError(f"sigma must be finite and > 0, got {model.sigma}")
    if not model.rate > 0 or not np.isfinite(model.rate):
        raise ValueError(f"rate must be finite and > 0, got {model.rate}")
    if model.kind not in VISIT_KINDS:
        raise ValueError(f"kind must be one of {VISIT_KINDS}, got {model.kind!r}")
    return mu


def gaussian_visit_probability(points: np.ndarray, tau: float, model: VisitModel = VisitModel()) -> np.ndarray:
    """Example 5.4.1's P_v(x, tau) at ``points`` (M, 2) for a window of tau = t - k >= 0 iterations. -> (M,) in [0, 1].

    "rate": 1 - exp(-tau rate g(x)); "peak": g(x); g(x) = exp(-|x - mu|^2 / (2 sigma^2)).
    """
    mu = _check_model(model)
    if not tau >= 0 or not np.isfinite(tau):
        raise ValueError(f"tau (t - k) must be finite and >= 0, got {tau}")
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must be (M, 2), got shape {p.shape}")
    g = np.exp(-0.5 * np.sum((p - mu) ** 2, axis=1) / model.sigma**2)
    return g if model.kind == "peak" else -np.expm1(-tau * model.rate * g)


def memory_visit_probability(tess: Tessellation, visited: np.ndarray) -> np.ndarray:
    """The deterministic P_v of a robot with memory (Example 5.4.1, Eq. 58): 1 on the grid cells
    of the Voronoi cells ``visited`` (N,) bool, 0 elsewhere (and on blocked cells). -> (M,)."""
    visited = np.asarray(visited, dtype=bool)
    if visited.shape != (len(tess.generators),):
        raise ValueError(f"visited must be ({len(tess.generators)},) bool, got {visited.shape}")
    ok = tess.labels >= 0
    p = np.zeros(len(tess.labels))
    p[ok] = visited[tess.labels[ok]]
    return p


def expected_interest(
    t: int,
    k: int,
    labels: np.ndarray,
    cells: int,
    cell_area: float,
    p_visited: np.ndarray,
    strategy: str,
    distances: np.ndarray | None = None,
) -> np.ndarray:
    """Eq. 42 per cell: rho(t - k) int_{V_j} [1 - P_v(x, t - k)] dx on the grid (F1: no rho,
    Eq. 41; F3: over |z_j - s_i|, Eq. 59). -> (cells,).

    ``labels`` (M,) Voronoi cell of each grid cell (-1 blocked), ``cell_area`` h^2,
    ``p_visited`` (M,) P_v at the grid cells (:func:`gaussian_visit_probability` or
    :func:`memory_visit_probability`), ``distances`` (cells,) > 0 for F3.
    """
    if strategy not in ("F1", "F2", "F3"):
        raise ValueError(f"strategy must be 'F1', 'F2' or 'F3', got {strategy!r}")
    if t < k:
        raise ValueError(f"t ({t}) must not precede k ({k})")
    labels = np.asarray(labels).reshape(-1)
    p = np.asarray(p_visited, dtype=float).reshape(-1)
    if p.shape != labels.shape:
        raise ValueError(f"p_visited must be {labels.shape} like labels, got {p.shape}")
    if np.any(p < 0) or np.any(p > 1) or not np.all(np.isfinite(p)):
        raise ValueError("p_visited must be probabilities in [0, 1]")
    if cells < 1 or labels.max(initial=-1) >= cells or not cell_area > 0:
        raise ValueError(f"need cells >= 1 covering labels (max {labels.max(initial=-1)}) and cell_area > 0, got {cells}, {cell_area}")
    ok = labels >= 0
    unseen = np.bincount(labels[ok], weights=1.0 - p[ok], minlength=cells) * cell_area
    rho = 1.0 if strategy == "F1" else float(t - k)
    score = unseen * rho
    if strategy == "F3":
        if distances is None:
            raise ValueError("F3 needs the distances from the robot to the cell centroids")
        d = np.asarray(distances, dtype=float)
        if d.shape != (cells,) or np.any(d <= 0):
            raise ValueError(f"distances must be ({cells},) and > 0")
        score = score / d
    return score


class Exploration(NamedTuple):
    """``visits`` (N,) visit episodes per cell (the robot reaches the cell's centroid, counted as
    in the §6.3 experiment); ``dwell`` (N,) iterations spent in each cell; ``first_visit`` (N,)
    first iteration of a visit (inf if never); ``all_visited_at`` first iteration by which every
    cell was visited (None if never); ``travel`` total path length (m); ``cells`` (T,) visited
    cell per iteration (-1 none); ``rhat`` (M,) the robot's final R-hat (NaN unknown), e.g. to
    re-tessellate with (the two phases of §5.4.2)."""

    visits: np.ndarray
    dwell: np.ndarray
    first_visit: np.ndarray
    all_visited_at: int | None
    travel: float
    cells: np.ndarray
    rhat: np.ndarray


def _summary(visiting: np.ndarray, inside: np.ndarray, n: int, travel: float, rhat: np.ndarray) -> Exploration:
    # an episode starts when the robot reaches a centroid it was not at on the step before
    starts = np.nonzero((visiting >= 0) & (np.concatenate([[-2], visiting[:-1]]) != visiting))[0]
    first = np.full(n, np.inf)
    for t in starts[::-1]:
        first[visiting[t]] = t
    return Exploration(
        np.bincount(visiting[starts], minlength=n),
        np.bincount(inside[inside >= 0], minlength=n),
        first,
        first_all_visited(visiting.reshape(-1, 1), n),
        travel,
        visiting,
        rhat,
    )


def explore(
    context: CoverageContext,
    density: Density,
    start: tuple[float, float],
    iterations: int,
    visit_model: VisitModel | None = None,
) -> Exploration:
    """One robot exploring ``context.tessellation`` with ``context.strategy`` (F1, F2 or F3).

    ``visit_model = None``: the robot with memory (``simulate``, P_v deterministic, Eqs. 58-59).
    Otherwise a robot without memory of the visited cells: its interest is
    :func:`expected_interest` with Example 5.4.1's P_v, and k (Eq. 42) is reset whenever it
    reaches a centroid, the only event it can tell; the rest is ``robot.step`` for one robot
    (R-hat from its own samples, Prop. 5.4.1's comparison with its coverage term, a convex
    Omega: straight moves).
    """
    if context.strategy not in ("F1", "F2", "F3"):
        raise ValueError(f"strategy must be 'F1', 'F2' or 'F3', got {context.strategy!r}")
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    tess, n = context.tessellation, len(context.tessellation.generators)
    if visit_model is None:
        run = simulate([start], context, density, iterations)
        return _summary(run.visits[:, 0], run.cells[:, 0], n, path_length(run.positions), run.states[0].map.value)
    _check_model(visit_model)
    if context.routes is not None:
        raise ValueError("the memoryless robot moves in straight lines: routes (non-convex Omega) are not supported")
    position = np.asarray(start, dtype=float).reshape(-1)
    if position.shape != (2,) or not context.space.contains(position[None, :])[0]:
        raise ValueError(f"start {list(start)} is not a point of the mission space")
    params, g = context.params, context.grid
    m = empty_map(len(g.centres), n)
    reach = visit_radii(tess.radii, params.sensing.radius, params.motion.max_step)
    k, previous, travel = 0, -1, 0.0
    visiting, inside = np.full(iterations, -1, dtype=np.int64), np.full(iterations, -1, dtype=np.int64)
    for t in range(iterations):
        reading = sense(density, g, position, params)
        m = record_samples(m, reading.cells, reading.values, t, 0)
        cell = int(tess.cell_of(position[None, :])[0])
        inside[t] = cell
        if np.linalg.norm(position - tess.centroids[cell]) <= reach[cell]:
            visiting[t] = cell
            if previous != cell:
                k = t  # it cannot tell a new cell from an old one: every arrival restarts rho
        previous = visiting[t]
        model = lambda x: g.interpolate(m.value, x)  # noqa: E731 - R-hat as a density
        gradient, stay = local_terms(position, np.zeros((0, 2)), model, context.space, params.sensing)
        p = gaussian_visit_probability(g.centres, float(t - k), visit_model)
        distances = centroid_distances(position, tess.centroids, params.motion.max_step)
        scores = expected_interest(t, k, tess.labels, n, g.cell_area, p, context.strategy, distances)
        target = choose_target(stay, scores)
        if target >= 0:
            displacement = move_towards(position, tess.centroids[target], params.motion)
        else:
            displacement = gradient_move(gradient, params.motion)[0]
        new = apply_move(position, displacement, context)
        travel += float(np.linalg.norm(new - position))
        position = new
    return _summary(visiting, inside, n, travel, m.value)


def visit_rank_correlation(visits: np.ndarray, tess: Tessellation, density: Density, per_area: bool = True) -> float:
    """Spearman rank correlation of ``visits`` (N,) (divided by |V_j| if ``per_area``) with R at the centroids.

    On a near-uniform CVT the two nearly coincide; on an adaptive tessellation visits per area
    measure how often a unit of Omega around a peak is visited (the §6.3.2 claim, Figs. 58b, 60).
    Much of that comes from the cells themselves: equal visits per cell would give
    rank(1 / |V_j|), which is close to rank(R) there by construction.
    """
    from scipy.stats import spearmanr

    v = np.asarray(visits, dtype=float)
    if v.shape != tess.areas.shape:
        raise ValueError(f"visits must be {tess.areas.shape}, got {v.shape}")
    score = v / tess.areas if per_area else v
    return float(spearmanr(score, density(tess.centroids)).statistic)
