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
points far from the designer and so keeps a triangle-like growth. Both singular sets of the
triplet (the lines through two beacons and the circle through all three, Fig. 26) have V = inf
and are avoided by construction.

The search is coarse-to-fine: a coarse lattice over the bounding box of the two d_MAX discs,
then `levels` refinements around the `keep` best points, each lattice `coarse` x `coarse` with a
step (coarse - 1) / 2 times finer — a few thousand variance evaluations instead of a 10^6-point
map, fast enough for one beacon tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.deployment import polygon as poly_
from agents.deployment.params import SEARCH_COARSE, SEARCH_KEEP, SEARCH_LEVELS
from agents.deployment.quality import as_covariances, mean_variance, triplet_covariance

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
    ok = (np.linalg.norm(pts - a, axis=1) <= d_max) & (np.linalg.norm(pts - b, axis=1) <= d_max)
    side_c = _cross(b - a, c - a)
    ok &= np.sign(_cross(b - a, pts - a)) == -np.sign(side_c)
    tk = np.asarray(taken, dtype=float).reshape(-1, 2)
    if len(tk):
        ok &= np.min(np.linalg.norm(pts[:, None] - tk[None], axis=-1), axis=1) >= separation
    ok[ok] = poly_.contains(polygon, pts[ok])
    return ok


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


def design(
    triplet,
    covariances,
    taken,
    polygon,
    d_max: float,
    bearing_var: float,
    separation: float,
    algorithm: int = 5,
    coarse: int = SEARCH_COARSE,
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
    if coarse < 3 or levels < 0 or keep < 1:
        raise ValueError(f"coarse/levels/keep: need coarse >= 3, levels >= 0, keep >= 1, got {coarse}, {levels}, {keep}")
    tri = np.asarray(triplet, dtype=float).reshape(3, 2)
    a, b, c = tri
    lo = np.maximum(a, b) - d_max
    hi = np.minimum(a, b) + d_max
    if np.any(hi < lo):
        return Design(None, np.inf, np.inf, 0)
    step = (hi - lo) / (coarse - 1)
    centres = [(lo + hi) / 2]
    half = (hi - lo) / 2
    best_pts = np.zeros((0, 2))
    best_obj = np.zeros(0)
    evaluations = 0
    for _ in range(levels + 1):
        u = np.linspace(-1.0, 1.0, coarse)
        offs = np.stack(np.meshgrid(u, u), axis=-1).reshape(-1, 2) * half
        pts = (np.asarray(centres)[:, None, :] + offs[None]).reshape(-1, 2)
        pts = np.concatenate([pts, best_pts])
        ok = acceptable(pts, a, b, c, taken, polygon, d_max, separation)
        obj = np.full(len(pts), np.inf)
        if ok.any():
            obj[ok] = objective(pts[ok], tri, covariances, bearing_var, algorithm)[0]
            evaluations += int(ok.sum())
        finite = np.flatnonzero(np.isfinite(obj))
        if len(finite) == 0:
            if len(best_pts) == 0 and _ == 0:
                return Design(None, np.inf, np.inf, evaluations)
            break
        order = finite[np.argsort(obj[finite], kind="stable")]
        picks: list[int] = []
        for i in order:  # keep distinct points: one per neighbourhood of this level's step
            if all(np.any(np.abs(pts[i] - pts[j]) > step) for j in picks):
                picks.append(int(i))
            if len(picks) == keep:
                break
        best_pts, best_obj = pts[picks], obj[picks]
        centres = list(best_pts)
        half = step
        step = step * 2.0 / (coarse - 1)
    i = int(np.argmin(best_obj))
    p = best_pts[i]
    v = float(objective(p[None], tri, covariances, bearing_var, 4)[1][0])
    return Design(p.copy(), float(best_obj[i]), v, evaluations)


def singular_distance(point, triplet) -> float:
    """Distance of `point (2,)` to the triplet's singular set: its 3 lines and its circumcircle.

    inf-free: collinear triplets have no circle and only their lines count.
    """
    p = np.asarray(point, dtype=float)
    t = np.asarray(triplet, dtype=float).reshape(3, 2)
    dists = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        d = t[j] - t[i]
        dists.append(abs(_cross(d, p - t[i])) / np.linalg.norm(d))
    (ax, ay), (bx, by), (cx, cy) = t
    den = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if abs(den) > 1e-15:
        ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / den
        uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / den
        r = np.hypot(ax - ux, ay - uy)
        dists.append(abs(np.hypot(p[0] - ux, p[1] - uy) - r))
    return float(min(dists))
