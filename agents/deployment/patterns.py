"""Regular beacon patterns (triangle, square, hexagonal) and placement quality versus density rho.

The thesis argues for the equilateral-triangle grid (Example 4.3.1, Fig. 27, Sec. 6.2.1) as the
minimum-density pattern in which every point sees three beacons within d_MAX, and notes that
localization quality and the deployment density rho = N / S (Sec. 4.3.2) pull in opposite
directions. Here the triangle grid is set beside the square grid and the honeycomb (beacons at
the vertices of regular hexagons; Fig. 39's "hexagon-based" sensor layout puts sensors at the
hexagons' centres, which is the triangle lattice), all with nearest-neighbour distance
`spacing` a:

    rho_triangle = 2 / (sqrt(3) a^2),   rho_square = 1 / a^2,   rho_hexagonal = 4 / (3 sqrt(3) a^2)

(one beacon per lattice cell of area sqrt(3) a^2 / 2 and a^2; the honeycomb has two per cell of
area 3 sqrt(3) a^2 / 2). The quality of a pattern is measured as the deployment experiment does
(`quality.point_variance`, "best" rule, within d_MAX, then `quality.placement_quality`).
At equal density the triangle grid is the first to cover (`coverage_density`) and has the best
worst case (U of Eq. 30). Once all three cover, their mean variances agree within ~10 %
(tests/agents/deployment/test_patterns.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment.grid import lattice
from beaconswarm.agents.deployment.quality import placement_quality, point_variance

PATTERNS = ("triangle", "square", "hexagonal")

_CELL = {"triangle": 2.0 / np.sqrt(3.0), "square": 1.0, "hexagonal": 4.0 / (3.0 * np.sqrt(3.0))}
"""rho a^2 of each pattern: beacons per unit area at unit spacing."""

_REACH = {"triangle": 1.0, "square": np.sqrt(5.0) / 2, "hexagonal": np.sqrt(7.0) / 2}
"""Farthest any point is from its third-nearest beacon, in units of a. Triangle: at a beacon (a
robot on it cannot use it; the others are at a). Square: at an edge's midpoint (the far corners
of the two squares). Hexagonal: at an edge's midpoint (the next vertices of the two hexagons)."""

UNIT_BOUNDS = ((0.0, 0.0), (1.0, 1.0))
"""The unit square as (lower-left, upper-right) corners, m."""

_TOL = 1e-9
"""Relative slack (of the spacing) on the bounds: points on the border belong to the region."""


def _name(name: str) -> str:
    if name not in PATTERNS:
        raise ValueError(f"name: expected one of {PATTERNS}, got {name!r}")
    return name


def _positive(value, what: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{what}: must be finite and > 0, got {value}")
    return v


def _bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    """`(lo (2,), hi (2,))` of a (lower-left, upper-right) box; ValueError naming `bounds`."""
    b = np.asarray(bounds, dtype=float)
    if b.shape != (2, 2) or not np.isfinite(b).all() or np.any(b[1] <= b[0]):
        raise ValueError(f"bounds: expected finite ((x_min, y_min), (x_max, y_max)) with max > min, got {bounds!r}")
    return b[0], b[1]


def _in_box(pts: np.ndarray, lo: np.ndarray, hi: np.ndarray, slack: float) -> np.ndarray:
    return pts[np.all((pts >= lo - slack) & (pts <= hi + slack), axis=1)]


def square_grid(spacing: float, bounds=UNIT_BOUNDS) -> np.ndarray:
    """Square-grid beacons `(N, 2)` of side `spacing` in the box `bounds`, one at its lower-left corner.

    Each interior beacon has 4 nearest neighbours at `spacing`.
    """
    a = _positive(spacing, "spacing")
    lo, hi = _bounds(bounds)
    n = np.floor((hi - lo) / a + _TOL).astype(int) + 1
    gx, gy = np.meshgrid(lo[0] + a * np.arange(n[0]), lo[1] + a * np.arange(n[1]))
    return np.stack([gx.ravel(), gy.ravel()], axis=-1)


def hexagonal_grid(spacing: float, bounds=UNIT_BOUNDS) -> np.ndarray:
    """Honeycomb beacons `(N, 2)`: the vertices of regular hexagons of side `spacing` in `bounds`.

    Rows are sqrt(3) a / 2 apart; even rows hold x = 3 a k + {0, a}, odd rows the same shifted by
    3 a / 2 (hexagons with two horizontal edges), a vertex at the lower-left corner of the box.
    Each interior beacon has 3 nearest neighbours at `spacing`, 120 degrees apart.
    """
    a = _positive(spacing, "spacing")
    lo, hi = _bounds(bounds)
    w, h = hi - lo
    rows = np.arange(int(np.floor(h / (a * np.sqrt(3.0) / 2) + _TOL)) + 1)
    ks = np.arange(int(np.floor(w / (3 * a))) + 2)
    base = np.concatenate([3 * a * ks, 3 * a * ks + a])  # an even row's x offsets
    x = base[None, :] + 1.5 * a * (rows[:, None] % 2)
    y = np.broadcast_to(rows[:, None] * (a * np.sqrt(3.0) / 2), x.shape)
    pts = lo + np.stack([x.ravel(), y.ravel()], axis=-1)
    return _in_box(pts, lo, hi, _TOL * a)


def _box(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]])


def triangle_lattice(spacing: float, bounds=UNIT_BOUNDS) -> np.ndarray:
    """Equilateral-triangle beacons `(N, 2)` of side `spacing` in `bounds`: `grid.lattice`.

    One side horizontal, a beacon at the lower-left corner; 6 nearest neighbours at `spacing`.
    Unlike `grid.triangle_grid`, no border beacons: the bare pattern.
    """
    a = _positive(spacing, "spacing")
    lo, hi = _bounds(bounds)
    return _in_box(lattice(_box(lo, hi), a, origin=lo), lo, hi, _TOL * a)


_GRIDS = {"triangle": triangle_lattice, "square": square_grid, "hexagonal": hexagonal_grid}


def pattern(name: str, spacing: float, bounds=UNIT_BOUNDS) -> np.ndarray:
    """Beacons `(N, 2)` of pattern `name` ("triangle", "square" or "hexagonal") of side `spacing` in `bounds`."""
    return _GRIDS[_name(name)](spacing, bounds)


def density(name: str, spacing: float) -> float:
    """rho (Sec. 4.3.2) of the infinite pattern `name` of side `spacing`, beacons per m^2."""
    return _CELL[_name(name)] / _positive(spacing, "spacing") ** 2


def spacing_for_density(name: str, rho: float) -> float:
    """The side a of pattern `name` whose density is `rho` (inverse of `density`), m."""
    return float(np.sqrt(_CELL[_name(name)] / _positive(rho, "rho")))


def coverage_density(name: str, d_max: float) -> float:
    """The least rho at which pattern `name` gives every point 3 beacons within `d_max`, per m^2.

    rho a^2 * (reach / a)^2 / d_max^2 (`_REACH`): 1.155, 1.25 and 1.347 / d_max^2 for the
    triangle, square and hexagonal patterns: the triangle is the minimum-density one (Example 4.3.1).
    """
    return _CELL[_name(name)] * _REACH[name] ** 2 / _positive(d_max, "d_max") ** 2


@dataclass(frozen=True)
class DensityCurves:
    """Placement quality of each pattern (rows, in `names` order) at each density (columns).

    Every array is `(len(names), len(densities))`; variances in m^2 (`quality` module doc).
    """

    names: tuple[str, ...]
    densities: np.ndarray
    """(D,) rho, beacons per m^2 (the infinite pattern's)."""
    spacing: np.ndarray
    """Side a of the pattern at that density, m."""
    mean_variance: np.ndarray
    """Mean over the region of the variance saturated at the cap (`Quality.mean_variance`)."""
    median_variance: np.ndarray
    """Median over the region of the variance (inf when over half is uncovered)."""
    U: np.ndarray
    """Eq. 30: worst point's variance (inf if a point is uncovered)."""
    fraction_below: np.ndarray
    """Fraction of the region below the threshold."""
    covered: np.ndarray
    """Fraction of the region with a finite variance."""


def quality_versus_density(
    names: Sequence[str] = PATTERNS,
    densities: Sequence[float] = (24.0, 32.0, 48.0),
    bounds=UNIT_BOUNDS,
    d_max: float = P.D_MAX,
    beacon_var: float = P.BEACON_VAR,
    bearing_var: float = P.BEARING_VAR,
    rule: str = "best",
    per_side: int = 40,
    threshold: float = P.GOOD_VARIANCE,
    cap: float = P.VARIANCE_CAP,
) -> DensityCurves:
    """Placement quality of each pattern at each density rho, free of edge effects.

    The robots' sensing range d_max stays fixed (it is the sensor's) while the spacing follows
    rho (`spacing_for_density`). Beacons are laid over `bounds` grown by d_max on every side, so
    every sample point (`per_side` x `per_side` cell centres of `bounds`, `polygon.sample`) sees
    the pattern as if it were infinite: no border beacons, no missing ones. The variance of each
    point is `quality.point_variance` (`rule` "best": the min over usable triplets, the min of
    Eq. 30) and the statistics are `quality.placement_quality`'s, as the deployment experiment
    measures them. Deterministic.

    Why quality can only improve as rho grows: in units of the spacing a the pattern is the same
    at every density, and a point at fixed lattice coordinates sees, within d_max / a, a set of
    beacons that only grows. For one triplet in those units the first-order covariance
    (`localization.covariance`: A^-1 diag(s_i) A^-T, linear in s_i = sigma_B^2 / r_i^2 + sigma_A^2)
    is sigma_B^2 C(1 / r~_i^2) + a^2 sigma_A^2 C(1): the beacon term is scale-free, the bearing
    term shrinks with a^2. So each point's variance (min over usable triplets) is non-increasing
    in rho, and so is its average over a lattice cell; the sampled mean follows up to sampling
    noise (the sample points' lattice coordinates change with a).
    """
    names = tuple(_name(n) for n in names)
    rho = np.asarray(densities, dtype=float).reshape(-1)
    if rho.size == 0:
        raise ValueError("densities: expected at least one density")
    for r in rho:
        _positive(r, "densities")
    d_max = _positive(d_max, "d_max")
    lo, hi = _bounds(bounds)
    grown = (lo - d_max, hi + d_max)
    points = poly_.sample(_box(lo, hi), per_side)
    area = float(np.prod(hi - lo))
    shape = (len(names), rho.size)
    fields = ("spacing", "mean_variance", "median_variance", "U", "fraction_below", "covered")
    out = {k: np.empty(shape) for k in fields}
    for i, name in enumerate(names):
        for j, r in enumerate(rho):
            a = spacing_for_density(name, r)
            beacons = pattern(name, a, grown)
            v = point_variance(points, beacons, beacon_var, bearing_var, d_max, rule=rule)
            inside = len(_in_box(beacons, lo, hi, _TOL * a))
            q = placement_quality(v, inside, area, threshold, cap)
            out["spacing"][i, j] = a
            out["mean_variance"][i, j] = q.mean_variance
            out["median_variance"][i, j] = float(np.median(v))
            out["U"][i, j] = q.U
            out["fraction_below"][i, j] = q.fraction_below
            out["covered"][i, j] = q.covered
    return DensityCurves(names=names, densities=rho, **out)
