"""Grow a beacon network from the anchors with one placement strategy until Omega is covered.

Strategies (each adds one beacon per step; every new beacon must be able to localize itself,
see `Network.localize_at`):

- "triangle_grid": the vertices of the equilateral-triangle grid with border beacons (Fig. 51),
  aligned with the anchors, added nearest-first (the a-priori minimum-density pattern).
- "random" (Bulusu et al., Algorithm 2): a uniformly random point of Omega.
- "max" (Algorithm 3): the sample point of largest predicted variance.
- "grid" (Bulusu et al.): the centre of the square (side d_MAX / 2) of largest cumulative
  predicted variance (saturated at the cap).
- "algorithm4" / "algorithm5": self-configuring deployment. Each triangle's edge (A, B) opposite
  C is a design task; A and B each design a candidate (`design.design_candidate`, A and B as
  designer in turn) and agree on their average (`consensus`, over a channel losing `loss` of the
  messages). Tasks run breadth-first from the anchors' triangle; a new beacon D creates the
  tasks (A, D) opposite B and (D, B) opposite A. When the tasks run out before Omega is covered
  (along the border, where Omega-bar leaves Omega), the edges near the holes are retried with
  the exclusion radius shrunk by `params.REPAIR_SHRINK` (down to `params.REPAIR_FLOOR` of it),
  keeping only designs within d_MAX of an uncovered point.

The baselines only consider points where a new beacon could localize itself (rejection for
"random", next-best for "max" and "grid"); a point with variance inf counts as the cap.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment import consensus as cons
from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment.design import design_candidate
from beaconswarm.agents.deployment.grid import triangle_grid
from beaconswarm.agents.deployment.network import Network
from beaconswarm.agents.deployment.quality import add_beacon_variance, placement_quality, point_variance
from beaconswarm.agents.deployment.steps import Config, Step

STRATEGIES = ("triangle_grid", "random", "max", "grid", "algorithm4", "algorithm5", "equilateral")


@dataclass
class Growth:
    """Result of one growth run."""

    strategy: str
    network: Network
    points: np.ndarray
    variance: np.ndarray
    steps: list[Step] = field(default_factory=list)
    history: list[np.ndarray] = field(default_factory=list)  # variance after each step
    covered_at: int | None = None  # beacon count when Omega became covered
    trajectory: list[dict] = field(default_factory=list)  # metrics after each beacon count

    def metrics(self, cfg: Config, polygon: np.ndarray) -> dict:
        """Metrics of the current network (see `measure`)."""
        return measure(self.network, self.variance, cfg, polygon) | {"beacons_for_coverage": self.covered_at}

    def at(self, n: int) -> dict:
        """Metrics when the network had `n` beacons (its last state if it never grew that far)."""
        rows = [r for r in self.trajectory if r["beacons"] <= n]
        return rows[-1]


def measure(net: Network, variance: np.ndarray, cfg: Config, polygon: np.ndarray) -> dict:
    """Placement quality of a network over the sampled Omega.

    "U" is Eq. 30 (max over the sample points of the min over usable triplets), inf when a point
    is uncovered; "mean_variance" averages the variance saturated at `cfg.cap` (uncovered points
    count as the cap); "fraction_below_<t>" counts points below the threshold; "density" is rho.
    """
    inside = int(np.count_nonzero(poly_.contains(polygon, net.positions, 1e-9)))
    q = placement_quality(variance, inside, poly_.area(polygon), cfg.threshold, cfg.cap)
    return {
        "beacons": len(net),
        "U": q.U,
        "mean_variance": q.mean_variance,
        f"fraction_below_{cfg.threshold:g}": q.fraction_below,
        "covered": q.covered,
        "density": q.density,
        "max_hops": int(net.hops.max()),
    }


def grow(strategy: str, cfg: Config, seed: int, keep_history: bool = False, min_beacons: int = 0) -> Growth:
    """Run `strategy` from the anchors until Omega is covered and the network has `min_beacons`.

    Covered: every sample point has a finite variance. Stops earlier when the budget is spent or
    the strategy has no acceptable point left. `keep_history` keeps the map after every step.
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: expected one of {STRATEGIES}, got {strategy!r}")
    polygon = cfg.validated()
    rng = np.random.default_rng(seed)
    net = Network.from_anchors(cfg.anchors, cfg.beacon_var)
    points = poly_.sample(polygon, cfg.per_side)
    variance = point_variance(points, net.positions, net.covariances, cfg.bearing_var, cfg.d_max)
    g = Growth(strategy, net, points, variance)
    chooser = _CHOOSERS[strategy](cfg, polygon, rng)
    g.trajectory.append(measure(net, g.variance, cfg, polygon))
    while len(net) < cfg.budget:
        if np.isfinite(g.variance).all():
            if g.covered_at is None:
                g.covered_at = len(net)
            if len(net) >= min_beacons:
                break
        step = chooser(net, g.variance, points)
        if step is None:
            break
        cov, tri = net.localize_at(step.position, cfg.bearing_var, cfg.self_range)
        if cov is None:  # chooser promised a localizable point
            raise AssertionError(f"{strategy}: chose a point where a beacon cannot localize itself")
        k = net.add(step.position, cov, tri)
        g.variance = add_beacon_variance(points, g.variance, net.positions, net.covariances, cfg.bearing_var, cfg.d_max, k)
        g.steps.append(step)
        g.trajectory.append(measure(net, g.variance, cfg, polygon))
        if keep_history:
            g.history.append(g.variance.copy())
    if g.covered_at is None and np.isfinite(g.variance).all():
        g.covered_at = len(net)
    return g


def _localizable(net: Network, point, cfg: Config) -> bool:
    return net.localize_at(point, cfg.bearing_var, cfg.self_range)[0] is not None


def _triangle_grid(cfg: Config, polygon, rng):
    a = np.asarray(cfg.anchors, dtype=float)
    angle = float(np.arctan2(*(a[1] - a[0])[::-1]))
    beacons, _ = triangle_grid(polygon, cfg.d_max, origin=a[0], angle=angle)
    taken = np.linalg.norm(beacons[:, None] - a[None], axis=-1).min(axis=1) < 1e-9
    todo = list(beacons[~taken])

    def choose(net: Network, variance, points):
        # nearest to the network first, among the grid points that can localize now
        order = np.argsort([np.min(np.linalg.norm(net.positions - p, axis=1)) for p in todo], kind="stable")
        for i in order:
            if _localizable(net, todo[i], cfg):
                p = todo.pop(int(i))
                return Step(p, p[None])
        return None

    return choose


def _random(cfg: Config, polygon, rng):
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)

    def choose(net, variance, points):
        for _ in range(10_000):
            p = lo + rng.random(2) * (hi - lo)
            if poly_.contains(polygon, p[None])[0] and _localizable(net, p, cfg):
                return Step(p, p[None])
        return None

    return choose


def _ranked(cfg: Config, order_fn):
    gap = 1.0 / cfg.per_side  # one sample spacing: never stack a beacon on a taken point

    def choose(net, variance, points):
        for p in order_fn(np.minimum(variance, cfg.cap), points):
            if np.min(np.linalg.norm(net.positions - p, axis=1)) < gap:
                continue
            if _localizable(net, p, cfg):
                return Step(np.array(p), np.array(p)[None])
        return None

    return choose


def _max(cfg: Config, polygon, rng):
    def order(sat, points):
        tie = rng.random(len(sat))  # equal maxima (e.g. uncovered points) in a seeded random order
        return points[np.lexsort((tie, -sat))]

    return _ranked(cfg, order)


def _grid(cfg: Config, polygon, rng):
    side = cfg.d_max / 2
    lo = polygon.min(axis=0)

    def order(sat, points):
        cell = np.floor((points - lo) / side).astype(int)
        keys, inv = np.unique(cell, axis=0, return_inverse=True)
        cumulative = np.bincount(inv.ravel(), weights=sat)
        tie = rng.random(len(keys))
        centres = lo + (keys + 0.5) * side
        for c in np.lexsort((tie, -cumulative)):
            if poly_.contains(polygon, centres[c][None])[0]:
                yield centres[c]

    return _ranked(cfg, order)


def _self_configuring(algorithm: int):
    def make(cfg: Config, polygon, rng):
        triangles = [(0, 1, 2)]
        tasks: deque = deque(_edges((0, 1, 2)))
        state = {"separation": cfg.separation, "repair": False}

        def choose(net: Network, variance, points):
            while True:
                step = _next_design(net, variance, points, tasks, triangles, state, cfg, polygon, rng, algorithm)
                if step is not None or np.isfinite(variance).all():
                    return step
                # Stalled before coverage (typically along the border, Fig. 51): retry every
                # triangle's edges with a smaller exclusion radius, accepting only designs that
                # reach an uncovered point.
                if state["separation"] <= P.REPAIR_FLOOR * cfg.separation:
                    return None
                state["separation"] *= P.REPAIR_SHRINK
                state["repair"] = True
                # only edges whose designers are near a hole can place a beacon that reaches it
                holes = points[~np.isfinite(variance)]
                near = np.min(np.linalg.norm(net.positions[:, None] - holes[None], axis=-1), axis=1) <= 2 * cfg.d_max
                tasks.extend(e for t in triangles for e in _edges(t) if near[e[0]] and near[e[1]])

        return choose

    return make


def _edges(t):
    a, b, c = t
    return [(a, b, c), (b, c, a), (c, a, b)]


def _next_design(net, variance, points, tasks, triangles, state, cfg, polygon, rng, algorithm):
    uncovered = points[~np.isfinite(variance)]
    while tasks:
        ia, ib, ic = tasks.popleft()
        own = []
        for me, partner in ((ia, ib), (ib, ia)):
            d = design_candidate(
                net.positions[[me, partner, ic]], net.covariances[[me, partner, ic]], net.positions, polygon,
                cfg.d_max, cfg.bearing_var, state["separation"], algorithm,
            )
            own.append(d.position)
        if any(p is None for p in own):
            continue
        states = [cons.start(ia, ib, own[0]), cons.start(ib, ia, own[1])]
        states, trace, _ = cons.simulate(states, cons.step, cfg.loss, rng, P.CONSENSUS_TICKS)
        if not all(s.done for s in states):
            tasks.append((ia, ib, ic))  # retry later: the link was too lossy this time
            continue
        agreed = np.asarray(states[0].decided)
        if state["repair"] and not np.any(np.linalg.norm(uncovered - agreed, axis=1) <= cfg.d_max):
            continue
        if not _localizable(net, agreed, cfg):
            continue
        new = len(net)
        triangles.append((ia, new, ib))
        tasks.extend([(ia, new, ib), (new, ib, ia)])
        return Step(agreed, np.asarray(own), (ia, ib), (ia, ib, ic), len(trace) - 1)
    return None


def _equilateral(cfg: Config, polygon, rng):
    from beaconswarm.agents.deployment.equilateral import chooser  # it builds on this module's types

    return chooser(cfg, polygon, rng)


_CHOOSERS = {
    "triangle_grid": _triangle_grid,
    "random": _random,
    "max": _max,
    "grid": _grid,
    "algorithm4": _self_configuring(4),
    "algorithm5": _self_configuring(5),
    "equilateral": _equilateral,
}
