"""Polygonal mission spaces Omega: validation, membership, sampling.

The one polygon module of the agents: the scenario's mission, the deployment experiments'
Omega and the coverage mission space (boundary and obstacles) all use it.

Polygons are `(K, 2)` arrays of vertices (not repeating the first); `validate_polygon` returns
them counter-clockwise.
"""

from __future__ import annotations

import numpy as np

UNIT_SQUARE: tuple[tuple[float, float], ...] = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
"""The unit square, m: the experiments' mission space (thesis §6.3 for coverage) and the scenario's default mission."""


def _vertices(vertices, name: str) -> np.ndarray:
    p = np.asarray(vertices, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise ValueError(f"{name}: needs at least 3 vertices as a (K, 2) array, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError(f"{name}: vertices must be finite")
    return p


#: Coordinates beyond this (in magnitude) are refused by `validate_polygon`: below it every cross
#: product of coordinate differences stays finite (|d| <= 2e150, d * d <= 4e300 < 1.8e308), which the
#: simplicity check's orientation tests need (an overflow to inf or nan would make them meaningless).
MAX_ABS_COORDINATE = 1e150


def validate_polygon(vertices, name: str = "polygon") -> np.ndarray:
    """Check that `vertices` is a simple polygon; return it as a counter-clockwise `(K, 2)` array.

    Raises ValueError naming `name` for fewer than 3 vertices, non-finite or huge (beyond
    `MAX_ABS_COORDINATE`) coordinates, zero area, repeated vertices or crossing edges. The
    crossing check is a sweep line, O(K log K) (`_crossing_pair`).
    """
    p = _vertices(vertices, name)
    if float(np.abs(p).max()) > MAX_ABS_COORDINATE:
        raise ValueError(f"{name}: coordinates must be within +-{MAX_ABS_COORDINATE:g}")
    edges = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    if np.any(edges <= 0):
        raise ValueError(f"{name}: repeated consecutive vertex")
    pair = _crossing_pair(p)
    if pair is not None:
        raise ValueError(f"{name}: not simple (edge {pair[0]} crosses edge {pair[1]})")
    signed = signed_area(p)
    if abs(signed) <= 1e-12 * max(1.0, float(np.ptp(p)) ** 2):
        raise ValueError(f"{name}: zero area")
    return p if signed > 0 else p[::-1].copy()


def as_vertices(vertices, name: str = "polygon") -> np.ndarray:
    """Check that `vertices` are at least 3 finite points enclosing a non-zero area; `(K, 2)`.

    Looser than `validate_polygon`, for the coverage mission space (boundary and obstacles,
    thesis Sec. 5.3.4): the vertices are returned in their given order, simplicity is not checked
    and only an exactly zero area is refused. Raises ValueError naming `name`.
    """
    p = _vertices(vertices, name)
    if abs(signed_area(p)) <= 0.0:
        raise ValueError(f"{name}: zero area")
    return p


def signed_area(polygon: np.ndarray) -> float:
    """Signed shoelace area of a `(K, 2)` polygon, m^2: positive when counter-clockwise."""
    p = np.asarray(polygon, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _segments_intersect(a, b, c, d) -> bool:
    """Whether the closed segments ab and cd meet: a proper crossing, or an endpoint of one lying
    on the other (an exactly zero orientation and inside the other's bounding box), which covers
    touching at a vertex and collinear overlaps. The primitive of the simplicity check."""
    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    def on_segment(p, q, r):
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if (o1 > 0) != (o2 > 0) and (o3 > 0) != (o4 > 0) and o1 * o2 < 0 and o3 * o4 < 0:
        return True
    return (
        (o1 == 0 and on_segment(a, b, c))
        or (o2 == 0 and on_segment(a, b, d))
        or (o3 == 0 and on_segment(c, d, a))
        or (o4 == 0 and on_segment(c, d, b))
    )


def _adjacent(i: int, j: int, k: int) -> bool:
    """Whether edges ``i`` and ``j`` of a ``k``-gon share a vertex (consecutive, cyclically)."""
    d = (i - j) % k
    return d == 1 or d == k - 1


def _meet(pts: list[tuple[float, float]], i: int, j: int) -> tuple[int, int] | None:
    """``(min, max)`` of edges ``i``, ``j`` if they are not adjacent and `_segments_intersect` says
    they meet, called exactly as the all-pairs check calls it (lower edge first, each edge from
    its vertex to the next), so both see the same floating-point orientations."""
    k = len(pts)
    if i == j or _adjacent(i, j, k):
        return None
    i, j = min(i, j), max(i, j)
    if _segments_intersect(pts[i], pts[(i + 1) % k], pts[j], pts[(j + 1) % k]):
        return i, j
    return None


def _crossing_pair(p: np.ndarray) -> tuple[int, int] | None:
    """Two non-adjacent edges ``(i, j)``, ``i < j``, of the `(K, 2)` polygon ``p`` that meet, or None.

    Same answer (a pair or None) as the all-pairs `_crossing_pair_quadratic`, in O(K log K)
    comparisons: the Shamos-Hoey sweep line. Vertices are visited in lexicographic (x, y) order
    (a sweep line tilted infinitesimally, so vertical edges need no special case); the edges the
    line cuts are kept ordered bottom to top, and only edges that become neighbours in that order
    are tested with `_segments_intersect`. If any two non-adjacent edges meet, the leftmost such
    point is preceded by an event at which two of the edges meeting there became neighbours, so
    it is found (and every pair reported is confirmed by the primitive itself).

    Degenerate cases: a point that is a vertex twice makes non-adjacent edges share an endpoint
    (found up front, so that afterwards every vertex has exactly its own two edges); at each
    vertex the edges ending there leave the order before the edges starting there enter it.
    Preconditions (`validate_polygon`'s): no repeated consecutive vertex, finite coordinates
    within `MAX_ABS_COORDINATE`.
    """
    k = len(p)
    if k < 4:
        return None  # every two edges of a triangle are adjacent: nothing to check
    pts: list[tuple[float, float]] = [(float(x), float(y)) for x, y in p.tolist()]

    # A point visited twice: the edges at its two visits include a non-adjacent pair sharing it.
    seen: dict[tuple[float, float], int] = {}
    for v, point in enumerate(pts):
        u = seen.setdefault(point, v)
        if u != v:
            edges = sorted({(u - 1) % k, u, (v - 1) % k, v})
            found = [pair for a in edges for b in edges if a < b and (pair := _meet(pts, a, b)) is not None]
            if found:
                return min(found)

    lo: list[tuple[float, float]] = []  # each edge's lexicographically smaller endpoint
    hi: list[tuple[float, float]] = []
    for i in range(k):
        a, b = pts[i], pts[(i + 1) % k]
        lo.append(min(a, b))
        hi.append(max(a, b))

    def orient(o: tuple[float, float], q: tuple[float, float], r: tuple[float, float]) -> float:
        return (q[0] - o[0]) * (r[1] - o[1]) - (q[1] - o[1]) * (r[0] - o[0])

    def above(s: int, t: int) -> bool:
        """Whether edge ``s`` lies above edge ``t`` where the sweep line cuts both: decided at the
        later-starting one's first endpoint (or, if that lies on the other's line, its second)."""
        if lo[s] < lo[t]:
            return not above(t, s)
        side = orient(lo[t], hi[t], lo[s])
        if side == 0:
            side = orient(lo[t], hi[t], hi[s])
        return side > 0

    status: list[int] = []  # the edges cut by the sweep line, bottom to top

    def position(s: int) -> int:
        """Index of edge ``s`` in ``status`` (binary search; a linear scan if rounding misleads it)."""
        first, last = 0, len(status)
        while first < last:
            mid = (first + last) // 2
            if status[mid] == s:
                return mid
            if above(s, status[mid]):
                first = mid + 1
            else:
                last = mid
        return status.index(s)

    def check_around(at: int) -> tuple[int, int] | None:
        """Test each edge near index ``at`` against the first edge above it that is not adjacent
        to it (skipping at most its two polygon neighbours), the pairs a change at ``at`` can make.

        Testing only direct neighbours is not enough here: two adjacent edges may overlap
        collinearly (a spike doubling back), and an edge touching both would sit behind one of
        them. Keeping every edge tested against its first non-adjacent edge above is: among the
        edges through the leftmost meeting point, the lowest one's first non-adjacent edge above
        (or, when both others are its neighbours, the pair of those) meets it there.
        """
        for i in range(max(0, at - 3), min(at + 1, len(status))):
            x = status[i]
            for j in range(i + 1, min(i + 4, len(status))):
                y = status[j]
                if not _adjacent(x, y, k):
                    if (pair := _meet(pts, x, y)) is not None:
                        return pair
                    break
        return None

    for v in sorted(range(k), key=pts.__getitem__):
        point = pts[v]
        mine = ((v - 1) % k, v)  # the two edges at vertex v
        for e in mine:
            if hi[e] == point:  # e ends here: the edges around it get new partners
                at = position(e)
                del status[at]
                if (pair := check_around(at)) is not None:
                    return pair
        for e in mine:
            if lo[e] == point:  # e starts here: it and the edges below it get new partners
                first, last = 0, len(status)
                while first < last:
                    mid = (first + last) // 2
                    if above(e, status[mid]):
                        first = mid + 1
                    else:
                        last = mid
                status.insert(first, e)
                if (pair := check_around(first)) is not None:
                    return pair
    return None


def _crossing_pair_quadratic(p: np.ndarray) -> tuple[int, int] | None:
    """The first ``(i, j)`` (lexicographically) of non-adjacent edges of ``p`` that meet, or None:
    every pair tested, O(K^2). The reference `_crossing_pair` is tested against (and was the
    check until a 6000-vertex mission took a minute)."""
    k = len(p)
    for i in range(k):
        a, b = p[i], p[(i + 1) % k]
        for j in range(i + 1, k):
            if j == i or (j + 1) % k == i or j == (i + 1) % k:
                continue  # adjacent edges share a vertex
            if _segments_intersect(a, b, p[j], p[(j + 1) % k]):
                return i, j
    return None


def area(polygon: np.ndarray) -> float:
    """Area of a (validated) polygon, m^2."""
    return abs(signed_area(polygon))


def distance_to_boundary(polygon: np.ndarray, points) -> np.ndarray:
    """Euclidean distance of `points (..., 2)` to the polygon's edges, `(...)`."""
    poly = np.asarray(polygon, dtype=float)
    pts = np.asarray(points, dtype=float)
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    rel = pts[..., None, :] - a  # (..., K, 2)
    t = np.clip(np.sum(rel * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.min(np.linalg.norm(pts[..., None, :] - closest, axis=-1), axis=-1)


def inside(polygon: np.ndarray, points) -> np.ndarray:
    """Even-odd ray casting: whether each of `points (..., 2)` is inside the polygon, `(...)` bool.

    A point on the boundary may fall either way (use `contains` to count it in); the coverage
    grid relies on exactly this test, so its free cells do not move.
    """
    poly = np.asarray(polygon, dtype=float)
    pts = np.asarray(points, dtype=float)
    x, y = pts[..., 0, None], pts[..., 1, None]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    straddles = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(straddles & (x < x_cross), axis=-1) % 2 == 1


def contains(polygon: np.ndarray, points, tolerance: float = 1e-12) -> np.ndarray:
    """Whether each of `points (..., 2)` lies inside the polygon or on its boundary, `(...)` bool.

    Even-odd ray casting; points within `tolerance` of an edge count as inside.
    """
    return inside(polygon, points) | (distance_to_boundary(polygon, points) <= tolerance)


def sample(polygon: np.ndarray, per_side: int) -> np.ndarray:
    """Cell centres of a `per_side` x `per_side` lattice over the bounding box that lie in Omega.

    Returns `(M, 2)`, rows ordered by y then x (a raster, so it reshapes to the map when the
    polygon fills its box).
    """
    if per_side < 1:
        raise ValueError(f"per_side: must be >= 1, got {per_side}")
    xs, ys = axes(polygon, per_side)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    return pts[contains(polygon, pts)]


def axes(polygon: np.ndarray, per_side: int) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centre coordinates `(W,)`, `(H,)` of the sampling lattice of `sample`."""
    poly = np.asarray(polygon, dtype=float)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    step = (hi - lo) / per_side
    xs = lo[0] + step[0] * (np.arange(per_side) + 0.5)
    ys = lo[1] + step[1] * (np.arange(per_side) + 0.5)
    return xs, ys


def boundary_points(polygon: np.ndarray, spacing: float) -> np.ndarray:
    """Points along every edge at most `spacing` apart, vertices included, `(P, 2)`."""
    poly = np.asarray(polygon, dtype=float)
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        t = np.arange(n)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)


def project(polygon: np.ndarray, points) -> np.ndarray:
    """Closest point of the polygon's boundary to each of `points (M, 2)`, `(M, 2)`."""
    poly = np.asarray(polygon, dtype=float)
    pts = np.asarray(points, dtype=float)
    a = poly
    ab = np.roll(poly, -1, axis=0) - a
    rel = pts[:, None, :] - a
    t = np.clip(np.sum(rel * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
    closest = a + t[..., None] * ab  # (M, K, 2)
    k = np.argmin(np.linalg.norm(pts[:, None, :] - closest, axis=-1), axis=1)
    return closest[np.arange(len(pts)), k]
