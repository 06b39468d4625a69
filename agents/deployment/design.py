"""Candidate location of a new beacon designed by a pair of beacons (Algorithms 4 and 5, Fig. 29).

The designer A, its partner B and the third beacon C of their triplet predict the variance map
V(x) of the triplet: V(x) is the variance with which a beacon placed at x would localize itself
from A, B and C (Sec. 4.3: "the uncertainty about the self location of new deployed beacons").
The acceptable region Omega-bar (Sec. 4.3.2, step 2) is the set of x that

- lie within d_MAX of both designers (the d_MAX constraint of the new pair),
- lie on the far side of line AB from C (the new triangle grows outwards, Fig. 29),
- keep at least `separation` from every existing beacon ("avoiding taken locations"),
- lie inside Omega.

Algorithm 4 minimizes V over Omega-bar; Algorithm 5 minimizes V(x) / |x - A|, which favours
points far from the designer and so keeps a triangle-like growth. The circle through the three
beacons has V = inf and is avoided by construction. Erratum to Sec. 4.3.1 / Fig. 26: the lines
through two beacons are NOT singular for ToTal (its exact first-order covariance, checked by
Monte Carlo in the tests, is finite and small there), so nothing keeps a candidate off them; the
thesis's maps show them only because its variance derivation is wrong (design.md, errata).

The search is coarse-to-fine: a `coarse` x `coarse` lattice over the box of the far half of the
lens (in the edge's frame; finer when it misses a small Omega-bar), then `levels` refinements
around the `keep` best distinct points, each a `fine` x `fine` lattice spanning +-1.5 of the
previous step (repeated at one scale while the best point still moves) — a few thousand variance evaluations instead of a 10^6-point map, fast enough
for one beacon tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment.params import SEARCH_COARSE, SEARCH_FINE, SEARCH_KEEP, SEARCH_LEVELS
from beaconswarm.agents.deployment.quality import as_covariances, mean_variance, triplet_covariance

ALGORITHMS = (4, 5)


@dataclass(frozen=True)
class Design:
    """A designed candidate. `position` is None when Omega-bar is empty (then values are inf)."""

    position: np.ndarray | None
    objective: float
    variance: float
    evaluations: int


def acceptable(points, designer, partner, third, taken, polygon, d_max: float, separation: float) -> np.ndarray:
    """Membership of `points (M, 2)` in Omega-bar (module doc), `(M,)` bool."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    a, b, c = (np.asarray(v, dtype=float) for v in (designer, partner, third))
    da, db = pts - a, pts - b
    d2 = d_max * d_max
    ok = (np.einsum("ij,ij->i", da, da) <= d2) & (np.einsum("ij,ij->i", db, db) <= d2)
    ok &= np.sign(_cross(b - a, da)) == -np.sign(_cross(b - a, c - a))
    idx = np.flatnonzero(ok)
    tk = np.asarray(taken, dtype=float).reshape(-1, 2)
    # only beacons that can be within `separation` of the lens matter
    tk = tk[np.linalg.norm(tk - 0.5 * (a + b), axis=1) <= d_max + separation]
    if len(tk) and len(idx):
        diff = pts[idx, None, :] - tk[None]
        far = np.all(np.einsum("ijk,ijk->ij", diff, diff) >= separation * separation, axis=1)
        idx = idx[far]
    if len(idx):
        idx = idx[poly_.contains(polygon, pts[idx])]
    out = np.zeros(len(pts), dtype=bool)
    out[idx] = True
    return out


def _cross(u, v) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def objective(points, triplet, covariances, bearing_var: float, algorithm: int) -> tuple[np.ndarray, np.ndarray]:
    """(objective, V) at `points (M, 2)` for the triplet `(3, 2)` = (designer, partner, third).

    Algorithm 4: V. Algorithm 5: V / distance to the designer. Both `(M,)`, inf where singular.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    tri = np.asarray(triplet, dtype=float)
    cov = as_covariances(covariances, 3)
    m = len(pts)
    v = mean_variance(
        triplet_covariance(pts, np.broadcast_to(tri, (m, 3, 2)), np.broadcast_to(cov, (m, 3, 2, 2)), bearing_var)
    )
    if algorithm == 4:
        return v, v
    dist = np.linalg.norm(pts - tri[0], axis=1)
    with np.errstate(divide="ignore"):
        return np.where(dist > 0, v / dist, np.inf), v


def design_candidate(
    triplet,
    covariances,
    taken,
    polygon,
    d_max: float,
    bearing_var: float,
    separation: float,
    algorithm: int = 5,
    coarse: int = SEARCH_COARSE,
    fine: int = SEARCH_FINE,
    levels: int = SEARCH_LEVELS,
    keep: int = SEARCH_KEEP,
) -> Design:
    """Design the candidate of Algorithm 4 or 5 for `triplet (3, 2)` = (designer, partner, third).

    `covariances`: the three beacons' position covariances (scalar, `(3,)` or `(3, 2, 2)`);
    `taken (K, 2)`: existing beacons. Returns the best acceptable point found (module doc).
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm: expected 4 or 5, got {algorithm!r}")
    if d_max <= 0:
        raise ValueError(f"d_max: must be > 0, got {d_max}")
    if coarse < 3 or fine < 5 or levels < 0 or keep < 1:
        raise ValueError(
            f"coarse/fine/levels/keep: need coarse >= 3, fine >= 5, levels >= 0, keep >= 1, got {coarse}, {fine}, {levels}, {keep}"
        )
    tri = np.asarray(triplet, dtype=float).reshape(3, 2)
    a, b, c = tri
    half_ab = 0.5 * np.linalg.norm(b - a)
    if half_ab == 0 or half_ab > d_max:
        return Design(None, np.inf, np.inf, 0)
    # frame of the far half-lens: origin at the edge's midpoint, u along AB, w away from C
    u_axis = (b - a) / (2 * half_ab)
    w_axis = np.array([-u_axis[1], u_axis[0]])
    if np.dot(c - a, w_axis) > 0:
        w_axis = -w_axis
    frame = np.stack([u_axis, w_axis])
    origin = 0.5 * (a + b)
    u_max = d_max - half_ab
    w_max = np.sqrt(d_max**2 - half_ab**2)
    evaluations = 0

    def evaluate(local):
        nonlocal evaluations
        pts = origin + local @ frame
        ok = acceptable(pts, a, b, c, taken, polygon, d_max, separation)
        obj = np.full(len(pts), np.inf)
        if ok.any():
            obj[ok] = objective(pts[ok], tri, covariances, bearing_var, algorithm)[0]
            evaluations += int(ok.sum())
        return obj

    # coarse lattice over the half-lens' box; finer when it misses a small Omega-bar
    for n in (coarse, 2 * coarse - 1):
        su, sw = np.linspace(-u_max, u_max, n), np.linspace(0.0, w_max, n)
        local = np.stack(np.meshgrid(su, sw), axis=-1).reshape(-1, 2)
        obj = evaluate(local)
        if np.isfinite(obj).any():
            break
    else:
        return Design(None, np.inf, np.inf, evaluations)
    step = np.array([su[1] - su[0], sw[1] - sw[0]])
    u = np.linspace(-1.0, 1.0, fine)
    unit_offsets = np.stack(np.meshgrid(u, u), axis=-1).reshape(-1, 2)
    level, stay = 0, 0
    best_prev = None
    while True:
        picks = _distinct_best(local, obj, keep, 1.5 * step)
        local, obj = local[picks], obj[picks]
        # pattern search: stay at this scale while the best point still moves (along a
        # boundary arc the minimum can lie several steps away), then refine
        moved = best_prev is not None and np.any(np.abs(local[0] - best_prev) > 0.5 * step)
        best_prev = local[0].copy()
        if moved and stay < 3:
            stay += 1
        else:
            if level == levels:
                break
            level, stay = level + 1, 0
            step = step * 3.0 / (fine - 1)
        cand = (local[:, None, :] + 1.5 * step * unit_offsets[None]).reshape(-1, 2)
        local = np.concatenate([local, cand])
        obj = np.concatenate([obj, evaluate(cand)])
    i = int(np.argmin(obj))
    p = origin + local[i] @ frame
    v = float(objective(p[None], tri, covariances, bearing_var, 4)[1][0])
    return Design(p, float(obj[i]), v, evaluations)


def _distinct_best(points: np.ndarray, values: np.ndarray, keep: int, radius: np.ndarray) -> np.ndarray:
    """Indices of up to `keep` best finite values, no two within `radius` (per axis) of each other."""
    left = np.isfinite(values)
    picks = []
    while left.any() and len(picks) < keep:
        i = int(np.flatnonzero(left)[np.argmin(values[left])])
        picks.append(i)
        left &= np.any(np.abs(points - points[i]) > radius, axis=1)
    return np.asarray(picks, dtype=int)


def line_distance(point, triplet) -> float:
    """Distance of `point (2,)` to the nearest of the 3 lines through two of the triplet's beacons."""
    p = np.asarray(point, dtype=float)
    t = np.asarray(triplet, dtype=float).reshape(3, 2)
    dists = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        d = t[j] - t[i]
        dists.append(abs(_cross(d, p - t[i])) / np.linalg.norm(d))
    return float(min(dists))


def circle_distance(point, triplet) -> float:
    """Distance of `point (2,)` to the circle through the triplet's beacons (inf if collinear)."""
    p = np.asarray(point, dtype=float)
    (ax, ay), (bx, by), (cx, cy) = np.asarray(triplet, dtype=float).reshape(3, 2)
    den = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if abs(den) <= 1e-15:
        return float("inf")
    ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / den
    uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / den
    return float(abs(np.hypot(p[0] - ux, p[1] - uy) - np.hypot(ax - ux, ay - uy)))


def singular_distance(point, triplet) -> float:
    """Distance of `point (2,)` to the triplet's singular set of Fig. 26: its lines and circle."""
    return min(line_distance(point, triplet), circle_distance(point, triplet))
