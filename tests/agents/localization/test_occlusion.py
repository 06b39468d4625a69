"""Occlusion: line of sight past obstacle polygons (hand-built cases, an exact brute-force
reference) and occluded variance maps (agents/localization/occlusion.py)."""

from fractions import Fraction

import numpy as np
import pytest

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment.quality import point_variance
from beaconswarm.agents.localization import variance_map
from beaconswarm.agents.localization.occlusion import (
    occluded_point_variance,
    occluded_variance_map,
    occluders,
    strictly_inside,
    visible,
)
from beaconswarm.agents.localization.params import BEACON_VAR, BEARING_VAR, beacons_table1

SQUARE = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])  # counter-clockwise
#: An L (reflex vertex at (1, 1)), counter-clockwise.
ELL = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]])
#: Two overlapping squares' outline: reflex vertices at (2, 1) and (1, 2), the chord between them inside.
STAIR = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, 3.0], [1.0, 2.0], [0.0, 2.0]])
#: A plus sign: four reflex vertices, the centre square's sides are chords between them.
PLUS = np.array([[1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [3.0, 1.0], [3.0, 2.0], [2.0, 2.0], [2.0, 3.0], [1.0, 3.0],
                 [1.0, 2.0], [0.0, 2.0], [0.0, 1.0], [1.0, 1.0]])
#: A U (reflex vertices at (2, 1) and (1, 1), an edge between them).
U_SHAPE = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [2.0, 2.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]])


def _sees(point, beacon, obstacles) -> bool:
    return bool(visible(np.array([point], float), np.array([beacon], float), obstacles)[0, 0])


# --------------------------------------------------------------------------- hand-built cases

@pytest.mark.parametrize(
    "point, beacon, expected, why",
    [
        ((0.0, 1.5), (3.0, 1.5), False, "square between them"),
        ((0.0, 1.2), (3.0, 1.9), False, "crosses two edges, slanted"),
        ((0.0, 0.0), (3.0, 0.9), True, "passes below the corner (2, 1)"),
        ((0.0, 2.5), (3.0, 2.05), True, "passes above the corner (1, 2)"),
        ((0.0, 0.0), (3.0, 3.0), False, "through the opposite corners (1, 1) and (2, 2)"),
        ((0.0, 2.0), (2.0, 0.0), True, "touches the corner (1, 1) only"),
        ((0.0, 3.0), (3.0, 0.0), False, "through the corners (1, 2) and (2, 1): the anti-diagonal is inside"),
        ((0.0, 4.0), (4.0, 0.0), True, "touches the corner (2, 2) only"),
        ((0.0, 1.0), (3.0, 1.0), True, "runs along the bottom edge (collinear grazing)"),
        ((1.5, 1.0), (1.5, 0.0), True, "from a point on an edge, away from the square"),
        ((1.5, 1.0), (1.5, 3.0), False, "from a point on an edge, through the square"),
        ((1.0, 1.0), (0.0, 0.0), True, "from a vertex, outward"),
        ((1.0, 1.0), (3.0, 3.0), False, "from a vertex, along the diagonal inward"),
        ((1.0, 1.0), (3.0, 1.0), True, "from a vertex, along an edge"),
        ((1.0, 1.0), (2.0, 2.0), False, "vertex to vertex: the diagonal is inside"),
        ((1.0, 1.0), (2.0, 1.0), True, "vertex to vertex: an edge"),
        ((1.5, 1.5), (5.0, 5.0), False, "point inside"),
        ((5.0, 5.0), (1.5, 1.5), False, "beacon inside"),
        ((0.5, 0.5), (0.5, 0.5), True, "zero-length, outside"),
        ((1.5, 1.5), (1.5, 1.5), False, "zero-length, inside"),
    ],
)
def test_square_obstacle(point, beacon, expected, why):
    assert _sees(point, beacon, [SQUARE]) is expected, why
    assert _sees(beacon, point, [SQUARE]) is expected, why + " (reversed)"
    assert _sees(point, beacon, [SQUARE[::-1]]) is expected, why + " (clockwise obstacle)"


@pytest.mark.parametrize(
    "point, beacon, expected, why",
    [
        ((3.0, 3.0), (1.0, 1.0), True, "into the notch, to the reflex vertex"),
        ((3.0, 3.0), (0.5, 0.5), False, "through the reflex vertex into the L"),
        ((3.0, 1.0), (1.0, 3.0), True, "across the notch, clear of the L"),
        ((3.0, 1.0), (1.0, 1.0), True, "along the notch's lower edge"),
        ((1.5, 3.0), (1.5, 1.0), True, "down into the notch onto its floor"),
        ((1.5, 3.0), (1.5, 0.5), False, "through the notch's floor"),
        ((1.0, 3.0), (1.0, -1.0), False, "along the notch's left wall, then through the bottom arm"),
        ((1.0, 3.0), (1.0, 1.5), True, "along the notch's left wall only"),
    ],
)
def test_l_shaped_obstacle_reflex_vertex(point, beacon, expected, why):
    assert _sees(point, beacon, [ELL]) is expected, why
    assert _sees(beacon, point, [ELL]) is expected, why + " (reversed)"
    assert _sees(point, beacon, [ELL[::-1]]) is expected, why + " (clockwise obstacle)"


def test_a_sight_line_entering_and_leaving_through_reflex_corners_only_is_blocked():
    """Only reflex vertices (and edges it runs along) touch these lines: the interior angle test
    there (beyond 180 degrees) is what sees the chord between them."""
    for obstacle in (STAIR, STAIR[::-1]):
        assert not _sees((2.5, 0.5), (0.5, 2.5), [obstacle])  # x + y = 3: corners (2, 1), (1, 2)
        assert not _sees((2.0, 1.0), (1.0, 2.0), [obstacle])  # vertex to vertex
        assert _sees((2.5, 0.5), (2.0, 1.0), [obstacle])  # up to the reflex corner, from outside
        assert _sees((2.0, 1.0), (2.5, 0.9), [obstacle])  # from it, outward (x > 2, y < 1 is outside)
        assert not _sees((2.0, 1.0), (2.5, 1.2), [obstacle])  # from it, into the upper square
    for obstacle in (PLUS, PLUS[::-1]):
        # y = 1: along the left arm's bottom edge, across the centre (between the reflex corners
        # (1, 1) and (2, 1), at the edge of their 270 degree interior angles), along the right arm's
        assert not _sees((-1.0, 1.0), (4.0, 1.0), [obstacle])
        assert not _sees((1.0, 1.0), (2.0, 1.0), [obstacle])
        assert _sees((-1.0, 1.0), (1.0, 1.0), [obstacle])
        assert _sees((-1.0, 0.0), (4.0, 0.0), [obstacle])  # along the bottom arm's bottom edge
    for obstacle in (U_SHAPE, U_SHAPE[::-1]):
        assert _sees((0.5, 1.0), (2.5, 1.0), [obstacle]) is False  # ends inside the arms
        assert _sees((1.0, 1.0), (2.0, 1.0), [obstacle])  # the floor of the U: an edge
        assert _sees((1.5, 3.0), (1.5, 1.0), [obstacle])  # down into the U
        assert not _sees((1.0, 1.0), (0.5, 1.5), [obstacle])  # from a reflex corner into an arm


def test_a_straight_angle_vertex_is_a_plain_edge_point():
    """A square with an extra vertex in the middle of its bottom edge (a 180 degree angle)."""
    square5 = np.array([[1.0, 1.0], [1.5, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    for point, beacon, expected in [
        ((1.5, 0.0), (1.5, 3.0), False),  # through the extra vertex, inward
        ((1.5, 1.0), (1.5, 0.0), True),  # from it, outward
        ((1.5, 1.0), (1.5, 1.5), False),  # from it, inward
        ((0.0, 1.0), (3.0, 1.0), True),  # along the edge through it
    ]:
        assert _sees(point, beacon, [square5]) is expected
        assert _sees(point, beacon, [SQUARE]) is expected


def test_a_point_inside_an_obstacle_sees_nothing_and_an_inside_beacon_is_unseen():
    rng = np.random.default_rng(1)
    beacons = rng.uniform(-2.0, 5.0, size=(40, 2))
    inner = np.array([[1.5, 1.5], [1.1, 1.9]])
    assert not visible(inner, beacons, [SQUARE]).any()
    assert not visible(beacons, inner, [SQUARE]).any()
    assert strictly_inside(inner, [SQUARE]).all()
    # the boundary is not inside
    assert not strictly_inside(SQUARE, [SQUARE]).any()
    assert not strictly_inside([[1.5, 1.0], [2.0, 1.5]], [SQUARE]).any()


def test_no_obstacles_everything_is_visible_and_shapes():
    pts = np.zeros((4, 2))
    b = np.ones((3, 2))
    assert visible(pts, b, []).shape == (4, 3) and visible(pts, b, []).all()
    assert visible(np.zeros((0, 2)), b, [SQUARE]).shape == (0, 3)
    assert visible(pts, np.zeros((0, 2)), [SQUARE]).shape == (4, 0)


def test_separate_obstacles_sharing_an_edge_do_not_block_a_line_along_it():
    """The documented convention: obstacles are separate open sets."""
    right = SQUARE + [1.0, 0.0]
    assert _sees((2.0, 0.0), (2.0, 3.0), [SQUARE, right])
    assert not _sees((1.5, 0.0), (2.5, 3.0), [SQUARE, right])


def test_prebuilt_occluders_give_the_same_answer():
    rng = np.random.default_rng(2)
    pts, b = rng.uniform(-1, 4, (30, 2)), rng.uniform(-1, 4, (20, 2))
    obstacles = [SQUARE, ELL + [1.5, -1.0]]
    np.testing.assert_array_equal(visible(pts, b, obstacles), visible(pts, b, occluders(obstacles)))


def test_bad_input_raises():
    with pytest.raises(ValueError, match="obstacles\\[0\\]"):
        visible(np.zeros((1, 2)), np.ones((1, 2)), [[[0, 0], [1, 1]]])
    with pytest.raises(ValueError, match="obstacles\\[1\\]"):
        visible(np.zeros((1, 2)), np.ones((1, 2)), [SQUARE, [[0, 0], [1, 1], [2, 2]]])
    with pytest.raises(ValueError, match="points"):
        visible(np.zeros((1, 3)), np.ones((1, 2)), [SQUARE])
    with pytest.raises(ValueError, match="beacons"):
        visible(np.zeros((1, 2)), [[np.nan, 0.0]], [SQUARE])
    with pytest.raises(ValueError, match="rule"):
        occluded_point_variance(np.zeros((1, 2)), np.ones((3, 2)), [], 0.0, 0.0, 1.0, rule="nearest")
    with pytest.raises(ValueError, match="d_max"):
        occluded_point_variance(np.zeros((1, 2)), np.ones((3, 2)), [], 0.0, 0.0, np.inf)
    with pytest.raises(ValueError, match="xs, ys"):
        occluded_variance_map(np.ones((3, 2)), [], [0.0], [], 0.0, 0.0)


# --------------------------------------------------------------------------- exact reference

def _cross(ux, uy, vx, vy):
    return ux * vy - uy * vx


def _ref_strictly_inside(x, y, poly) -> bool:
    """Exact: not on an edge, and an odd number of edges cross the ray toward +x."""
    k = len(poly)
    odd = False
    for i in range(k):
        (cx, cy), (dx, dy) = poly[i], poly[(i + 1) % k]
        if _cross(dx - cx, dy - cy, x - cx, y - cy) == 0 and min(cx, dx) <= x <= max(cx, dx) and min(cy, dy) <= y <= max(cy, dy):
            return False
        if (cy > y) != (dy > y) and x < cx + (y - cy) * (dx - cx) / (dy - cy):
            odd = not odd
    return odd


def _ref_blocked(a, b, poly) -> bool:
    """Exact (Fractions): cut the segment wherever it meets an edge; it meets the interior iff the
    midpoint of some piece is strictly inside (between cuts it cannot meet the boundary)."""
    (ax, ay), (bx, by) = a, b
    rx, ry = bx - ax, by - ay
    if rx == 0 and ry == 0:
        return _ref_strictly_inside(ax, ay, poly)
    cuts = {Fraction(0), Fraction(1)}
    k = len(poly)
    for i in range(k):
        (cx, cy), (dx, dy) = poly[i], poly[(i + 1) % k]
        sx, sy = dx - cx, dy - cy
        denom = _cross(rx, ry, sx, sy)
        qx, qy = cx - ax, cy - ay
        if denom != 0:
            t = _cross(qx, qy, sx, sy) / denom
            u = _cross(qx, qy, rx, ry) / denom
            if 0 <= t <= 1 and 0 <= u <= 1:
                cuts.add(t)
        elif _cross(qx, qy, rx, ry) == 0:  # on the segment's line: cut at the edge's ends
            rr = rx * rx + ry * ry
            for ex, ey in ((cx, cy), (dx, dy)):
                t = ((ex - ax) * rx + (ey - ay) * ry) / rr
                if 0 <= t <= 1:
                    cuts.add(t)
    ts = sorted(cuts)
    for t0, t1 in zip(ts[:-1], ts[1:]):
        m = (t0 + t1) / 2
        if _ref_strictly_inside(ax + m * rx, ay + m * ry, poly):
            return True
    return False


def _ref_visible(points, beacons, obstacles) -> np.ndarray:
    polys = [[(Fraction(float(x)), Fraction(float(y))) for x, y in p] for p in obstacles]
    pts = [(Fraction(float(x)), Fraction(float(y))) for x, y in points]
    bcn = [(Fraction(float(x)), Fraction(float(y))) for x, y in beacons]
    return np.array([[not any(_ref_blocked(p, q, poly) for poly in polys) for q in bcn] for p in pts], dtype=bool)


def _random_polygon(rng, lattice: bool):
    """A random simple polygon: points sorted by angle around their centroid, checked by
    `validate_polygon` (None when not simple); lattice ones on the half-integers of [0, 6]."""
    k = int(rng.integers(3, 8))
    if lattice:
        p = rng.integers(0, 13, size=(k, 2)) / 2.0
    else:
        centre = rng.uniform(1.0, 5.0, 2)
        angles = np.sort(rng.uniform(0, 2 * np.pi, k))
        p = centre + rng.uniform(0.3, 2.0, (k, 1)) * np.column_stack([np.cos(angles), np.sin(angles)])
    centroid = p.mean(axis=0)
    p = p[np.argsort(np.arctan2(p[:, 1] - centroid[1], p[:, 0] - centroid[0]), kind="stable")]
    try:
        p = poly_.validate_polygon(p)
    except ValueError:
        return None
    # refuse spikes (an edge doubling back on the previous one): not simple, though not caught above
    e_in, e_out = p - np.roll(p, 1, axis=0), np.roll(p, -1, axis=0) - p
    if np.any((_cross(e_in[:, 0], e_in[:, 1], e_out[:, 0], e_out[:, 1]) == 0) & (np.sum(e_in * e_out, axis=1) < 0)):
        return None
    return p if rng.random() < 0.5 else p[::-1].copy()


def _case(rng, mode: str):
    """Random obstacles (1-3 polygons, possibly overlapping) and segment ends `(pts, bcn)`.

    "lattice": half-integer coordinates, a third of the polygons the fixed shapes (reflex and
    straight vertices), some ends on vertices and edge midpoints; "vertices": the ends are all
    the vertices and edge midpoints (vertex-to-vertex chords, along edges); "reals": floats.
    """
    lattice = mode != "reals"
    obstacles = []
    while len(obstacles) < int(rng.integers(1, 4 if mode != "vertices" else 3)):
        if lattice and rng.random() < (0.4 if mode == "lattice" else 0.7):
            shape = [SQUARE, ELL, STAIR, U_SHAPE, PLUS][int(rng.integers(0, 5))]
            p = shape + rng.integers(-2, 7, 2) / 2.0
            p = p if rng.random() < 0.5 else p[::-1].copy()
        else:
            p = _random_polygon(rng, lattice)
        if p is not None:
            obstacles.append(p)
    verts = np.concatenate(obstacles)
    mids = np.concatenate([(o + np.roll(o, -1, axis=0)) / 2.0 for o in obstacles])
    if mode == "vertices":
        ends = np.concatenate([verts, mids])
        return obstacles, ends, ends
    if mode == "reals":
        return obstacles, rng.uniform(-1.0, 7.0, (8, 2)), rng.uniform(-1.0, 7.0, (8, 2))
    pts = rng.integers(-2, 15, size=(8, 2)) / 2.0
    bcn = rng.integers(-2, 15, size=(8, 2)) / 2.0
    pts[:2] = verts[rng.integers(0, len(verts), 2)]
    bcn[:2] = mids[rng.integers(0, len(mids), 2)]
    bcn[2:4] = verts[rng.integers(0, len(verts), 2)]
    return obstacles, pts, bcn


MODES = {"lattice": (16, 50), "vertices": (17, 15), "reals": (61, 25)}  # seed, obstacle sets


@pytest.mark.parametrize("mode", list(MODES))
def test_visible_matches_an_exact_brute_force_reference(mode):
    """Monte Carlo against `_ref_visible` (exact rationals, a different algorithm).

    On half-integers every orientation is exact in floating point and contacts (vertex
    touches, collinear edges, ends on edges and vertices, chords between vertices) are
    frequent, so the answers must agree exactly; with random reals (Fractions of the same
    floats) degenerate cases are practically absent and they must agree too.
    """
    seed, n_sets = MODES[mode]
    rng = np.random.default_rng(seed)
    compared = blocked = 0
    for _ in range(n_sets):
        obstacles, pts, bcn = _case(rng, mode)
        got = visible(pts, bcn, obstacles)
        want = _ref_visible(pts, bcn, obstacles)
        np.testing.assert_array_equal(got, want)
        compared += got.size
        blocked += int(np.count_nonzero(~want))
    assert 0.2 * compared < blocked < 0.9 * compared  # both answers are well represented
    print(f"\nvisible vs exact reference ({mode}): {compared} segments, {blocked} blocked, 0 disagreements")


# --------------------------------------------------------------------------- occluded variance maps

D_MAX = 0.25  # the triangle grid's d_MAX (design notes)
XS, YS = poly_.axes(np.array(poly_.UNIT_SQUARE), 40)
GRID = np.column_stack([np.broadcast_to(XS[None, :], (YS.size, XS.size)).ravel(), np.broadcast_to(YS[:, None], (YS.size, XS.size)).ravel()])
#: A block and a wall inside the unit square (beacons strictly inside them are removed).
OBSTACLES = [
    np.array([[0.35, 0.35], [0.65, 0.35], [0.65, 0.6], [0.35, 0.6]]),
    np.array([[0.1, 0.8], [0.9, 0.8], [0.9, 0.82], [0.1, 0.82]]),
]


def _lattice() -> np.ndarray:
    """A triangle lattice of side D_MAX over the unit square grown by D_MAX."""
    a = D_MAX
    rows = []
    for j in range(-2, int(1.5 / (a * np.sqrt(3) / 2)) + 2):
        y = -a + j * a * np.sqrt(3) / 2
        xs = -a + (j % 2) * a / 2 + a * np.arange(int(1.5 / a) + 2)
        rows.append(np.column_stack([xs, np.full_like(xs, y)]))
    b = np.concatenate(rows)
    b = b[np.all((b >= -a - 1e-9) & (b <= 1 + a + 1e-9), axis=1)]
    return b


LATTICE = _lattice()
#: The lattice without the beacons strictly inside an obstacle.
BEACONS = LATTICE[~strictly_inside(LATTICE, OBSTACLES)]


@pytest.mark.parametrize("rule", ["best", "closest"])
def test_without_obstacles_the_map_is_exactly_the_unoccluded_one(rule):
    for beacons in (LATTICE, BEACONS):
        m = occluded_variance_map(beacons, XS, YS, [], BEACON_VAR, BEARING_VAR, D_MAX, rule)
        plain = point_variance(GRID, beacons, BEACON_VAR, BEARING_VAR, D_MAX, rule=rule).reshape(m.mean.shape)
        np.testing.assert_array_equal(m.mean, plain)
        # obstacles that block nothing here (far away) take the grouped path: still equal
        far = [SQUARE + 10.0]
        np.testing.assert_array_equal(occluded_variance_map(beacons, XS, YS, far, BEACON_VAR, BEARING_VAR, D_MAX, rule).mean, plain)
        dist = np.linalg.norm(GRID[:, None] - beacons[None], axis=-1)
        np.testing.assert_array_equal(m.counts.ravel(), np.count_nonzero(dist <= D_MAX * (1 + 1e-9), axis=1))
        np.testing.assert_array_equal(m.marked, m.counts < 3)
        assert np.isinf(m.mean[m.marked]).all()
        if beacons is LATTICE:
            assert not m.marked.any()  # a triangle lattice of side d_MAX: every point sees a triangle
        else:
            assert 0.1 < m.marked.mean() < 0.2  # the hole left by the block's beacons, by range alone


def test_three_beacons_no_range_limit_is_the_thesis_map():
    b = beacons_table1()
    m = occluded_variance_map(b, XS, YS, [], BEACON_VAR, BEARING_VAR)
    thesis = variance_map(b, XS, YS, BEACON_VAR, BEARING_VAR).mean
    ok = np.isfinite(thesis) & (thesis < 1e3)  # away from the circumcircle
    assert ok.mean() > 0.95
    np.testing.assert_allclose(m.mean[ok], thesis[ok], rtol=1e-6)
    # one obstacle: every point that loses a beacon is marked, the others keep their value
    blocker = [np.array([[0.1, 0.1], [0.3, 0.1], [0.3, 0.3], [0.1, 0.3]])]
    mo = occluded_variance_map(b, XS, YS, blocker, BEACON_VAR, BEARING_VAR)
    sees_all = visible(GRID, b, blocker).all(axis=1).reshape(mo.mean.shape)
    np.testing.assert_array_equal(mo.marked, ~sees_all)
    assert np.isinf(mo.mean[mo.marked]).all()
    np.testing.assert_array_equal(mo.mean[sees_all], m.mean[sees_all])


@pytest.mark.parametrize("rule", ["best", "closest"])
def test_with_obstacles_marked_points_are_those_seeing_fewer_than_three(rule):
    m = occluded_variance_map(BEACONS, XS, YS, OBSTACLES, BEACON_VAR, BEARING_VAR, D_MAX, rule)
    seen = _ref_like_counts()
    np.testing.assert_array_equal(m.counts.ravel(), seen)
    np.testing.assert_array_equal(m.marked.ravel(), seen < 3)
    assert np.isinf(m.mean[m.marked]).all()
    # the unmarked points that are inf are singular geometry, not occlusion: there are none here
    assert np.isfinite(m.mean[~m.marked]).all()
    inside = strictly_inside(GRID, OBSTACLES).reshape(m.mean.shape)
    assert m.marked[inside].all()
    frac = m.marked.mean()
    frac_free = m.marked[~inside].mean()
    assert 0.05 < frac < 0.5 and 0.0 < frac_free < frac
    by_range = occluded_variance_map(BEACONS, XS, YS, [], BEACON_VAR, BEARING_VAR, D_MAX, rule).marked
    assert np.all(m.marked >= by_range)
    full = occluded_variance_map(LATTICE, XS, YS, OBSTACLES, BEACON_VAR, BEARING_VAR, D_MAX, rule)
    np.testing.assert_array_equal(full.marked, m.marked)  # beacons inside obstacles are never seen anyway
    print(f"\n[{rule}] grid {m.mean.shape}, {len(BEACONS)} beacons: marked {frac:.4f} of all points "
          f"({inside.mean():.4f} inside obstacles), {frac_free:.4f} of the free points; "
          f"without occlusion (same beacons) {by_range.mean():.4f}, full lattice without occlusion 0")


def _ref_like_counts() -> np.ndarray:
    """Beacons within d_max of each grid point and in sight, by the exact reference (on a
    subsample of beacons per point: only those in range matter)."""
    dist = np.linalg.norm(GRID[:, None] - BEACONS[None], axis=-1)
    in_range = (dist <= D_MAX * (1 + 1e-9)) & (dist > 1e-9 * D_MAX)
    vis = visible(GRID, BEACONS, OBSTACLES)
    # spot-check the vectorized visibility against the exact reference on 300 random pairs in range
    rng = np.random.default_rng(7)
    pi, bi = np.nonzero(in_range)
    pick = rng.choice(len(pi), 300, replace=False)
    for p, b in zip(pi[pick], bi[pick]):
        assert vis[p, b] == _ref_visible(GRID[p:p + 1], BEACONS[b:b + 1], OBSTACLES)[0, 0]
    return np.count_nonzero(in_range & vis, axis=1)


def test_best_rule_occlusion_never_lowers_the_variance():
    """Under "best" (min of Eq. 30 over the usable triplets) the visible triplets are a subset of
    the usable ones, so the minimum can only grow; it is unchanged exactly where the unoccluded
    best triplet is still visible."""
    occluded, _ = occluded_point_variance(GRID, BEACONS, OBSTACLES, BEACON_VAR, BEARING_VAR, D_MAX, "best")
    plain, tri = point_variance(GRID, BEACONS, BEACON_VAR, BEARING_VAR, D_MAX, rule="best", return_triplet=True)
    assert np.all(occluded >= plain)
    vis = visible(GRID, BEACONS, OBSTACLES)
    kept = (tri >= 0).all(axis=1) & np.take_along_axis(vis, np.maximum(tri, 0), axis=1).all(axis=1)
    np.testing.assert_array_equal(occluded[kept], plain[kept])
    finite = np.isfinite(occluded)
    worse = occluded > plain
    print(f"\n[best] points whose best triplet is hidden: {np.mean(~kept):.4f}, strictly worse: {np.mean(worse):.4f} "
          f"(now inf: {np.mean(np.isinf(occluded) & np.isfinite(plain)):.4f}); median ratio where finite and worse "
          f"{np.median(occluded[worse & finite] / plain[worse & finite]):.3f}")


def test_closest_rule_occlusion_can_lower_the_variance():
    """Under "closest" the claim fails: hiding one of the three closest beacons brings in the
    fourth, which may have a better geometry. What holds: the value is unchanged wherever the
    three closest usable beacons are all visible."""
    point = np.array([[0.0, 0.02]])
    # the three closest lie on a circle through (0, 0): near-singular for a robot at (0, 0.02)
    beacons = np.array([[1.0, 1.0], [1.0, -1.0], [2.0, 0.0], [0.0, 2.1]])
    wall = [np.array([[1.4, -0.1], [1.6, -0.1], [1.6, 0.1], [1.4, 0.1]])]
    assert visible(point, beacons, wall).tolist() == [[True, True, False, True]]
    for_rule = {}
    for rule in ("closest", "best"):
        occ, _ = occluded_point_variance(point, beacons, wall, BEACON_VAR, BEARING_VAR, 3.0, rule)
        plain = point_variance(point, beacons, BEACON_VAR, BEARING_VAR, 3.0, rule=rule)
        for_rule[rule] = (occ[0], plain[0])
    occ, plain = for_rule["closest"]
    assert occ < plain / 10
    assert for_rule["best"][0] >= for_rule["best"][1]
    # the layout: equal wherever the three closest usable beacons are visible
    occluded, _ = occluded_point_variance(GRID, BEACONS, OBSTACLES, BEACON_VAR, BEARING_VAR, D_MAX, "closest")
    plain_grid = point_variance(GRID, BEACONS, BEACON_VAR, BEARING_VAR, D_MAX, rule="closest")
    dist = np.linalg.norm(GRID[:, None] - BEACONS[None], axis=-1)
    closest = np.argsort(dist, axis=1, kind="stable")[:, :3]
    vis = visible(GRID, BEACONS, OBSTACLES)
    same = np.take_along_axis(vis, closest, axis=1).all(axis=1)
    np.testing.assert_array_equal(occluded[same], plain_grid[same])
    lower = np.isfinite(occluded) & (occluded < plain_grid)
    print(f"\n[closest] counterexample: occluded {occ:.3g} < unoccluded {plain:.3g} m^2; "
          f"layout: {np.count_nonzero(lower)} of {len(GRID)} points lower when occluded")


def test_world_sized_call_is_vectorized_and_fast():
    """What the world's sensor model would call per tick: readers x beacons with a few obstacles."""
    import time

    rng = np.random.default_rng(3)
    robots, beacons = rng.uniform(0, 1, (20, 2)), rng.uniform(0, 1, (100, 2))
    obstacles = [OBSTACLES[0], OBSTACLES[1]] + [c + 0.05 * np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) for c in rng.uniform(0, 0.9, (8, 2))]
    table = occluders(obstacles)
    visible(robots, beacons, table)
    t0 = time.perf_counter()
    for _ in range(20):
        mask = visible(robots, beacons, table)
    per_call = (time.perf_counter() - t0) / 20
    assert mask.shape == (20, 100)
    assert per_call < 0.5  # generous: CI shares the machine
    print(f"\nvisible(20 robots, 100 beacons, {len(table.start)} edges): {per_call * 1e3:.2f} ms per call")
