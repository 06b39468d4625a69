"""Pair-designed exact equilateral deployment (Sec. 6.2.2, Figs. 52-53; Figs. 27, 29, 51).

The thesis's rule, as read here. A tern (triangle) of neighbouring beacons (A, B, C) deploys
three new beacons, one per edge (Fig. 29: "each tern of pre-existing nodes can deploy three new
beacons"); the new node D of edge AB is designed by the pair A and B together (Fig. 52: "nodes
1 and 3 cooperate to design the location for a new agent in such a manner to form an exact
equilateral triangle"), on the far side of AB from C (the triangle grows outwards, Fig. 29 and
`design.acceptable`). With the density criterion alone (phase 1 of Sec. 4.3.2, no variance
optimization: that is Sec. 6.2.3 / Algorithms 4-5), D is the apex of the equilateral triangle
on AB:

    m = (A + B) / 2,   s = |B - A|,   n = unit normal of AB pointing away from C,
    D = m + (sqrt(3) / 2) s n                                                      (2,)

so |D - A| = |D - B| = s. From an equilateral tern, D = A + B - C (C mirrored through m), so
every design lands on the triangle lattice spanned by the first tern (Fig. 53: "the resulting
deployment correspond exactly to equilateral-triangle shape", Sec. 6.2.1, Fig. 50). With
`side` given, D is instead at `side` from both designers (the pair's d_MAX design spacing,
Example 4.3.1); for a lattice pair (s = side) the two coincide.

Which terns design. The first tern is the anchors (0, 1, 2); afterwards every EQUILATERAL tern
(pairwise distances equal to a relative `TERN_TOL`, side <= d_MAX) that a new beacon closes
with two existing ones queues its three edges, breadth first. On a lattice this is every
lattice triangle, not only the ones a design created, so no lattice point of Omega is missed
behind a refused design. (Reading chosen because the thesis leaves it open and this one grows
the lattice; `growth`'s Algorithms 4-5 queue only the designed triangle's two new edges.)

A design is refused (`EquilateralDesign.status`) when

- "too_far": the pair is more than d_MAX apart, or (with `side`) cannot reach a common point,
- "degenerate": the designers coincide or the tern is collinear (no far side),
- "outside": the apex lies outside Omega (Omega-bar is a subset of Omega, Sec. 4.3.2 step 2),
- "taken": an existing beacon lies within `separation` of it ("avoiding beforehand taken
  locations"); on the lattice that is the apex being a placed lattice point.

Borders (Fig. 51: "the d_MAX constraint requires additional beacons at borders"). The lattice
inside a bounded Omega leaves a strip along the border with fewer than three beacons within
d_MAX. With ``border="refuse"`` nothing is placed there and growth stops with that strip
uncovered (the bare pattern of Fig. 50 cut to Omega). With ``border="clip"`` (default), once no
lattice design is left, each refused "outside" apex, in the order the designs were refused, is
clipped to its nearest point of Omega's boundary (the construction `grid.triangle_grid` uses for
its border beacons) and placed if it keeps `clip_separation` from every beacon and reaches a
point of Omega that sees fewer than 3 beacons within d_MAX (`reaches_deficit`: exact, on the
arrangement of the d_MAX circles, not on the sample raster). A clipped beacon keeps its apex as
its lattice SITE: terns and "taken" are judged on the sites, so it designs as if it stood on
its lattice point and the lattice continues one ring past the border (corners included).
For a convex Omega the clipping is non-expansive (|P(p) - x| <= |p - x| for x in Omega), so a
clipped beacon is at least as close to every point of Omega as its lattice site would be.
Project choice, not the thesis's (it only says border beacons are needed, Fig. 51): a dropped
candidate's site is not kept, so a hole reachable only through it would stay open; on the unit
square none did at d_MAX = 0.1, 0.137, 0.2, 0.25 (the tests check 0.25 and 0.2). The interior
stays the exact lattice; only border beacons leave it. (`grow` stops once its sample raster is
covered; with `min_beacons` it keeps calling until no border beacon reaches a deficit.)

Both designers compute their own apex (bitwise they may differ in the last ulp) and agree on it
by the acknowledged exchange of `consensus` over a link losing `cfg.loss` of the messages
(Fig. 30), as `growth`'s Algorithms 4-5 do; the agreed point is their average.

The strategy plugs into `growth.grow` like the others: `chooser(cfg, polygon, rng)` returns
`choose(net, variance, points) -> growth.Step | None`; it is `growth.STRATEGIES`' "equilateral".
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment import consensus as cons
from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment.grid import arrangement_points
from beaconswarm.agents.deployment.quality import RANGE_TOL, visible_counts

from beaconswarm.agents.deployment.steps import Config, Step

if TYPE_CHECKING:
    from beaconswarm.agents.deployment.network import Network

NAME = "equilateral"
"""The strategy's name in `growth.STRATEGIES`."""

BORDERS = ("clip", "refuse")

STATUSES = ("ok", "too_far", "degenerate", "outside", "taken")

TERN_TOL = 1e-9
"""Relative tolerance on "equal sides" of an equilateral tern (lattice sides agree to ~1e-16)."""

CLIP_SEPARATION = 1.0 / 8.0
"""Default `clip_separation`, in units of d_MAX: a clipped border beacon keeps this far from
every beacon (`grid.triangle_grid` spaces its border candidates d_MAX / 8 apart)."""


@dataclass(frozen=True)
class EquilateralDesign:
    """One pair's design. `apex (2,)` is the exact design; `position (2,)` is it when accepted
    (status "ok"), else None; `status` is one of `STATUSES` (module doc)."""

    apex: np.ndarray
    position: np.ndarray | None
    status: str


def apex(a, b, third, side: float | None = None) -> np.ndarray:
    """Apex `(2,)` of the triangle on segment AB on the far side of line AB from `third`.

    `a, b, third`: `(2,)`. With `side` None the triangle is equilateral (legs |AB|); otherwise
    the apex is at `side` from both A and B (isosceles). Raises ValueError when A = B, when
    `third` lies on line AB (no far side), or when `side` < |AB| / 2 (no common point).
    """
    pa, pb, pc = (np.asarray(v, dtype=float).reshape(2) for v in (a, b, third))
    ab = pb - pa
    s = float(np.hypot(ab[0], ab[1]))
    if s == 0.0:
        raise ValueError("a, b: the designers coincide")
    legs = s if side is None else float(side)
    if not np.isfinite(legs) or legs < 0.5 * s:
        raise ValueError(f"side: must be >= |AB| / 2 = {0.5 * s}, got {side}")
    u = ab / s
    n = np.array([-u[1], u[0]])
    away = float(np.dot(pc - pa, n))
    if abs(away) <= TERN_TOL * s:
        raise ValueError("third: lies on the line through a and b (no far side)")
    if away > 0:
        n = -n
    height = np.sqrt(3.0) / 2.0 * s if side is None else float(np.sqrt(legs * legs - 0.25 * s * s))
    return 0.5 * (pa + pb) + height * n


def design(
    a,
    b,
    third,
    taken,
    polygon,
    d_max: float,
    separation: float,
    side: float | None = None,
) -> EquilateralDesign:
    """Design of the pair (A, B) of the tern (A, B, `third`), refused by the rules of the module doc.

    `taken (K, 2)`: existing beacons; `polygon`: Omega (validated or not). Membership of Omega
    allows RANGE_TOL * d_max (a lattice point on the boundary is in Omega); "too_far" allows
    RANGE_TOL relative (lattice neighbours are exactly d_max apart, up to rounding).
    """
    if d_max <= 0:
        raise ValueError(f"d_max: must be > 0, got {d_max}")
    pa, pb = np.asarray(a, dtype=float).reshape(2), np.asarray(b, dtype=float).reshape(2)
    s = float(np.linalg.norm(pb - pa))
    limit = d_max * (1 + RANGE_TOL)
    if s > limit or (side is not None and (side > limit or side < 0.5 * s)):
        return EquilateralDesign(_safe_apex(pa, pb, third, side), None, "too_far")
    try:
        d = apex(pa, pb, third, side)
    except ValueError:  # coincident designers or a collinear tern: no far side
        return EquilateralDesign(np.full(2, np.nan), None, "degenerate")
    poly = poly_.validate_polygon(polygon)
    if not poly_.contains(poly, d[None], RANGE_TOL * d_max)[0]:
        return EquilateralDesign(d, None, "outside")
    tk = np.asarray(taken, dtype=float).reshape(-1, 2)
    if len(tk) and np.min(np.linalg.norm(tk - d, axis=1)) < separation:
        return EquilateralDesign(d, None, "taken")
    return EquilateralDesign(d, d, "ok")


def _safe_apex(pa, pb, third, side) -> np.ndarray:
    try:
        return apex(pa, pb, third, side)
    except ValueError:
        return np.full(2, np.nan)


def equilateral_terns(positions, new: int, d_max: float, tol: float = TERN_TOL) -> list[tuple[int, int, int]]:
    """The terns `(i, j, new)` (i < j) that beacon `new` closes: i, j, new pairwise equally far
    apart (relative `tol`) and at most d_max apart. `positions (N, 2)`."""
    b = np.asarray(positions, dtype=float).reshape(-1, 2)
    dist = np.linalg.norm(b - b[new], axis=1)
    near = np.flatnonzero((dist <= d_max * (1 + RANGE_TOL)) & (dist > 0))
    out = []
    for x, i in enumerate(near):
        for j in near[x + 1:]:
            s = dist[i]
            dij = float(np.linalg.norm(b[j] - b[i]))
            if abs(dist[j] - s) <= tol * s and abs(dij - s) <= tol * s:
                out.append((int(min(i, j)), int(max(i, j)), int(new)))
    return out


def reaches_deficit(polygon, beacons, point, d_max: float) -> bool:
    """Whether a beacon at `point (2,)` would reach a point of Omega that sees fewer than 3 of
    `beacons (N, 2)` within d_max (`quality.visible_counts`).

    Exact up to the arrangement's sampling: the number of beacons seen is constant on each face
    of the arrangement of the d_max circles, and every face of it meeting the new disc leaves a
    vertex in the disc (or is a whole disc, whose centre is sampled) once the new circle joins
    the arrangement (`grid.arrangement_points`). Only beacons within 3 d_max matter (local).
    """
    q = np.asarray(point, dtype=float).reshape(2)
    b = np.asarray(beacons, dtype=float).reshape(-1, 2)
    b = b[np.linalg.norm(b - q, axis=1) <= 3 * d_max]
    checks = arrangement_points(polygon, np.vstack([b, q[None]]), d_max)
    checks = checks[np.linalg.norm(checks - q, axis=1) <= d_max]
    return bool(len(checks)) and bool(np.any(visible_counts(checks, b, d_max) < 3))


def _edges(t):
    a, b, c = t
    return [(a, b, c), (b, c, a), (c, a, b)]


def chooser(
    cfg: Config,
    polygon,
    rng: np.random.Generator,
    border: str = "clip",
    side: float | None = None,
    clip_separation: float | None = None,
) -> Callable[[Network, np.ndarray, np.ndarray], Step | None]:
    """The strategy for `growth.grow`: `choose(net, variance (M,), points (M, 2)) -> Step | None`.

    Same factory signature as `growth`'s other choosers, `(cfg, polygon, rng)`; the keywords
    select `border` ("clip" or "refuse"), the design `side` (None: the pair's distance) and the
    clipped border beacons' `clip_separation` (default CLIP_SEPARATION * d_max). Each call places
    at most one beacon; None when no acceptable design is left. The returned Step has
    `candidates (2, 2)` = the designers' own designs, `designers`, `triplet` = the designing tern
    and `consensus_ticks`. The network must only grow by the returned steps (as in `grow`).
    `variance` and `points` (grow's sample raster) are not used: border beacons judge coverage
    exactly (`reaches_deficit`).
    """
    if border not in BORDERS:
        raise ValueError(f"border: expected one of {BORDERS}, got {border!r}")
    poly = poly_.validate_polygon(polygon)
    clip_sep = CLIP_SEPARATION * cfg.d_max if clip_separation is None else float(clip_separation)
    tasks: deque = deque(_edges((0, 1, 2)))
    queued = {_key(e) for e in tasks}
    outside: deque = deque()  # refused "outside" tasks with their apex, in refusal order
    # Each beacon's lattice site: its position, or for a clipped border beacon the apex it was
    # clipped from. Terns and "taken" are judged on the sites, so a border beacon designs as if
    # it stood on its lattice point and the lattice continues past the border.
    st: dict = {"sites": None, "pending": None}

    def sync(net):
        if st["sites"] is None:
            st["sites"] = np.array(net.positions[:3], dtype=float)
        sites = st["sites"]
        while len(sites) < len(net):  # the beacon of the last step was added
            k = len(sites)
            site = st["pending"] if st["pending"] is not None else net.positions[k]
            sites = np.vstack([sites, np.asarray(site, dtype=float).reshape(1, 2)])
            st["pending"] = None
            for t in equilateral_terns(sites, k, cfg.d_max):
                for e in _edges(t):
                    if _key(e) not in queued:
                        queued.add(_key(e))
                        tasks.append(e)
        st["sites"] = sites
        return sites

    def agree(ia, ib, own):
        states = [cons.start(ia, ib, own[0]), cons.start(ib, ia, own[1])]
        states, trace, _ = cons.simulate(states, cons.step, cfg.loss, rng, P.CONSENSUS_TICKS)
        if not all(s.done for s in states):
            return None, len(trace) - 1
        return np.asarray(states[0].decided, dtype=float), len(trace) - 1

    def lattice_step(net, sites):
        while tasks:
            ia, ib, ic = task = tasks.popleft()
            own = [
                design(sites[me], sites[partner], sites[ic], sites, poly, cfg.d_max, cfg.separation, side)
                for me, partner in ((ia, ib), (ib, ia))
            ]
            if any(d.status == "outside" for d in own):
                outside.append((task, own))
                continue
            if any(d.status != "ok" for d in own):
                continue
            agreed, ticks = agree(ia, ib, [d.position for d in own])
            if agreed is None:
                tasks.append(task)  # the link was too lossy this time: retry later
                continue
            if net.localize_at(agreed, cfg.bearing_var, cfg.self_range)[0] is None:
                continue
            return Step(agreed, np.stack([d.position for d in own]), (ia, ib), task, ticks)
        return None

    def clip_step(net, sites):
        while outside:
            task, own = outside.popleft()
            ia, ib, _ = task
            site = own[0].apex
            if np.min(np.linalg.norm(sites - site, axis=1)) < cfg.separation:
                continue  # this lattice site was taken meanwhile (designed from another edge)
            clipped = [poly_.project(poly, d.apex[None])[0] for d in own]
            if np.min(np.linalg.norm(net.positions - clipped[0], axis=1)) < clip_sep:
                continue
            if not reaches_deficit(poly, net.positions, clipped[0], cfg.d_max):
                continue  # coverage only grows: it never will be useful
            agreed, ticks = agree(ia, ib, clipped)
            if agreed is None:
                outside.appendleft((task, own))
                continue
            if net.localize_at(agreed, cfg.bearing_var, cfg.self_range)[0] is None:
                continue
            st["pending"] = site
            return Step(agreed, np.stack(clipped), (ia, ib), task, ticks)
        return None

    def choose(net, variance, points):
        sites = sync(net)
        step = lattice_step(net, sites)
        if step is None and border == "clip":
            step = clip_step(net, sites)
            # a placed border beacon's terns queue lattice tasks again (next call)
        return step

    return choose


def _key(edge) -> tuple[int, int, int]:
    a, b, c = edge
    return (min(a, b), max(a, b), c)
