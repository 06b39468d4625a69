"""Equilateral-triangle beacon grid over a polygonal Omega, with border beacons (Figs. 27, 50, 51).

The lattice of side d_MAX is the minimum-density pattern in which every point sees exactly three
beacons (Example 4.3.1): density 2 / (sqrt(3) d_MAX^2). A bounded Omega needs extra beacons at
its border so that every point still sees >= 3 within d_MAX (Fig. 51).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment.quality import RANGE_TOL


def lattice_density(d_max: float) -> float:
    """Beacons per m^2 of the infinite equilateral-triangle lattice of side d_max."""
    return 2.0 / (np.sqrt(3.0) * d_max**2)


def lattice(polygon, d_max: float, origin=None, angle: float = 0.0, margin: float = 0.0) -> np.ndarray:
    """Triangle-lattice points `(N, 2)` within `margin` of Omega (inside when margin = 0).

    The lattice has a point at `origin` (default: the first vertex) and one side along `angle`.
    """
    if d_max <= 0:
        raise ValueError(f"d_max: must be > 0, got {d_max}")
    poly = poly_.validate_polygon(polygon)
    o = poly[0] if origin is None else np.asarray(origin, dtype=float)
    a1 = d_max * np.array([np.cos(angle), np.sin(angle)])
    a2 = d_max * np.array([np.cos(angle + np.pi / 3), np.sin(angle + np.pi / 3)])
    reach = np.max(np.linalg.norm(poly - o, axis=1)) + margin + 2 * d_max
    n = int(np.ceil(reach / (d_max * np.sqrt(3) / 2))) + 1
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1))
    pts = o + i.ravel()[:, None] * a1 + j.ravel()[:, None] * a2
    inside = poly_.contains(poly, pts, tolerance=1e-9)
    if margin > 0:
        inside |= poly_.distance_to_boundary(poly, pts) <= margin
    return pts[inside]


def triangle_grid(
    polygon,
    d_max: float,
    origin=None,
    angle: float = 0.0,
    check_per_side: int = 120,
) -> tuple[np.ndarray, np.ndarray]:
    """Triangle grid plus border beacons such that every sampled point of Omega sees >= 3 beacons.

    Returns `(beacons (N, 2), is_border (N,) bool)`: lattice points inside Omega first, then
    the added border beacons. Border beacons are chosen greedily (each time the candidate that
    lifts the most deficient sample points) among boundary projections of the lattice points
    just outside Omega and points along the boundary every d_max / 8; all lie in Omega.
    Every face of the arrangement of the d_max circles is checked (`arrangement_points`), plus a
    `check_per_side` raster.
    """
    poly = poly_.validate_polygon(polygon)
    if d_max <= 0:
        raise ValueError(f"d_max: must be > 0, got {d_max}")
    inner = lattice(poly, d_max, origin, angle)
    outer = lattice(poly, d_max, origin, angle, margin=d_max)
    outer = outer[~poly_.contains(poly, outer, tolerance=1e-9)]
    candidates = np.concatenate(
        [poly_.project(poly, outer) if len(outer) else np.zeros((0, 2)), poly_.boundary_points(poly, d_max / 8)]
    )
    # distinct candidates, none on a lattice point: a doubled beacon adds no usable triplet
    candidates = np.unique(np.round(candidates, 12), axis=0)
    if len(inner):
        far = np.min(np.linalg.norm(candidates[:, None] - inner[None], axis=-1), axis=1) > 1e-9 * d_max
        candidates = candidates[far]
    chosen: list[int] = []
    radius = d_max * (1 + RANGE_TOL)
    for _ in range(20):  # re-derive the faces with the chosen circles until none lacks a beacon
        beacons = np.concatenate([inner, candidates[chosen]])
        checks = np.concatenate([poly_.sample(poly, check_per_side), arrangement_points(poly, beacons, d_max)])
        seen = cKDTree(beacons).query_ball_point(checks, radius, return_length=True)
        short = seen < 3
        if not short.any():
            break
        checks, deficit = checks[short], 3 - seen[short]
        sees = np.linalg.norm(checks[:, None] - candidates[None], axis=-1) <= radius  # (P, C)
        while deficit.any():
            gain = (sees & (deficit > 0)[:, None]).sum(axis=0)
            gain[chosen] = 0
            c = int(np.argmax(gain))
            if gain[c] == 0:
                raise ValueError("polygon: border beacons cannot give every point 3 beacons within d_max")
            chosen.append(c)
            deficit = np.maximum(0, deficit - sees[:, c])
    border = candidates[chosen]
    beacons = np.concatenate([inner, border])
    return beacons, np.r_[np.zeros(len(inner), dtype=bool), np.ones(len(border), dtype=bool)]


def arrangement_points(polygon, centres, radius: float, offset: float = 1e-7) -> np.ndarray:
    """Points of Omega next to every vertex of the arrangement of the circles (radius, centres).

    The number of beacons seen is constant on each face of the arrangement of the d_max circles
    cut by Omega's boundary, and every face touches a vertex (two circles crossing, a circle
    crossing an edge, a polygon vertex) or is a whole disc; so points at `offset` around each
    vertex in 8 directions, plus the centres, sample every face. Returns `(P, 2)` inside Omega.
    """
    poly = np.asarray(polygon, dtype=float)
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    vertices = [poly, c]
    if len(c) > 1:
        pairs = cKDTree(c).query_pairs(2 * radius, output_type="ndarray")
        i, j = (pairs[:, 0], pairs[:, 1]) if len(pairs) else (np.zeros(0, int), np.zeros(0, int))
        d = np.linalg.norm(c[j] - c[i], axis=1)
        ok = (d > 0) & (d <= 2 * radius)
        i, j, d = i[ok], j[ok], d[ok]
        mid = (c[i] + c[j]) / 2
        h = np.sqrt(np.maximum(radius**2 - (d / 2) ** 2, 0.0))
        perp = np.stack([-(c[j] - c[i])[:, 1], (c[j] - c[i])[:, 0]], axis=1) / d[:, None]
        vertices += [mid + h[:, None] * perp, mid - h[:, None] * perp]
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        ab = b - a
        rel = a - c
        qa = ab @ ab
        qb = 2 * rel @ ab
        qc = np.sum(rel * rel, axis=1) - radius**2
        disc = qb**2 - 4 * qa * qc
        ok = disc >= 0
        for sign in (-1.0, 1.0):
            t = (-qb[ok] + sign * np.sqrt(disc[ok])) / (2 * qa)
            t = t[(t >= 0) & (t <= 1)]
            vertices.append(a + t[:, None] * ab)
    v = np.concatenate(vertices)
    ang = np.arange(8) * np.pi / 4
    ring = offset * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    pts = np.concatenate([c, (v[:, None, :] + ring[None]).reshape(-1, 2)])
    return pts[poly_.contains(poly, pts)]
