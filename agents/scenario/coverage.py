"""What a scenario's ``[coverage]`` table means for the science: one builder for every layer.

The world (sensing, obstacles), the ``coverage`` robots and ``swarm inspect`` all need the same
mission space, grid, Voronoi tessellation, parameters and event density; :func:`setup` builds
them from the scenario alone (deterministic: the tessellation is seeded by the run seed), and
caches the result per scenario so a process builds it once.
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass, replace
from pathlib import Path
from collections.abc import Sequence
from typing import Any, Callable

import numpy as np

from beaconswarm.agents.coverage import params as P
from beaconswarm.agents.coverage.density import bumps_density
from beaconswarm.agents.coverage.robot import CoverageContext
from beaconswarm.agents.coverage.routes import Routes, route_fields
from beaconswarm.agents.coverage.space import Grid, MissionSpace, grid as make_grid
from beaconswarm.agents.coverage.voronoi import Tessellation, tessellate
from beaconswarm.agents import polygon
from beaconswarm.agents.scenario.schema import BumpsDensity, Coverage, GridDensity, Scenario, UniformDensity, n_ticks

#: R(x, t): points (M, 2), simulated time (s) -> (M,).
TimedDensity = Callable[[np.ndarray, float], np.ndarray]


@dataclass(frozen=True)
class CoverageSetup:
    """Everything shared by the coverage agents of one run (see the module docstring)."""

    space: MissionSpace
    grid: Grid
    tessellation: Tessellation
    params: P.CoverageParams
    routes: Routes | None
    density: TimedDensity
    dt: float
    robots: tuple[str, ...]  # the coverage robots, in scenario order: a robot's map id is its index

    def context(self, strategy: str) -> CoverageContext:
        return CoverageContext(self.space, self.grid, self.tessellation, self.params, strategy, self.routes)

    def values(self, t: float) -> np.ndarray:
        """R at every grid cell at time t (0 on blocked cells), (ny * nx,)."""
        return np.where(self.grid.free, self.density(self.grid.centres, t), 0.0)

    @property
    def reachable(self) -> np.ndarray:
        """(V,) bool: Voronoi cells a robot can reach from some start (all, in a convex mission)."""
        if self.routes is None:
            return np.ones(len(self.tessellation.areas), dtype=bool)
        return np.isfinite(self.routes.distance).any(axis=1) & (self.tessellation.areas > 0)


def space_of(s: Scenario) -> MissionSpace:
    """Omega: the mission polygon minus the ``[coverage]`` obstacles."""
    obstacles = s.coverage.obstacles if s.coverage is not None else ()
    return MissionSpace.polygon(s.mission, obstacles)


def is_convex(space: MissionSpace) -> bool:
    """Whether straight moves between free points never leave Omega: a convex boundary, no obstacles."""
    if space.obstacles:
        return False
    v = space.boundary
    edges = np.roll(v, -1, axis=0) - v
    cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    return bool(np.all(cross >= -1e-12) or np.all(cross <= 1e-12))


def sensing_params(c: Coverage) -> P.SensingParams:
    return P.SensingParams(p0=c.p0, lam=c.lam, radius=c.radius)


def coverage_params(s: Scenario) -> P.CoverageParams:
    """The library's parameters for the scenario: max_step = speed x dt, memory in ticks."""
    c = s.coverage or Coverage()
    memory = None if c.memory == 0 else max(1, int(round(c.memory / s.dt)))
    base = P.CoverageParams()
    static = c.static
    range_sensor = base.range_sensor if static is None else P.RangeSensorParams(r=static.r, r_l=static.r_l, lam=static.lam, beta=static.beta)
    return replace(
        base,
        sensing=sensing_params(c),
        motion=replace(base.motion, max_step=c.speed * s.dt),
        exploration=replace(base.exploration, cells=c.cells, memory=memory, lloyd_iterations=c.lloyd_iterations),
        range_sensor=range_sensor,
        grid_spacing=c.grid,
        r_min=static.r_min if static is not None else base.r_min,
        coverage_threshold=static.threshold if static is not None else base.coverage_threshold,
    )


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_grid_file(path: str | Path) -> np.ndarray:
    """The (ny, nx) density of a ``grid`` density file; ``ValueError`` naming what is wrong."""
    try:
        values = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read density file {str(path)!r}: {exc}") from None
    if values.ndim != 2 or min(values.shape) < 1:
        raise ValueError(f"density file {str(path)!r} must hold a 2-D array (ny, nx), got shape {values.shape}")
    values = values.astype(float)
    if not np.all(np.isfinite(values)) or values.min() < 0:
        raise ValueError(f"density file {str(path)!r} must hold finite values >= 0")
    if not values.sum() > 0:
        raise ValueError(f"density file {str(path)!r} is zero everywhere")
    return values


def density_of(s: Scenario, space: MissionSpace, g: Grid) -> TimedDensity:
    """R(x, t) of the scenario (``[coverage].density``)."""
    spec = (s.coverage or Coverage()).density
    if isinstance(spec, UniformDensity):
        level = 1.0 / g.area

        def uniform(points: np.ndarray, t: float) -> np.ndarray:
            return np.full(len(np.asarray(points).reshape(-1, 2)), level)

        return uniform
    if isinstance(spec, BumpsDensity):
        bumps = spec.bumps
        centres = np.array([b.centre for b in bumps], dtype=float)
        spreads = np.array([b.spread for b in bumps], dtype=float)
        weights = np.array([b.weight for b in bumps], dtype=float)
        starts = np.array([b.start for b in bumps], dtype=float)
        ends = np.array([math.inf if b.end is None else b.end for b in bumps], dtype=float)
        velocities = np.array([b.velocity for b in bumps], dtype=float)
        return lambda points, t: bumps_density(points, t, centres, spreads, weights, starts, ends, velocities)
    assert isinstance(spec, GridDensity)
    values = load_grid_file(spec.file)
    if spec.sha256 and file_sha256(spec.file) != spec.sha256:
        raise ValueError(f"density file {spec.file!r} changed since the scenario was loaded (sha256 differs)")
    x0, y0, x1, y1 = space.bounds
    ny, nx = values.shape

    def gridded(points: np.ndarray, t: float) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        ix = np.clip(np.floor((p[:, 0] - x0) / (x1 - x0) * nx).astype(np.int64), 0, nx - 1)
        iy = np.clip(np.floor((p[:, 1] - y0) / (y1 - y0) * ny).astype(np.int64), 0, ny - 1)
        return values[iy, ix]

    return gridded


def coverage_robots(s: Scenario) -> tuple[str, ...]:
    """Ids of the robots running the ``coverage`` behaviour, in scenario order."""
    return tuple(r.id for r in s.robots if r.behaviour is not None and getattr(r.behaviour, "__struct_config__", None)
                 is not None and r.behaviour.__struct_config__.tag == "coverage")


@functools.lru_cache(maxsize=4)
def setup(s: Scenario) -> CoverageSetup:
    """The shared coverage objects of scenario ``s`` (behaviours resolved; see the module docstring)."""
    space = space_of(s)
    params = coverage_params(s)
    g = make_grid(space, params.grid_spacing)
    rng = np.random.default_rng([s.seed, 0x636F76])  # "cov": the tessellation's own stream
    tess = tessellate(g, params.exploration.cells, rng, params.exploration.lloyd_iterations)
    routes = None if is_convex(space) else route_fields(g, tess.centroids)
    return CoverageSetup(space, g, tess, params, routes, density_of(s, space, g), s.dt, coverage_robots(s))


def obstacle_problems(s: Scenario) -> list[tuple[str, str]]:
    """``(dotted key, reason)`` for obstacles that are not simple polygons inside the mission."""
    if s.coverage is None:
        return []
    return polygons_inside_problems(np.asarray(s.mission, dtype=float), s.coverage.obstacles, "coverage.obstacles", "obstacle")


def polygons_inside_problems(mission: np.ndarray, polygons: Sequence[Any], key: str, what: str) -> list[tuple[str, str]]:
    """``(dotted key, reason)`` for each of ``polygons`` (listed at ``key``) that is not a simple
    polygon with every vertex inside ``mission`` (K, 2)."""
    out: list[tuple[str, str]] = []
    for i, vertices in enumerate(polygons):
        where = f"{key}[{i}]"
        try:
            checked = polygon.validate_polygon(np.asarray(vertices, dtype=float).reshape(-1, 2), what)
        except ValueError as exc:
            out.append((where, str(exc)))
            continue
        outside = [j for j, v in enumerate(checked) if not polygon.contains(mission, v)]
        if outside:
            out.append((f"{where}[{outside[0]}]", f"{checked[outside[0]].tolist()} is outside the mission polygon"))
    return out


def library_run(s: Scenario, iterations: int | None = None):
    """The pure library's run of the scenario's coverage robots (``agents.coverage.simulate``):
    same setup, starts, strategy, merge flag, radio range and holonomic kinematics, the density
    at t = 0, no loss. What the robot processes must reproduce with perfect localization on a
    lossless radio. -> ``simulate.Run`` (positions (T + 1, N, 2), robots in :attr:`CoverageSetup.robots` order)."""
    from beaconswarm.agents.coverage.simulate import simulate

    st = setup(s)
    c = s.coverage or Coverage()
    robots = {r.id: r for r in s.robots}
    starts = [robots[r].pose[:2] for r in st.robots]
    strategies = {getattr(robots[r].behaviour, "strategy", None) or c.strategy for r in st.robots}
    if len(strategies) != 1:
        raise ValueError("library_run needs one strategy for every coverage robot")
    steps = iterations if iterations is not None else n_ticks(s)
    return simulate(starts, st.context(strategies.pop()), lambda p: st.density(p, 0.0), steps,
                    radio_range=s.radio.range, merge=c.merge, dt=s.dt)
