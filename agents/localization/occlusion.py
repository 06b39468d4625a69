"""Occlusion: bearings blocked by obstacle polygons, and variance maps that account for it.

The thesis's future work (Part IV, conclusions): "the derivation of a Variance map can be extended
in presence of obstacles and occlusions"; Sec. 4.1.4 already notes that U(s_i, s_j, s_k, omega)
of Eq. 30 is infinite when the environment occludes one of the three beacons from omega. Here a
beacon is seen from a point when the straight sight line between them is free, and the variance
of a point is the project's (`agents.deployment.quality.point_variance`) over the beacons it sees.

Line-of-sight convention (the one of `agents.coverage.space.MissionSpace.travel`'s moves:
"touching a vertex or an edge without entering the far side does not stop it"): obstacles are
OPEN sets. The segment from a point to a beacon is blocked iff it meets the interior of an
obstacle. So

- a crossing of an edge blocks; a sight line through two opposite corners of a square blocks;
- touching a vertex (passing a corner tangentially, from outside) does not block; neither does
  grazing an edge (running along it, collinear, with the obstacle on one side);
- an end strictly inside an obstacle is blocked (a point inside an obstacle sees nothing, a
  beacon inside one is seen by nobody); an end on an obstacle's boundary sees along and away from
  the obstacle but not through it;
- obstacles are separate polygons: a sight line running between two obstacles that share an
  edge or a vertex (it meets neither interior) is free. Merge touching obstacles into one
  polygon if they are one wall;
- a zero-length segment (a point on a beacon) is free unless it is strictly inside an obstacle
  (the variance functions never use it: a robot on a beacon has no bearing to it).

Every test is an orientation sign (a cross product of coordinate differences) compared with 0,
never a tolerance: exact whenever those products are (e.g. coordinates on a binary grid such as
small integers or multiples of 1/8), and otherwise correct up to rounding in configurations that
are degenerate to within it. The mission boundary itself does not occlude (pass a non-convex
mission's complement as obstacles if it should).

Polygons are `(K, 2)` vertex arrays (not repeating the first), in either orientation, simple
(`agents.polygon.validate_polygon`, which the scenario loader applies to ``coverage.obstacles``;
not re-checked here). For the world's sensor model, build the edge table once with
:func:`occluders` and call :func:`visible` per tick with the readers' positions.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, Union

import numpy as np

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.localization.checks import as_array

_BLOCK = 1 << 17
"""Segment-edge pairs per vectorized block: bounds the temporaries (~20 arrays of this size)."""


class Occluders(NamedTuple):
    """The obstacles' edges pooled, each polygon counter-clockwise: edge e runs from vertex
    ``start[e]`` to ``end[e]`` of polygon ``polygon[e]``, whose vertex before ``start[e]`` is
    ``prev[e]`` (the interior is to the left of every edge). A polygon's edges are contiguous:
    polygon k owns edges ``offsets[k]:offsets[k + 1]``."""

    start: np.ndarray  # (E, 2)
    end: np.ndarray  # (E, 2)
    prev: np.ndarray  # (E, 2)
    polygon: np.ndarray  # (E,) int
    offsets: np.ndarray  # (K + 1,) int


ObstaclesLike = Union[Occluders, Sequence[np.ndarray], Sequence[Sequence[Sequence[float]]]]


def occluders(obstacles: ObstaclesLike) -> Occluders:
    """The edge table of ``obstacles`` (a sequence of `(K_i, 2)` polygons, or an `Occluders`).

    Each polygon needs at least 3 finite vertices and a non-zero area (`agents.polygon.as_vertices`;
    ValueError naming ``obstacles[i]``); clockwise ones are reversed.
    """
    if isinstance(obstacles, Occluders):
        return obstacles
    starts, ends, prevs, ids, offsets = [], [], [], [], [0]
    for i, obstacle in enumerate(obstacles):
        p = poly_.as_vertices(obstacle, f"obstacles[{i}]")
        if poly_.signed_area(p) < 0:
            p = p[::-1]
        starts.append(p)
        ends.append(np.roll(p, -1, axis=0))
        prevs.append(np.roll(p, 1, axis=0))
        ids.append(np.full(len(p), i, dtype=np.int64))
        offsets.append(offsets[-1] + len(p))
    if not starts:
        empty = np.zeros((0, 2))
        return Occluders(empty, empty, empty, np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64))
    return Occluders(
        np.concatenate(starts), np.concatenate(ends), np.concatenate(prevs),
        np.concatenate(ids), np.asarray(offsets, dtype=np.int64),
    )


def strictly_inside(points, obstacles: ObstaclesLike) -> np.ndarray:
    """Whether each of `points (M, 2)` lies in the interior of some obstacle (not on its boundary), `(M,)` bool.

    Even-odd ray casting toward +x with the crossing decided by an orientation sign (exact when
    the orientations are), per polygon; a point on a polygon's boundary is not inside it.
    """
    occ = occluders(obstacles)
    pts = as_array(points, "points", trailing=(2,)).reshape(-1, 2)
    out = np.zeros(len(pts), dtype=bool)
    n_edges = len(occ.start)
    if n_edges == 0 or len(pts) == 0:
        return out
    c, d = occ.start, occ.end
    ex, ey = (d - c).T
    up = d[:, 1] > c[:, 1]
    lo, hi = np.minimum(c, d), np.maximum(c, d)
    rows = max(1, _BLOCK // n_edges)
    for s in range(0, len(pts), rows):
        x = pts[s:s + rows, 0, None]
        y = pts[s:s + rows, 1, None]
        o = ex * (y - c[:, 1]) - ey * (x - c[:, 0])  # orient(c, d, point), (m, E)
        straddles = (c[:, 1] > y) != (d[:, 1] > y)
        crossing = straddles & np.where(up, o > 0, o < 0)
        on_edge = (o == 0) & (x >= lo[:, 0]) & (x <= hi[:, 0]) & (y >= lo[:, 1]) & (y <= hi[:, 1])
        starts = occ.offsets[:-1]
        odd = np.add.reduceat(crossing.astype(np.int64), starts, axis=1) % 2 == 1  # (m, K)
        boundary = np.logical_or.reduceat(on_edge, starts, axis=1)
        out[s:s + rows] = np.any(odd & ~boundary, axis=1)
    return out


def _blocked_segments(a: np.ndarray, b: np.ndarray, occ: Occluders) -> np.ndarray:
    """Whether each segment a[s] -> b[s] (`(S, 2)` each) meets an obstacle's interior through its
    boundary, `(S,)` bool (ends strictly inside are :func:`strictly_inside`'s job).

    Per segment and edge c -> d (orientations o1 = orient(a, b, c), o2 = orient(a, b, d),
    o3 = orient(c, d, a), o4 = orient(c, d, b)) it blocks when

    - it crosses the edge properly (o1, o2 of strictly opposite signs, and o3, o4 too);
    - the edge's start vertex c lies on the closed segment and the segment leaves c, toward b
      (if c != b) or toward a (if c != a), strictly inside the polygon's interior angle at c
      (between d - c and prev - c, counter-clockwise; a reflex angle is the complement of the
      closed exterior wedge). Every vertex is one edge's start, so each is tested once;
    - an end of the segment lies on the edge strictly between its vertices and the segment
      leaves it to the left of the edge (into the interior).

    Anything else is no contact or a touch from outside: between two contacts the segment does
    not meet the boundary, so it stays inside or outside, and the tests above see every piece
    that goes inside from a contact.
    """
    n_seg, n_edges = len(a), len(occ.start)
    out = np.zeros(n_seg, dtype=bool)
    if n_seg == 0 or n_edges == 0:
        return out
    lo_e, hi_e = np.minimum(occ.start, occ.end), np.maximum(occ.start, occ.end)
    lo_s, hi_s = np.minimum(a, b), np.maximum(a, b)
    rows = max(1, _BLOCK // n_edges)
    for s in range(0, n_seg, rows):
        # Every blocking case needs a common point, so the closed bounding boxes overlap: test
        # only those (segment, edge) pairs, as flat arrays.
        near = (lo_s[s:s + rows, None, 0] <= hi_e[:, 0]) & (hi_s[s:s + rows, None, 0] >= lo_e[:, 0]) \
            & (lo_s[s:s + rows, None, 1] <= hi_e[:, 1]) & (hi_s[s:s + rows, None, 1] >= lo_e[:, 1])
        si, ei = np.nonzero(near)
        if len(si):
            si += s
            hit = _pairs_blocked(a[si], b[si], occ.start[ei], occ.end[ei], occ.prev[ei])
            out[si[hit]] = True
    return out


def _pairs_blocked(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, p: np.ndarray) -> np.ndarray:
    """`_blocked_segments`'s three tests for pairs: segment a -> b against edge c -> d whose
    polygon's vertex before c is p; all `(n, 2)`, returns `(n,)` bool."""
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    cx, cy, dx, dy = c[:, 0], c[:, 1], d[:, 0], d[:, 1]
    wx, wy = bx - ax, by - ay  # segment direction
    ex, ey = dx - cx, dy - cy  # edge direction (e_out at c)
    kx, ky = p[:, 0] - cx, p[:, 1] - cy  # e_back at c
    o1 = wx * (cy - ay) - wy * (cx - ax)
    o2 = wx * (dy - ay) - wy * (dx - ax)
    o3 = ex * (ay - cy) - ey * (ax - cx)
    o4 = ex * (by - cy) - ey * (bx - cx)
    hit = (np.sign(o1) * np.sign(o2) < 0) & (np.sign(o3) * np.sign(o4) < 0)
    # The direction a -> b against the edge (> 0: into its left side, the interior) and e_back.
    c_out = ex * wy - ey * wx  # cross(d - c, w)
    c_back = wx * ky - wy * kx  # cross(w, prev - c)
    convex = ex * ky - ey * kx > 0  # at c; < 0 reflex, 0 straight (either formula holds)
    forward = np.where(convex, (c_out > 0) & (c_back > 0), (c_out > 0) | (c_back > 0))
    backward = np.where(convex, (c_out < 0) & (c_back < 0), (c_out < 0) | (c_back < 0))
    # c on the closed segment: on its line and in its box
    c_on = (o1 == 0) & (cx >= np.minimum(ax, bx)) & (cx <= np.maximum(ax, bx)) \
        & (cy >= np.minimum(ay, by)) & (cy <= np.maximum(ay, by))
    c_is_a = (cx == ax) & (cy == ay)
    c_is_b = (cx == bx) & (cy == by)
    hit |= c_on & ((forward & ~c_is_b) | (backward & ~c_is_a))
    a_on = (o3 == 0) & (ax >= np.minimum(cx, dx)) & (ax <= np.maximum(cx, dx)) \
        & (ay >= np.minimum(cy, dy)) & (ay <= np.maximum(cy, dy)) & ~c_is_a & ~((dx == ax) & (dy == ay))
    b_on = (o4 == 0) & (bx >= np.minimum(cx, dx)) & (bx <= np.maximum(cx, dx)) \
        & (by >= np.minimum(cy, dy)) & (by <= np.maximum(cy, dy)) & ~c_is_b & ~((dx == bx) & (dy == by))
    hit |= (a_on & (c_out > 0)) | (b_on & (c_out < 0))
    return hit


def obstacles_crossed(a, b, obstacles: ObstaclesLike) -> np.ndarray:
    """How many obstacles each segment ``a[s] -> b[s]`` (`(S, 2)` each) passes through: the number
    of polygons whose interior it meets, by the line-of-sight convention above (a radio link
    through a wall, :class:`bus.channel.LinkModel`'s ``wall_loss``). `(S,)` int."""
    occ = occluders(obstacles)
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    count = np.zeros(len(a), dtype=np.int64)
    for k in range(len(occ.offsets) - 1):
        edges = slice(int(occ.offsets[k]), int(occ.offsets[k + 1]))
        one = Occluders(occ.start[edges], occ.end[edges], occ.prev[edges], occ.polygon[edges],
                        np.array([0, edges.stop - edges.start], dtype=np.int64))
        count += _blocked_segments(a, b, one) | strictly_inside(a, one) | strictly_inside(b, one)
    return count


def visible(points, beacons, obstacles: ObstaclesLike) -> np.ndarray:
    """Line of sight from each point to each beacon past the obstacles, `(P, B)` bool.

    Parameters
    ----------
    points : (P, 2) positions (e.g. the readers' true positions, or map grid points), m.
    beacons : (B, 2) beacon positions, m.
    obstacles : sequence of `(K_i, 2)` polygons, or their :func:`occluders` table (build it once
        when calling every tick).

    Returns
    -------
    (P, B) bool: True iff the segment point -> beacon does not meet the interior of any obstacle
    (module doc: touching a vertex or grazing an edge does not block; an end strictly inside an
    obstacle does). No range or field-of-view limit: AND it with the sensor's own mask. With no
    obstacles, all True. Cost O(P B E) (E edges in all), vectorized in blocks.
    """
    occ = occluders(obstacles)
    pts = as_array(points, "points", trailing=(2,)).reshape(-1, 2)
    bcn = as_array(beacons, "beacons", trailing=(2,)).reshape(-1, 2)
    n_p, n_b = len(pts), len(bcn)
    if len(occ.start) == 0:
        return np.ones((n_p, n_b), dtype=bool)
    blocked = strictly_inside(pts, occ)[:, None] | strictly_inside(bcn, occ)[None, :]  # (P, B)
    todo = np.flatnonzero(~blocked.ravel())
    pi, bi = np.divmod(todo, n_b)
    flat = blocked.ravel()
    flat[todo] = _blocked_segments(pts[pi], bcn[bi], occ)
    return ~flat.reshape(n_p, n_b)


class OccludedVarianceMap(NamedTuple):
    """An occluded variance map on a grid, each `(H, W)` (rows y, columns x, as `variance_map`)."""

    mean: np.ndarray
    """(var_x + var_y) / 2, m^2, with the beacons each point sees; inf where unusable (marked, or
    only singular triplets), as `point_variance` and `variance_map` mark it."""
    marked: np.ndarray
    """bool: fewer than 3 beacons both in range and in sight, so ToTal cannot localize there."""
    counts: np.ndarray
    """int: the beacons in range (within d_max, not on the point) and in sight."""


def _resolve_d_max(d_max: float | None, pts: np.ndarray, bcn: np.ndarray) -> float:
    """``d_max``, or for None a finite range beyond every point-beacon distance (no range limit)."""
    if d_max is not None:
        return float(d_max)
    if len(pts) == 0 or len(bcn) == 0:
        return 1.0
    span = float(np.max(np.linalg.norm(pts[:, None, :] - bcn[None], axis=-1)))
    return 2.0 * max(span, 1.0)


def occluded_point_variance(
    points,
    beacons,
    obstacles: ObstaclesLike,
    beacon_var,
    bearing_var: float,
    d_max: float | None = None,
    rule: str = "best",
) -> tuple[np.ndarray, np.ndarray]:
    """`point_variance` with each point using only the beacons it sees: `(variance (M,), counts (M,))`.

    Parameters as `agents.deployment.quality.point_variance` (points (M, 2), beacons (B, 2),
    beacon_var scalar, (B,) or (B, 2, 2), bearing_var, d_max, rule "best" or "closest"), plus
    ``obstacles`` (:func:`visible`). ``d_max=None``: no range limit (every beacon in range, the
    thesis's maps of Figs. 42-45).

    The points are grouped by the set of beacons they see (`visible`) and `point_variance` is
    called once per group with that subset of beacons (and their variances), so the covariance
    and the rules are the project's own: "best" is the min of Eq. 30 over the visible usable
    triplets, "closest" the three closest visible usable beacons. Without occlusion (every
    point sees every beacon) it is the single call ``point_variance(points, beacons, ...)``,
    bit for bit. ``counts`` are the beacons within d_max (and not on the point: the
    "usable" of `point_variance`) that are visible; fewer than 3 means variance inf.
    """
    from beaconswarm.agents.deployment.quality import RANGE_TOL, RULES, as_covariances, point_variance

    if rule not in RULES:
        raise ValueError(f"rule: expected one of {RULES}, got {rule!r}")
    pts = as_array(points, "points", trailing=(2,)).reshape(-1, 2)
    bcn = as_array(beacons, "beacons", trailing=(2,)).reshape(-1, 2)
    d = _resolve_d_max(d_max, pts, bcn)
    if not np.isfinite(d) or d <= 0:
        raise ValueError(f"d_max: must be finite and > 0, got {d_max}")
    seen = visible(pts, bcn, obstacles)
    dist = np.linalg.norm(pts[:, None, :] - bcn[None], axis=-1)
    usable = (dist <= d * (1 + RANGE_TOL)) & (dist > RANGE_TOL * d)  # point_variance's own rule
    counts = np.count_nonzero(usable & seen, axis=1)
    if seen.all():
        return point_variance(pts, bcn, beacon_var, bearing_var, d, rule=rule), counts
    cov = as_covariances(beacon_var, len(bcn))
    variance = np.full(len(pts), np.inf)
    packed = np.packbits(seen, axis=1)
    patterns, group = np.unique(packed, axis=0, return_inverse=True)
    group = group.reshape(-1)
    order = np.argsort(group, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(group, minlength=len(patterns)))])
    for g in range(len(patterns)):
        rows = order[bounds[g]:bounds[g + 1]]
        sel = seen[rows[0]]
        if np.count_nonzero(sel) < 3:
            continue  # no triplet: inf
        ok = rows[counts[rows] >= 3]
        if len(ok):
            variance[ok] = point_variance(pts[ok], bcn[sel], cov[sel], bearing_var, d, rule=rule)
    return variance, counts


def occluded_variance_map(
    beacons,
    xs,
    ys,
    obstacles: ObstaclesLike,
    beacon_var,
    bearing_var: float,
    d_max: float | None = None,
    rule: str = "best",
) -> OccludedVarianceMap:
    """The variance map of ``beacons`` (B, 2) on the grid ``xs`` (W,) x ``ys`` (H,) with occlusion.

    :func:`occluded_point_variance` at every grid point (raster order, rows by y then x, heading
    0), reshaped to (H, W), with the points that see fewer than 3 usable beacons marked. Points
    strictly inside an obstacle see nothing, so they are marked (mask them with
    :func:`strictly_inside` to plot only the free space). Without obstacles ``mean`` is exactly
    `point_variance` on the grid; for 3 beacons and ``d_max=None`` that is the thesis's map
    (`variance_map`'s ``mean``, to rounding), and with obstacles exactly the points that lose
    one of the three are marked (the others keep their value).
    """
    xs = as_array(xs, "xs")
    ys = as_array(ys, "ys")
    if xs.ndim != 1 or ys.ndim != 1 or xs.size == 0 or ys.size == 0:
        raise ValueError(f"xs, ys: expected non-empty 1-D arrays, got shapes {xs.shape} and {ys.shape}")
    gx = np.broadcast_to(xs[None, :], (ys.size, xs.size)).ravel()
    gy = np.broadcast_to(ys[:, None], (ys.size, xs.size)).ravel()
    variance, counts = occluded_point_variance(
        np.column_stack([gx, gy]), beacons, obstacles, beacon_var, bearing_var, d_max, rule)
    shape = (ys.size, xs.size)
    return OccludedVarianceMap(mean=variance.reshape(shape), marked=(counts < 3).reshape(shape), counts=counts.reshape(shape))
