"""Predicted triangulation variance of points given a beacon set, and placement quality (Eq. 30).

The variance of a point is the mean of the x and y variances, (var_x + var_y) / 2 in m^2 (the
quantity the thesis's maps plot, Sec. 6.2), of the first-order ToTal covariance
(`agents.localization.total_covariance`) with the bearings a robot at that point, heading 0,
would measure. A robot uses the beacons within d_MAX ("usable"); fewer than 3 usable beacons, or
only singular triplets, leave the point uncovered: variance inf.

Triplet selection rules: "best" takes the usable triplet of smallest predicted variance (the min
of Eq. 30); "closest" takes the three closest usable beacons (the common rule, Sec. 6.2.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaconswarm.agents.localization import bearings_to, total_covariance

RULES = ("best", "closest")
RANGE_TOL = 1e-9
"""Relative slack on "within d_max": lattice neighbours sit at exactly d_max, up to rounding."""
_CHUNK = 1 << 17  # entries per batched covariance call: bounds memory, keeps numpy busy


def as_covariances(beacon_var, n: int) -> np.ndarray:
    """Per-beacon 2x2 position covariances `(n, 2, 2)` from a scalar, `(n,)` or `(n, 2, 2)`."""
    v = np.asarray(beacon_var, dtype=float)
    if v.ndim == 0 or v.shape == (n,):
        return np.broadcast_to(v, (n,))[:, None, None] * np.eye(2)
    if v.shape == (n, 2, 2):
        return v
    raise ValueError(f"beacon_var: expected a scalar, ({n},) or ({n}, 2, 2), got shape {v.shape}")


def triplet_covariance(points, triplets, covariances, bearing_var: float) -> np.ndarray:
    """Position covariance `(E, 2, 2)` of robots at `points (E, 2)` using `triplets (E, 3, 2)`.

    `covariances (E, 3, 2, 2)` are the triplet beacons' position covariances. NaN where the
    triplet is singular for that point (circumcircle, collinear pair).
    """
    pts = np.asarray(points, dtype=float)
    pose = np.concatenate([pts, np.zeros(pts.shape[:-1] + (1,))], axis=-1)
    bearings = bearings_to(pose, triplets)
    with np.errstate(divide="ignore", invalid="ignore"):  # singular points come back inf/NaN
        return total_covariance(triplets, bearings, covariances, bearing_var)[..., :2, :2]


def mean_variance(cov: np.ndarray) -> np.ndarray:
    """(var_x + var_y) / 2 of covariances `(..., 2, 2)`; inf where NaN or not positive."""
    with np.errstate(invalid="ignore"):
        v = 0.5 * (cov[..., 0, 0] + cov[..., 1, 1])
    return np.where(np.isfinite(v) & (v > 0), v, np.inf)


def candidate_triplets(beacons: np.ndarray, d_max: float, must_include: int | None = None) -> np.ndarray:
    """Index triplets `(T, 3)` (sorted) whose beacons are pairwise within 2 d_max.

    Only those can all be within d_max of one point. With `must_include`, only the triplets that
    contain that beacon (the new triplets when it is added).
    """
    b = np.asarray(beacons, dtype=float)
    n = len(b)
    if n < 3:
        return np.zeros((0, 3), dtype=int)
    near = np.linalg.norm(b[:, None] - b[None], axis=-1) <= 2.0 * d_max * (1 + RANGE_TOL)
    np.fill_diagonal(near, False)
    out = []
    firsts = range(n) if must_include is None else [must_include]
    for i in firsts:
        nb = np.flatnonzero(near[i])
        if must_include is None:
            nb = nb[nb > i]
        for a_pos, j in enumerate(nb):
            ks = nb[a_pos + 1:]
            ks = ks[near[j, ks]]
            if len(ks):
                out.append(np.column_stack([np.full(len(ks), i), np.full(len(ks), j), ks]))
    if not out:
        return np.zeros((0, 3), dtype=int)
    t = np.sort(np.concatenate(out), axis=1)
    return t


def point_variance(
    points,
    beacons,
    beacon_var,
    bearing_var: float,
    d_max: float,
    rule: str = "best",
    triplets: np.ndarray | None = None,
    return_triplet: bool = False,
):
    """Predicted variance `(M,)` of robots at `points (M, 2)` given `beacons (N, 2)`.

    `beacon_var`: scalar, `(N,)` or `(N, 2, 2)`. `rule`: "best" or "closest" (module doc).
    `triplets (T, 3)` restricts "best" to those index triplets (default: all candidates). With
    `return_triplet`, also the chosen triplet per point `(M, 3)` (-1 where uncovered).
    """
    if rule not in RULES:
        raise ValueError(f"rule: expected one of {RULES}, got {rule!r}")
    if d_max <= 0:
        raise ValueError(f"d_max: must be > 0, got {d_max}")
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    b = np.asarray(beacons, dtype=float).reshape(-1, 2)
    cov = as_covariances(beacon_var, len(b))
    m = len(pts)
    best = np.full(m, np.inf)
    chosen = np.full((m, 3), -1, dtype=int)
    if len(b) < 3 or m == 0:
        return (best, chosen) if return_triplet else best
    dist = np.linalg.norm(pts[:, None, :] - b[None], axis=-1)
    # a robot standing on a beacon has no bearing to it
    usable = (dist <= d_max * (1 + RANGE_TOL)) & (dist > RANGE_TOL * d_max)
    if rule == "closest":
        order = np.argsort(dist, axis=1, kind="stable")[:, :3]
        ok = np.take_along_axis(usable, order, axis=1).all(axis=1)
        idx = np.flatnonzero(ok)
        tri = np.sort(order[idx], axis=1)
        v = mean_variance(triplet_covariance(pts[idx], b[tri], cov[tri], bearing_var))
        best[idx] = v
        chosen[idx] = np.where(np.isfinite(v)[:, None], tri, -1)
        return (best, chosen) if return_triplet else best
    t = candidate_triplets(b, d_max) if triplets is None else np.asarray(triplets, dtype=int).reshape(-1, 3)
    if len(t) == 0:
        return (best, chosen) if return_triplet else best
    # Points usable for a triplet = within d_max of all three beacons: flat (point, triplet) pairs.
    mask = usable[:, t[:, 0]] & usable[:, t[:, 1]] & usable[:, t[:, 2]]
    pi, ti = np.nonzero(mask)
    for s in range(0, len(pi), _CHUNK):
        p_c, t_c = pi[s:s + _CHUNK], t[ti[s:s + _CHUNK]]
        v = mean_variance(triplet_covariance(pts[p_c], b[t_c], cov[t_c], bearing_var))
        # per point, the smallest value of this chunk: sort by (point, value), keep the first
        order = np.lexsort((v, p_c))
        p_s, v_s = p_c[order], v[order]
        first = np.ones(len(p_s), dtype=bool)
        first[1:] = p_s[1:] != p_s[:-1]
        p_f, v_f, t_f = p_s[first], v_s[first], t_c[order][first]
        better = v_f < best[p_f]
        best[p_f[better]] = v_f[better]
        chosen[p_f[better]] = t_f[better]
    return (best, chosen) if return_triplet else best


def add_beacon_variance(points, variance, beacons, beacon_var, bearing_var: float, d_max: float, new: int) -> np.ndarray:
    """Update a "best"-rule variance `(M,)` after beacon index `new` joined `beacons`.

    Beacons' covariances never change once deployed, so only the triplets containing the new
    beacon can lower a point's minimum: min(old, min over the new triplets). Returns a new array.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.array(variance, dtype=float, copy=True)
    b = np.asarray(beacons, dtype=float)
    near = np.flatnonzero(np.linalg.norm(pts - b[new], axis=1) <= d_max * (1 + RANGE_TOL))
    t = candidate_triplets(b, d_max, must_include=new)
    if len(near) and len(t):
        out[near] = np.minimum(out[near], point_variance(pts[near], b, beacon_var, bearing_var, d_max, triplets=t))
    return out


def visible_counts(points, beacons, d_max: float) -> np.ndarray:
    """Number of beacons within d_max of each point, `(M,)`."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    b = np.asarray(beacons, dtype=float).reshape(-1, 2)
    if len(b) == 0:
        return np.zeros(len(pts), dtype=int)
    return np.count_nonzero(np.linalg.norm(pts[:, None] - b[None], axis=-1) <= d_max * (1 + RANGE_TOL), axis=1)


@dataclass(frozen=True)
class Quality:
    """Placement quality of a beacon set over the sampled Omega (all variances in m^2)."""

    U: float
    """Eq. 30: max over Omega of the min over usable triplets (inf if a point is uncovered)."""
    mean_variance: float
    """Mean of the variance saturated at the cap over the sample points."""
    fraction_below: float
    """Fraction of sample points whose variance is below the threshold."""
    covered: float
    """Fraction of sample points with a finite variance (>= 3 usable, non-singular)."""
    density: float
    """rho = N / S, beacons inside Omega per m^2 (Sec. 4.3.2)."""


def placement_quality(variance, n_beacons_inside: int, area: float, threshold: float, cap: float) -> Quality:
    """U(S, Omega) of Eq. 30, mean, fraction below `threshold`, coverage and density rho."""
    v = np.asarray(variance, dtype=float)
    sat = np.minimum(v, cap)
    return Quality(
        U=float(v.max()),
        mean_variance=float(sat.mean()),
        fraction_below=float(np.mean(v < threshold)),
        covered=float(np.mean(np.isfinite(v))),
        density=n_beacons_inside / area,
    )
