"""``swarm experiment thesis``: run every experiment and write one reproduction report.

For each figure of the thesis's chapter 6 (Figs. 40-61, with sub-figures where the thesis makes
distinct claims) a :class:`Claim` holds the thesis's statement and two functions: ``measure``
computes our numbers now, from the experiments' ``metrics.json`` or by calling the project's
science functions directly, and ``judge`` turns them into a :class:`Finding` — what we get, a
verdict and why. Nothing in the report is hard-coded: every number comes from code run by
:func:`run`, and every verdict from a stated test on those numbers.

Verdicts (:data:`VERDICTS`):

- "reproduced": the stated test passes (for a picture: we draw it and its qualitative statement
  passes a computed check, named in the reason);
- "corrected": the thesis's statement is wrong for a known reason (an erratum: design notes,
  README "Science"), and we give the correct number;
- "differs": our result differs; the reason says how and, as far as known, why;
- "not applicable": the figure makes no claim a computation can test (a diagram).

The thesis numbers two captions "Figure 56" (the density R, and R-hat/F of robot 1): the second
is reported as "56 (2nd)". Its two "Figure 57" captions show one experiment, reported as 57a/57b
as the text refers to them. Fig. 37 (chapter 5) is added because its metric is worth a note.
:data:`SECTION_CLAIMS` add results the thesis discusses in other sections, with no ch. 6 figure:
the quadrotor EKF (Sec. 3.5.3), the J(s) trade-off (App. A), the patterns' density (Sec. 4.3.1),
exploration on a density-adaptive tessellation and Example 5.4.1's visit model (Sec. 5.4) and the
distributed controller of mixed coverage (Sec. 5.5.2), labelled by section ("§3.5.3", "App. A",
"§4.3.1", "§5.4", "§5.5.2") and marked ``"kind": "section"`` in the rows.

Outputs: ``out/localization``, ``out/deployment``, ``out/coverage`` (each experiment's own
``metrics.json`` and figures), ``out/REPRODUCTION.md`` (the table, figures linked relative to
``out``) and ``out/reproduction.json``. ``quick`` runs the experiments at small sizes (tests).
"""

from __future__ import annotations

import argparse
import json
import re
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np

from beaconswarm.launcher.lab import experiments as _entries

VERDICTS = ("reproduced", "corrected", "differs", "not applicable")
METRICS_FILE = "reproduction.json"
REPORT_FILE = "REPRODUCTION.md"
FIGURES_GLOB = "*/*.png"
"""Where the experiments' figures are, relative to ``out`` (for the command's listing)."""

#: The experiments the report runs: every other entry of :mod:`launcher.lab.experiments`.
EXPERIMENTS = {name: f"{_entries.__name__}.{name}" for name in _entries.names() if name != __name__.rpartition(".")[2]}
#: Keyword options of each experiment's ``run``: the defaults (the thesis's sizes) and quick ones.
FULL_OPTIONS: dict[str, dict] = {"localization": {}, "deployment": {}, "coverage": {}}
QUICK_OPTIONS: dict[str, dict] = {
    "localization": {"runs": 10, "figures": False},
    "deployment": {"per_side": 30, "budget": 50, "figures": False},
    "coverage": {"iterations": 120, "lloyd_restarts": 1, "lloyd_grid": 40},
}

#: Sizes of the section claims' direct computations (``options["sections"]``): the quadrotor's
#: Monte Carlo runs, the J(s) trade-off curve's weights w2 and ascent steps, and the exploration
#: iterations on the uniform and the density-adaptive tessellations (§5.4).
FULL_OPTIONS["sections"] = {"quadrotor_runs": 300, "omega2": [0.0, 0.5, 1.0, 2.0, 4.0, 8.0], "ascent_steps": 120,
                            "explore_iterations": 1000}
QUICK_OPTIONS["sections"] = {"quadrotor_runs": 30, "omega2": [0.0, 1.0, 4.0], "ascent_steps": 40, "explore_iterations": 600}
#: App. A's trade-off set-up (tests/agents/coverage/test_tradeoff.py): four robots, base (0, 0),
#: an energy model whose distance term matters on the unit square (relays beat hops > 0.28 m),
#: and faster motion than the thesis's 0.02 m per step so the ascents settle in ~100 steps.
TRADEOFF_START = ((0.3, 0.35), (0.55, 0.5), (0.7, 0.7), (0.25, 0.7))
TRADEOFF_ENERGY = {"gamma": 0.02, "beta": 1.0, "n": 2, "eta": 0.02}
TRADEOFF_MOTION = {"max_step": 0.04, "gain": 0.1}
PATTERN_DENSITY = 24.0  # beacons per m^2 for Sec. 4.3.1's equal-density comparison (all three cover)
PATTERN_SAMPLES = 40  # sample points per side of the unit square

# Tolerances of the computed tests (stated in the reasons).
ORDER_OF_MAGNITUDE = 10.0  # "same order": within this factor
SAME = 0.1  # relative difference below which two numbers count as equal
NEAR = 0.02  # m: "on" a circle or a line (crossing it)
CIRCLE_MARGIN = 0.05  # m: line samples at least this far from the circle (it is singular)
STRONG_RANK = 0.5  # Spearman rho for "visited more often" to count as shown
ALMOST_ALL = 0.9  # "almost all" cells
TRIANGLE_PATTERN = ("triangle_grid", "equilateral")  # deployment strategies that build the triangle grid
NO_SLIP_RUNS = 100  # at least this many Monte Carlo runs for Fig. 40 (cheap: 30 steps each)


class Finding(NamedTuple):
    """A claim's outcome: what we get (text with our numbers), the verdict and why."""

    verdict: str
    ours: str
    reason: str


@dataclass(frozen=True)
class Claim:
    """One thesis figure's statement and how we test it."""

    figure: str  # "42b"; "56 (2nd)" for the thesis's second caption 56
    section: str  # the thesis's section
    thesis: str  # the statement, quoted or paraphrased
    measure: Callable[["Context"], dict]  # our numbers, computed now (JSON-able)
    judge: Callable[[dict], Finding]  # verdict from the numbers
    figures: tuple[str, ...] = ()  # our corresponding files, relative to ``out``
    illustration: bool = False  # a picture: "reproduced" also needs our figure drawn


def _g(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{digits}g}"


def _steps(steps) -> str:
    """[3, 4, 5, 9] -> "3-5, 9"."""
    steps = sorted(int(s) for s in steps)
    if not steps:
        return "none"
    runs, start, prev = [], steps[0], steps[0]
    for s in steps[1:] + [None]:
        if s is not None and s == prev + 1:
            prev = s
            continue
        runs.append(f"{start}" if start == prev else f"{start}-{prev}")
        if s is not None:
            start = prev = s
    return ", ".join(runs)


def _plain(value: Any) -> Any:
    """numpy scalars and arrays to JSON-able Python values (NaN/inf to None)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    return value


def _circumcircle(tri: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (2,) and radius of the circle through the three points ``tri`` (3, 2)."""
    (ax, ay), (bx, by), (cx, cy) = np.asarray(tri, dtype=float)
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    centre = np.array([(a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d,
                       (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d])
    return centre, float(np.hypot(ax - centre[0], ay - centre[1]))


def _spearman(a, b) -> float:
    from scipy.stats import spearmanr

    return float(spearmanr(a, b).statistic)


# ----------------------------------------------------------------------------------------------
# The shared computations: the experiments' metrics, and science functions called directly.
# ----------------------------------------------------------------------------------------------


class Context:
    """The three experiments' metrics and the direct computations several claims share.

    Everything that calls a science function is a cached property, so a claim costs only what it
    uses and nothing is computed twice.
    """

    def __init__(self, out: Path, seed: int, metrics: dict[str, dict], options: dict[str, dict]):
        self.out, self.seed, self.metrics, self.options = Path(out), seed, metrics, options

    @property
    def loc(self) -> dict:
        return self.metrics["localization"]

    @property
    def dep(self) -> dict:
        return self.metrics["deployment"]

    @property
    def cov(self) -> dict:
        return self.metrics["coverage"]

    # --- localization ---------------------------------------------------------------------

    @cached_property
    def truth(self) -> np.ndarray:
        """The typical trajectory (31, 3) from (0, 0, 0): ``dead_reckoning`` of the commands."""
        from beaconswarm.agents.localization import params
        from beaconswarm.agents.localization.motion import dead_reckoning

        v, omega = params.typical_trajectory(params.DT)
        return dead_reckoning(np.zeros(3), v, omega, params.DT)

    @cached_property
    def runs(self) -> list:
        """The localization experiment's Monte Carlo runs, replayed: same seed, same order."""
        from beaconswarm.agents.localization import params
        from beaconswarm.launcher.lab.experiments.localization import simulate_run

        rng = np.random.default_rng(self.seed)
        return [simulate_run(rng, params.beacons_table2()) for _ in range(self.loc["runs"])]

    @cached_property
    def errors(self) -> dict[str, np.ndarray]:
        """Position error per estimator, (runs, 30), of the replayed runs."""
        from beaconswarm.launcher.lab.experiments.localization import position_errors

        per_run = [position_errors(r) for r in self.runs]
        return {name: np.array([e[name] for e in per_run]) for name in per_run[0]}

    def rms(self, name: str) -> np.ndarray:
        """Monte Carlo RMS position error per step (30,) of estimator ``name``."""
        return np.sqrt(np.nanmean(self.errors[name] ** 2, axis=0))

    @cached_property
    def no_slip_runs(self) -> int:
        return max(self.loc["runs"], NO_SLIP_RUNS)

    @cached_property
    def no_slip_dead_reckoning(self) -> np.ndarray:
        """Dead reckoning's RMS error per step (30,) without wheel slip (Fig. 40)."""
        from beaconswarm.agents.localization import params
        from beaconswarm.launcher.lab.experiments.localization import position_errors, simulate_run

        rng = np.random.default_rng([self.seed, 40])
        err = [position_errors(simulate_run(rng, params.beacons_table2(), slip=False))["dead_reckoning"]
               for _ in range(self.no_slip_runs)]
        return np.sqrt(np.mean(np.array(err) ** 2, axis=0))

    @cached_property
    def trajectory_geometry(self) -> dict:
        """Distances of the typical trajectory's positions to the Table 2 circle and lines."""
        from beaconswarm.agents.deployment.design import circle_distance, line_distance
        from beaconswarm.agents.localization import params

        b = params.beacons_table2()
        pts = self.truth[1:, :2]
        centre, radius = _circumcircle(b)
        return {
            "circle": np.array([circle_distance(p, b) for p in pts]),
            "line": np.array([line_distance(p, b) for p in pts]),
            "inside": np.linalg.norm(pts - centre, axis=1) < radius,
            "centre": centre,
            "radius": radius,
        }

    @cached_property
    def trajectory_variance(self) -> np.ndarray:
        """ToTal's first-order (var_x + var_y)/2 (30,) at the true positions, sigma_A^2 = 0.001."""
        from beaconswarm.agents.localization import params
        from beaconswarm.agents.localization.covariance import total_covariance
        from beaconswarm.agents.localization.geometry import bearings_to

        b = np.broadcast_to(params.beacons_table2(), (30, 3, 2))
        cov = total_covariance(b, bearings_to(self.truth[1:], b), 0.0, params.BEARING_VAR)
        return 0.5 * (cov[:, 0, 0] + cov[:, 1, 1])

    @cached_property
    def grid_1mm(self) -> np.ndarray:
        from beaconswarm.agents.localization import params

        return np.arange(0.0, 1.0 + params.MAP_STEP / 2, params.MAP_STEP)

    def variance_map(self, beacon_var, bearing_var, beacons=None, step: float | None = None) -> np.ndarray:
        """(var_x + var_y)/2 over the unit square (the thesis's 1 mm grid unless ``step``)."""
        from beaconswarm.agents.localization import params
        from beaconswarm.agents.localization.covariance import variance_map

        xs = self.grid_1mm if step is None else np.arange(0.0, 1.0 + step / 2, step)
        b = params.beacons_table1() if beacons is None else beacons
        return variance_map(b, xs, xs, beacon_var, bearing_var).mean

    @cached_property
    def beacon_maps(self) -> list[np.ndarray]:
        """Figs. 42a-c: one Table 1 beacon at a time with sigma_B^2 = 0.01 m^2, exact bearings."""
        from beaconswarm.agents.localization import params

        return [self.variance_map(np.eye(3)[i] * params.BEACON_VAR, 0.0) for i in range(3)]

    @cached_property
    def bearing_maps(self) -> dict[float, np.ndarray]:
        """Figs. 44-45: Table 1, exact beacons, bearing variance 0.01 and 0.001 rad^2."""
        return {var: self.variance_map(0.0, var) for var in (0.01, 0.001)}

    @cached_property
    def proportional_to_opposite_side(self) -> float:
        """Largest relative spread, over the map, of V_i / |B_j - B_k|^2 across the three
        beacons i of the (not equilateral) Table 2 triangle, 5 mm grid."""
        from beaconswarm.agents.localization import params

        b = params.beacons_table2()
        scaled = []
        for i in range(3):
            side2 = float(np.sum((b[(i + 1) % 3] - b[(i + 2) % 3]) ** 2))
            scaled.append(self.variance_map(np.eye(3)[i] * params.BEACON_VAR, 0.0, b, step=0.005) / side2)
        s = np.array(scaled)
        s = s[:, np.all(np.isfinite(s), axis=0)]
        return float(np.max((s.max(axis=0) - s.min(axis=0)) / s.min(axis=0)))

    def circle_band(self, beacons, width: float) -> np.ndarray:
        """Points of the 1 mm grid within ``width`` of the beacons' circle (bool map)."""
        centre, radius = _circumcircle(beacons)
        gx, gy = np.meshgrid(self.grid_1mm, self.grid_1mm)
        return np.abs(np.hypot(gx - centre[0], gy - centre[1]) - radius) < width

    def line_variance(self, beacon_var, bearing_var) -> float:
        """Largest (var_x + var_y)/2 on the three Table 1 lines through two beacons, inside the
        unit square, at least CIRCLE_MARGIN from the circle and 0.02 m from the beacons."""
        from beaconswarm.agents.localization import params
        from beaconswarm.agents.localization.covariance import total_covariance
        from beaconswarm.agents.localization.geometry import bearings_to

        b = params.beacons_table1()
        centre, radius = _circumcircle(b)
        t = np.linspace(-3.0, 4.0, 7001)
        pts = np.concatenate([b[i] + t[:, None] * (b[j] - b[i]) for i, j in ((0, 1), (1, 2), (2, 0))])
        keep = np.all((pts >= 0) & (pts <= 1), axis=1)
        keep &= np.abs(np.linalg.norm(pts - centre, axis=1) - radius) >= CIRCLE_MARGIN
        keep &= np.min(np.linalg.norm(pts[:, None] - b[None], axis=2), axis=1) >= 0.02
        pts = pts[keep]
        pose = np.column_stack([pts, np.zeros(len(pts))])
        tri = np.broadcast_to(b, (len(pts), 3, 2))
        cov = total_covariance(tri, bearings_to(pose, tri), beacon_var, bearing_var)
        return float(np.max(0.5 * (cov[:, 0, 0] + cov[:, 1, 1])))

    # --- deployment -----------------------------------------------------------------------

    @cached_property
    def deployment_config(self):
        from beaconswarm.agents.deployment.growth import Config

        return Config(**{k: v for k, v in self.options["deployment"].items() if k in ("per_side", "budget")})

    @cached_property
    def algorithm5(self):
        """Algorithm 5's network, grown again exactly as the experiment grows it (same seed)."""
        from beaconswarm.agents.deployment.growth import STRATEGIES, grow

        return grow("algorithm5", self.deployment_config, self.seed + STRATEGIES.index("algorithm5"))

    def surveyed_mean_variance(self, positions: np.ndarray) -> float:
        """Mean (saturated) variance over the sampled Omega with every beacon surveyed with
        sigma_B^2 and the best usable triplet: the a-priori view of the selection metric."""
        from beaconswarm.agents.deployment.quality import point_variance

        cfg = self.deployment_config
        v = point_variance(self.algorithm5.points, positions, cfg.beacon_var, cfg.bearing_var, cfg.d_max, rule="best")
        return float(np.mean(np.minimum(v, cfg.cap)))

    @cached_property
    def border_beacons(self) -> tuple[int, int]:
        """(border beacons, all beacons) of the triangle grid the experiment places (Fig. 51)."""
        from beaconswarm.agents import polygon as poly_
        from beaconswarm.agents.deployment.grid import triangle_grid

        cfg = self.deployment_config
        a = np.asarray(cfg.anchors, dtype=float)
        angle = float(np.arctan2(*(a[1] - a[0])[::-1]))
        beacons, border = triangle_grid(poly_.UNIT_SQUARE, cfg.d_max, origin=a[0], angle=angle)
        return int(border.sum()), len(beacons)

    # --- coverage -------------------------------------------------------------------------

    @cached_property
    def coverage_setup(self) -> dict:
        """The coverage experiment's space, grid and CVT, rebuilt from the same seed."""
        from beaconswarm.agents.coverage import params as P
        from beaconswarm.agents.coverage.density import thesis_density
        from beaconswarm.agents.coverage.space import MissionSpace
        from beaconswarm.agents.coverage.space import grid as make_grid
        from beaconswarm.agents.coverage.voronoi import tessellate

        params = P.DEFAULT
        space = MissionSpace.unit_square()
        g = make_grid(space, params.grid_spacing)
        tess = tessellate(g, params.exploration.cells, np.random.default_rng(self.seed), params.exploration.lloyd_iterations)
        return {"params": params, "space": space, "grid": g, "tess": tess,
                "centroid_R": thesis_density(tess.centroids),
                "same_cells": [float(tess.areas.min()), float(tess.areas.max())] == self.cov["cell_areas"]}

    def exploration(self, strategy: str, iterations: int) -> dict:
        """One robot exploring with ``strategy`` from the experiment's start for ``iterations``
        (a prefix of the experiment's run: the simulation is deterministic): first visit per cell."""
        from beaconswarm.agents.coverage import params as P
        from beaconswarm.agents.coverage.density import thesis_density
        from beaconswarm.agents.coverage.robot import CoverageContext
        from beaconswarm.agents.coverage.simulate import path_length, simulate

        s = self.coverage_setup
        context = CoverageContext(s["space"], s["grid"], s["tess"], s["params"], strategy)
        run = simulate([P.EXPLORATION_START], context, thesis_density, iterations)
        first = np.full(len(s["tess"].areas), np.inf)
        for t, cell in enumerate(run.visits[:, 0]):
            if cell >= 0 and not np.isfinite(first[cell]):
                first[cell] = t
        return {"first_visit": first, "travel": path_length(run.positions)}

    @cached_property
    def explorations(self) -> dict[str, dict]:
        iterations = self.cov["parameters"]["iterations"]
        return {name: self.exploration(name, iterations) for name in ("F2", "F3")}

    @cached_property
    def gradient_runs(self) -> list:
        """The two-robot local-gradient runs of Fig. 57, again (same starts, same stopping)."""
        from beaconswarm.agents.coverage import params as P
        from beaconswarm.agents.coverage.density import thesis_density
        from beaconswarm.agents.coverage.robot import CoverageContext
        from beaconswarm.agents.coverage.simulate import simulate

        s = self.coverage_setup
        context = CoverageContext(s["space"], s["grid"], s["tess"], s["params"], "gradient")
        return [simulate(starts, context, thesis_density, P.GRADIENT_ITERATIONS, stop_when_all_stopped=True)
                for starts in P.GRADIENT_STARTS]


# ----------------------------------------------------------------------------------------------
# The claims, figure by figure: measure (numbers) and judge (verdict).
# ----------------------------------------------------------------------------------------------

# Fig. 40 -------------------------------------------------------------------------------------


def _m40(ctx: Context) -> dict:
    rms = ctx.no_slip_dead_reckoning
    return {"runs": ctx.no_slip_runs, "rms_step1": rms[0], "rms_step10": rms[9], "rms_step30": rms[-1],
            "rank_correlation_with_step": _spearman(np.arange(rms.size), rms)}


def _j40(n: dict) -> Finding:
    ours = (f"dead reckoning without slip, RMS error over {n['runs']} runs: {_g(n['rms_step1'])} m (step 1), "
            f"{_g(n['rms_step10'])} (10), {_g(n['rms_step30'])} m (30); rank correlation with the step "
            f"{n['rank_correlation_with_step']:.2f}")
    if n["rank_correlation_with_step"] >= 0.9 and n["rms_step30"] > 2 * n["rms_step1"]:
        return Finding("reproduced", ours, "test: the RMS error rises with the step (rank correlation >= 0.9) "
                       "and more than doubles over the 30 steps. (Our errors.png includes the slip of Fig. 41.)")
    return Finding("differs", ours, "the dead-reckoning error does not grow steadily with the step")


# Fig. 41 -------------------------------------------------------------------------------------


def _m41(ctx: Context) -> dict:
    dr = ctx.rms("dead_reckoning")
    return {"rms_step22": dr[21], "rms_step24": dr[23], "rms_step24_no_slip": ctx.no_slip_dead_reckoning[23]}


def _j41(n: dict) -> Finding:
    ours = (f"dead-reckoning RMS error {_g(n['rms_step22'])} m at step 22, {_g(n['rms_step24'])} m at step 24 "
            f"(without slip: {_g(n['rms_step24_no_slip'])} m)")
    if n["rms_step24"] > 2 * n["rms_step22"] and n["rms_step24"] > 2 * n["rms_step24_no_slip"]:
        return Finding("reproduced", ours, "test: the slip at t = 23, 24 more than doubles the error, "
                       "against both the step before and the run without slip")
    return Finding("differs", ours, "the slip does not make the dead-reckoning error jump")


# Fig. 42 -------------------------------------------------------------------------------------


def _m42a(ctx: Context) -> dict:
    from beaconswarm.agents.localization import params

    vm = ctx.beacon_maps[0]
    high = vm > 1.0
    band = ctx.circle_band(params.beacons_table1(), CIRCLE_MARGIN)
    return {"sigma_B2": params.BEACON_VAR, "median": float(np.median(vm)), "fraction_above_1": float(np.mean(high)),
            "above_1_near_circle": float(np.mean(band[high])),
            "max_on_lines": ctx.line_variance(np.eye(3)[0] * params.BEACON_VAR, 0.0)}


def _j42a(n: dict) -> Finding:
    ours = (f"B1 map (1 mm grid): median {_g(n['median'])} m^2; {n['fraction_above_1']:.1%} of the square "
            f"above 1 m^2, {n['above_1_near_circle']:.0%} of that within {CIRCLE_MARGIN} m of the circle; "
            f"on the lines through two beacons at most {_g(n['max_on_lines'])} m^2")
    same_order = 1 / ORDER_OF_MAGNITUDE <= n["median"] / n["sigma_B2"] <= ORDER_OF_MAGNITUDE
    if not same_order:
        return Finding("differs", ours, f"the variance is not of the order of sigma_B^2 = {n['sigma_B2']} m^2")
    if n["max_on_lines"] < 1.0:
        return Finding("corrected", ours,
                       f"same order as sigma_B^2: reproduced (median / sigma_B^2 = {n['median'] / n['sigma_B2']:.2f}). "
                       f"But the lines through two beacons are not singular: the exact ToTal covariance stays below "
                       f"{_g(n['max_on_lines'])} m^2 on them (>= {CIRCLE_MARGIN} m from the circle); only the circle "
                       "diverges. The thesis's line artefacts come from its variance derivation (design.md errata: "
                       "Eqs. 20-21 drop terms; README, Covariance).")
    return Finding("reproduced", ours, "test: median within a factor 10 of sigma_B^2 and > 1 m^2 on the lines")


def _m42b(ctx: Context) -> dict:
    maps = ctx.beacon_maps
    ok = np.all([np.isfinite(m) for m in maps], axis=0)
    return {"medians": [float(np.median(m)) for m in maps],
            "max_relative_difference": float(max(np.max(np.abs(maps[1][ok] - maps[i][ok]) / maps[i][ok]) for i in (0, 2))),
            "table2_proportionality_spread": ctx.proportional_to_opposite_side}


def _j42b(n: dict) -> Finding:
    m1, m2, m3 = n["medians"]
    ours = (f"medians B1 / B2 / B3: {_g(m1, 4)} / {_g(m2, 4)} / {_g(m3, 4)} m^2; the maps agree point by point "
            f"to {_g(n['max_relative_difference'], 2)} (relative)")
    if m2 > (1 + SAME) * max(m1, m3):
        return Finding("reproduced", ours, "test: B2's median exceeds the others' by more than 10 %")
    return Finding("corrected", ours,
                   "no beacon is special: beacon i's contribution is proportional to the squared length of the "
                   "opposite side (on the non-equilateral Table 2 triangle V_i / |B_j B_k|^2 agree across i to "
                   f"{_g(n['table2_proportionality_spread'], 2)}), so on the equilateral Table 1 triangle the three maps "
                   "are identical. The thesis's larger B2 map is an artefact of its derivation, which puts the origin "
                   "on B2 and drops terms (design.md errata); the advice to make B2 the most precise beacon does not hold.")


def _m42c(ctx: Context) -> dict:
    med = [float(np.median(m)) for m in ctx.beacon_maps]
    return {"median_B1": med[0], "median_B3": med[2]}


def _j42c(n: dict) -> Finding:
    ratio = n["median_B3"] / n["median_B1"]
    ours = f"median B3 / B1 = {ratio:.4f} ({_g(n['median_B3'], 4)} vs {_g(n['median_B1'], 4)} m^2)"
    if abs(ratio - 1) < SAME:
        return Finding("reproduced", ours, "test: medians within 10 %; (B2 is the same too, see 42b)")
    return Finding("differs", ours, "the B3 and B1 maps differ")


# Fig. 43 -------------------------------------------------------------------------------------


def _m43(ctx: Context) -> dict:
    return {}


def _j43(n: dict) -> Finding:
    return Finding("not applicable", "-",
                   "a diagram of the thesis's variance derivation (which circle centres enter Eqs. 53-54); we do not "
                   "use that derivation but the exact Jacobian of ToTal (design.md errata), so there is nothing "
                   "to compare. Its consequence, B2 being special, is tested under 42b.")


# Figs. 44-45 ---------------------------------------------------------------------------------


def _m44(ctx: Context) -> dict:
    from beaconswarm.agents.localization import params

    b44, b42 = ctx.bearing_maps[0.01], ctx.beacon_maps[0]
    gx, gy = np.meshgrid(ctx.grid_1mm, ctx.grid_1mm)
    r = np.percentile(np.hypot(gx - params.beacons_table1()[0, 0], gy - params.beacons_table1()[0, 1]), [10, 90])
    return {"median_44": float(np.median(b44)), "median_42a": float(np.median(b42)),
            "above_1_44": float(np.mean(b44 > 1)), "above_1_42a": float(np.mean(b42 > 1)),
            "distance_to_B1_p10_p90": r.tolist(), "equivalent_bearing_var": (params.BEACON_VAR / r[::-1] ** 2).tolist()}


def _j44(n: dict) -> Finding:
    ours = (f"sigma_A^2 = 0.01 rad^2: median {_g(n['median_44'])} m^2, {n['above_1_44']:.1%} above 1 m^2; "
            f"Fig. 42a (sigma_B^2 = 0.01 m^2 on B1): median {_g(n['median_42a'])} m^2, {n['above_1_42a']:.1%} above 1 m^2")
    worse = n["median_44"] > (1 + SAME) * n["median_42a"] and n["above_1_44"] > n["above_1_42a"]
    if worse:
        return Finding("reproduced", ours, "test: higher median and a larger area above 1 m^2 than Fig. 42a")
    return Finding("differs", ours,
                   f"not worse than Fig. 42: the medians agree ({n['median_44'] / n['median_42a']:.2f}x) and the area "
                   "above 1 m^2 is smaller. A beacon's position variance enters ToTal's covariance as a bearing variance "
                   "sigma_B^2 / r^2 (covariance.py): with B1 at r = {:.2f}-{:.2f} m from most of the square (10-90 %), "
                   "sigma_B^2 on B1 weighs like {:.2g}-{:.2g} rad^2 on one bearing, comparable with 0.01 rad^2 on all "
                   "three; which is worse depends on these numbers, not on the kind of error."
                   .format(*n["distance_to_B1_p10_p90"], *n["equivalent_bearing_var"]))


def _m45(ctx: Context) -> dict:
    b44, b45 = ctx.bearing_maps[0.01], ctx.bearing_maps[0.001]
    ok = np.isfinite(b44)
    return {"median_45": float(np.median(b45)), "median_44": float(np.median(b44)),
            "above_0.1_45": float(np.mean(b45 > 0.1)), "above_0.1_44": float(np.mean(b44 > 0.1)),
            "ratio_deviation": float(np.max(np.abs(b45[ok] / b44[ok] - 0.1)))}


def _j45(n: dict) -> Finding:
    ours = (f"sigma_A^2 = 0.001 rad^2: median {_g(n['median_45'])} m^2 (Fig. 44: {_g(n['median_44'])}); area above "
            f"0.1 m^2 {n['above_0.1_45']:.1%} (Fig. 44: {n['above_0.1_44']:.1%}); the map is Fig. 44's / 10 "
            f"to {_g(n['ratio_deviation'], 2)}")
    if n["median_45"] < n["median_44"] and n["above_0.1_45"] < n["above_0.1_44"]:
        return Finding("reproduced", ours, "test: lower everywhere (first order: variance proportional to "
                       "sigma_A^2) and a smaller high-variance area")
    return Finding("differs", ours, "a smaller bearing variance does not shrink the high-variance regions")


# Figs. 46-49 ---------------------------------------------------------------------------------


def _m46(ctx: Context) -> dict:
    geo = ctx.trajectory_geometry
    straight = geo["circle"][:10]
    pts = ctx.truth[1:, :2]
    from beaconswarm.agents.localization import params

    return {
        "dt": params.DT, "straight_step": params.STRAIGHT_SPEED * params.DT, "turn_step": params.TURN_SPEED * params.DT,
        "turn_radius": params.TURN_SPEED * params.DT / params.TURN_DTHETA,
        "straight_min_circle_distance": float(straight.min()), "straight_min_step": int(np.argmin(straight)) + 1,
        "line_y0_to_circle": float(abs(geo["centre"][1]) - geo["radius"]),
        "circle_steps": (np.flatnonzero(geo["circle"] < 2 * NEAR) + 1).tolist(),
        "nearest_circle_step": int(np.argmin(geo["circle"])) + 1, "nearest_circle_distance": float(geo["circle"].min()),
        "line_steps": (np.flatnonzero(geo["line"] < NEAR) + 1).tolist(),
        "turn_inside_circle": float(np.mean(geo["inside"][10:])),
        "max_x": float(pts[:, 0].max()), "outside_square": int(np.sum(np.any((pts < 0) | (pts > 1), axis=1))),
    }


def _j46(n: dict) -> Finding:
    ours = (f"straight leg: nearest the circle {_g(n['straight_min_circle_distance'])} m (step {n['straight_min_step']}); "
            f"within {2 * NEAR} m of the circle at steps {_steps(n['circle_steps'])} (nearest {_g(n['nearest_circle_distance'], 2)} m, "
            f"step {n['nearest_circle_step']}); within {NEAR} m of a line at steps {_steps(n['line_steps'])}; "
            f"{n['turn_inside_circle']:.0%} of the turn inside the circle; x up to {n['max_x']:.2f} m, "
            f"{n['outside_square']} of 30 positions outside the unit square")
    crosses = n["straight_min_circle_distance"] < NEAR
    lines = set(n["line_steps"]) & (set(range(17, 21)) | set(range(25, 28)))
    if crosses and lines:
        return Finding("reproduced", ours, "test: the straight leg meets the circle and the turn crosses lines at the thesis's steps")
    return Finding("differs", ours,
                   f"the straight leg runs along y = 0, which passes {_g(n['line_y0_to_circle'], 2)} m below the Table 2 circle: "
                   f"no step length makes it cross the circle at steps 3-6. With our reading (dt = {n['dt']:g} s: "
                   f"{n['straight_step']:.2f} m, then {n['turn_step']:.2f} m steps on a {n['turn_radius']:.2f} m turn; "
                   "design.md) the robot meets the circle in the turn and leaves the unit square; the thesis's start "
                   "pose, Table 2 or its picture must differ from its text.")


def _m47a(ctx: Context) -> dict:
    rms = ctx.rms("total")
    top = np.argsort(-rms)[:2] + 1
    return {"peak_steps": sorted(top.tolist()), "peak_rms": float(rms.max()), "rms_steps_3_6": float(np.mean(rms[2:6])),
            "median_rms": float(np.median(rms)), "nearest_circle_step": int(np.argmin(ctx.trajectory_geometry["circle"])) + 1,
            "circle_distance_steps_3_6": float(ctx.trajectory_geometry["circle"][2:6].min())}


def _j47a(n: dict) -> Finding:
    ours = (f"ToTal RMS error peaks at steps {_steps(n['peak_steps'])} ({_g(n['peak_rms'], 2)} m); steps 3-6: "
            f"{_g(n['rms_steps_3_6'], 2)} m (median over steps {_g(n['median_rms'], 2)} m)")
    if set(n["peak_steps"]) & set(range(3, 7)):
        return Finding("reproduced", ours, "test: the error peaks at steps 3-6")
    mechanism = n["nearest_circle_step"] in n["peak_steps"]
    return Finding("differs", ours,
                   f"at steps 3-6 our robot is >= {_g(n['circle_distance_steps_3_6'], 2)} m from the circle (Fig. 46); "
                   + ("the error peaks where our trajectory is nearest the circle "
                      f"(step {n['nearest_circle_step']}), so the thesis's mechanism holds, at other steps"
                      if mechanism else "and the error peak is not at the circle either"))


def _m47b(ctx: Context) -> dict:
    var = ctx.trajectory_variance
    on_line = np.flatnonzero(ctx.trajectory_geometry["line"] < NEAR)
    k = int(np.argmin(ctx.trajectory_geometry["circle"]))
    return {"line_steps": (on_line + 1).tolist(), "max_variance_on_lines": float(var[on_line].max()) if on_line.size else None,
            "median_variance": float(np.median(var)), "variance_at_circle": float(var[k]), "circle_step": k + 1,
            "rms_error_on_lines": float(ctx.rms("total")[on_line].max()) if on_line.size else None}


def _j47b(n: dict) -> Finding:
    ours = (f"predicted ToTal variance at our line crossings (steps {_steps(n['line_steps'])}) at most "
            f"{_g(n['max_variance_on_lines'], 2)} m^2 (median over the path {_g(n['median_variance'], 2)}; at the circle, "
            f"step {n['circle_step']}: {_g(n['variance_at_circle'], 2)} m^2); RMS error there <= {_g(n['rms_error_on_lines'], 2)} m")
    if n["max_variance_on_lines"] is not None and n["max_variance_on_lines"] > ORDER_OF_MAGNITUDE * n["median_variance"]:
        return Finding("reproduced", ours, "test: the variance on the lines exceeds the path's median tenfold")
    return Finding("corrected", ours,
                   "low error on the lines: reproduced; high variance on the lines: no. The lines through two beacons "
                   "are not singular for ToTal: its exact covariance is small there and infinite only on the circle "
                   "(README, Covariance; design.md errata). The thesis's variance peaks on the lines come from its "
                   "cot clamping and its variance derivation.")


def _m48(ctx: Context) -> dict:
    m = ctx.loc["methods"]
    err = ctx.rms("ekf_error_trigger")
    after = np.flatnonzero(err[24:] < 2 * err[21])
    return {
        "runs": ctx.loc["runs"],
        "rmse": {k: m[k]["rmse"] for k in ("dead_reckoning", "total", "ekf_error_trigger", "ekf_covariance_trigger")},
        "updates": {k: m[k]["updates"] for k in ("ekf_error_trigger", "ekf_covariance_trigger")},
        "replayed_rmse_dead_reckoning": float(np.sqrt(np.nanmean(ctx.errors["dead_reckoning"] ** 2))),
        "recovery_step": int(after[0]) + 25 if after.size else None,
    }


def _j48(n: dict) -> Finding:
    r, u = n["rmse"], n["updates"]
    ours = (f"RMSE over {n['runs']} runs: dead reckoning {_g(r['dead_reckoning'])}, ToTal {_g(r['total'])}, EKF with the "
            f"thesis's true-error trigger {_g(r['ekf_error_trigger'])}, with our covariance trigger "
            f"{_g(r['ekf_covariance_trigger'])} m; updates per run {u['ekf_error_trigger']:.1f} / "
            f"{u['ekf_covariance_trigger']:.1f} (thesis: 3, at steps 7, 24, 29); after the slip the true-error "
            f"filter is back below twice its pre-slip error at step {n['recovery_step']} (thesis: 24)")
    best_single = min(r["dead_reckoning"], r["total"])
    if max(r["ekf_error_trigger"], r["ekf_covariance_trigger"]) < best_single:
        return Finding("reproduced", ours,
                       "test: both filters' RMSE is below dead reckoning's and ToTal's. The update count and steps differ "
                       "from the thesis's single run: our filter gates outliers (Mahalanobis) and re-initializes only "
                       "after three agreeing rejected fixes (README, EKF triggers), hence the later recovery.")
    return Finding("differs", ours, "the filter is not better than both dead reckoning and ToTal")


def _m49(ctx: Context) -> dict:
    k = int(np.argmin(ctx.trajectory_geometry["circle"]))
    return {"circle_step": k + 1, "rms_total": float(ctx.rms("total")[k]),
            "rms_ekf": float(ctx.rms("ekf_covariance_trigger")[k]), "rms_dead_reckoning": float(ctx.rms("dead_reckoning")[k]),
            "worse_than_dr_before_slip": ctx.loc["methods"]["ekf_covariance_trigger"]["worse_than_dead_reckoning_before_slip"]}


def _j49(n: dict) -> Finding:
    ours = (f"nearest the circle (step {n['circle_step']}; thesis: 7): RMS error ToTal {_g(n['rms_total'], 2)}, "
            f"EKF (covariance trigger) {_g(n['rms_ekf'], 2)}, dead reckoning {_g(n['rms_dead_reckoning'], 2)} m; "
            f"EKF > 0.1 m worse than dead reckoning before the slip in {n['worse_than_dr_before_slip']:.0%} of runs")
    if n["rms_ekf"] < 0.5 * n["rms_total"] and n["worse_than_dr_before_slip"] <= 0.05:
        return Finding("reproduced", ours,
                       "test: near the circle the filter's error stays below half of ToTal's and "
                       "it is never much worse than dead reckoning, i.e. it keeps its odometry there. The step differs "
                       "because the trajectory does (Fig. 46).")
    return Finding("differs", ours, "near the circle the filter follows ToTal's bad fixes")


# Figs. 50-55 ---------------------------------------------------------------------------------


def _m50(ctx: Context) -> dict:
    sel, strategies = ctx.dep["selection"]["best"], ctx.dep["strategies"]
    key = next(k for k in sel if k.startswith("fraction_below"))
    net = ctx.algorithm5.network
    grid_n = strategies["triangle_grid"]["beacons_for_coverage"]
    pattern = [k for k in TRIANGLE_PATTERN if k in strategies]  # the a-priori grid and its pair-designed growth
    return {
        "fraction_below": sel[key], "threshold": float(key.rpartition("_")[2]), "grid_mean": sel["mean_variance"],
        "grid_beacons": grid_n, "pattern_strategies": pattern,
        "pattern_beacons": min((strategies[k]["beacons_for_coverage"] for k in pattern
                                if strategies[k]["beacons_for_coverage"] is not None), default=None),
        "fewest_other_beacons": min((s["beacons_for_coverage"] for k, s in strategies.items()
                                     if k not in pattern and s["beacons_for_coverage"] is not None), default=None),
        "algorithm5_beacons": len(net), "algorithm5_mean": ctx.surveyed_mean_variance(net.positions),
        "algorithm5_mean_same_count": ctx.surveyed_mean_variance(net.positions[:grid_n]),
        "algorithm5_regrown_matches": len(net) == strategies["algorithm5"]["beacons"],
    }


def _j50(n: dict) -> Finding:
    ours = (f"triangle grid (every beacon surveyed with sigma_B^2, best triplet): {n['fraction_below']:.1%} below "
            f"{n['threshold']:g} m^2, mean {_g(n['grid_mean'], 2)} m^2; the triangle pattern covers with "
            f"{n['pattern_beacons']} beacons ({', '.join(n['pattern_strategies'])}; fewest of the other strategies: "
            f"{n['fewest_other_beacons']}); Algorithm 5's {n['algorithm5_beacons']} beacons surveyed the same way: "
            f"mean {_g(n['algorithm5_mean'], 2)} m^2 (its first {n['grid_beacons']}: {_g(n['algorithm5_mean_same_count'], 2)})")
    most = n["fraction_below"] >= ALMOST_ALL
    fewest = n["fewest_other_beacons"] is None or (n["pattern_beacons"] or float("inf")) <= n["fewest_other_beacons"]
    least_uncertain = n["grid_mean"] <= n["algorithm5_mean"]
    if most and fewest and least_uncertain:
        return Finding("reproduced", ours, "test: >= 90 % below the threshold, fewest beacons, lowest mean variance")
    parts = [f"below the threshold almost everywhere: {'yes' if most else 'no'}",
             f"minimum density: {'yes' if fewest else 'no'}",
             f"minimum uncertainty: {'yes' if least_uncertain else 'no'}"]
    if least_uncertain:
        return Finding("differs", ours, "; ".join(parts))
    verdict = "corrected" if most and fewest else "differs"
    same_count = n["algorithm5_mean_same_count"] < n["grid_mean"]
    return Finding(verdict, ours, "; ".join(parts) + ". Algorithm 5's deployment has a lower mean variance than the grid"
                   + (" (even with the grid's beacon count)" if same_count else " (with more beacons)")
                   + ", so the grid is " + ("the minimum-density pattern, " if fewest else "")
                   + "not the minimum-uncertainty one: the thesis infers minimum uncertainty from the absence of "
                   "circle artefacts alone, without comparing any other deployment.")


def _m51(ctx: Context) -> dict:
    sel = ctx.dep["selection"]
    key = next(k for k in sel["best"] if k.startswith("fraction_below"))
    border, total = ctx.border_beacons
    return {"border_beacons": border, "beacons": total,
            "best": {"mean": sel["best"]["mean_variance"], "fraction_below": sel["best"][key]},
            "closest": {"mean": sel["closest"]["mean_variance"], "fraction_below": sel["closest"][key]}}


def _j51(n: dict) -> Finding:
    b, c = n["best"], n["closest"]
    ours = (f"{n['border_beacons']} of the grid's {n['beacons']} beacons are border beacons; three closest vs best triplet: "
            f"mean {_g(c['mean'], 2)} vs {_g(b['mean'], 2)} m^2, below the threshold {c['fraction_below']:.1%} vs "
            f"{b['fraction_below']:.1%}")
    if n["border_beacons"] > 0 and c["mean"] > 2 * b["mean"]:
        return Finding("reproduced", ours, "test: border beacons are needed, and the three-closest "
                       "rule more than doubles the mean variance against the best triplet: the selection rule matters")
    return Finding("differs", ours, "no border beacons, or the selection rule hardly matters")


def _m52(ctx: Context) -> dict:
    cand = ctx.dep["candidates"]["algorithm5"]
    return {"designs": cand["designs"], "designer_disagreement": cand["max_designer_disagreement"],
            "consensus": {p: {"max_disagreement": c["max_disagreement"], "mean_ticks": c["mean_ticks"], "trials": c["trials"]}
                          for p, c in ctx.dep["consensus"].items()}}


def _j52(n: dict) -> Finding:
    cons = n["consensus"]
    ours = (f"Algorithm 5: {n['designs']} beacons each designed by a pair; the pair's own candidates differ by up to "
            f"{_g(n['designer_disagreement'], 2)} m and are agreed by acknowledged consensus: disagreement "
            + ", ".join(f"{_g(c['max_disagreement'])} at loss {p}" for p, c in cons.items())
            + " (" + ", ".join(f"{c['mean_ticks']:.1f}" for c in cons.values()) + " ticks on average)")
    if n["designs"] > 0 and all(c["max_disagreement"] == 0 for c in cons.values()):
        return Finding("reproduced", ours, "test: every new beacon "
                       "comes from a pair and both agree exactly at every loss rate. The exact equilateral design itself: 53.")
    return Finding("differs", ours, "the pair does not agree exactly")


def _m53(ctx: Context) -> dict:
    s = ctx.dep["strategies"]
    eq = s.get("equilateral")
    return {"strategies": sorted(s), "equilateral": None if eq is None else {"beacons": eq["beacons"], "covered": eq["covered"]},
            "triangle_grid": {"beacons": s["triangle_grid"]["beacons"], "covered": s["triangle_grid"]["covered"]}}


def _j53(n: dict) -> Finding:
    tg, eq = n["triangle_grid"], n["equilateral"]
    if eq is not None:
        ours = (f"pair-designed equilateral growth: {eq['beacons']} beacons, {eq['covered']:.1%} of Omega covered "
                f"(a-priori grid: {tg['beacons']})")
        if eq["covered"] >= 1.0:
            return Finding("reproduced", ours, "test: the pair-designed growth covers the whole mission space")
        return Finding("differs", ours, "the pair-designed growth leaves part of Omega uncovered")
    ours = f"a-priori triangle grid placed vertex by vertex: {tg['beacons']} beacons, {tg['covered']:.1%} covered"
    return Finding("differs", ours,
                   "the deployment experiment has no pair-designed equilateral growth (its strategies: "
                   + ", ".join(n["strategies"]) + "); the grid's vertices are placed nearest first, not designed by "
                   "pairs, so Fig. 53's process is not reproduced, only its result (coverage by the grid).")


def _m54(ctx: Context) -> dict:
    from beaconswarm.agents.localization import params

    c = ctx.dep["candidates"]
    return {"min_distance_to_lines": {k: c[k]["min_distance_to_lines"] for k in ("algorithm4", "algorithm5")},
            "min_distance_to_circle": {k: c[k]["min_distance_to_circle"] for k in ("algorithm4", "algorithm5")},
            "max_variance_on_lines": ctx.line_variance(params.BEACON_VAR, params.BEARING_VAR),
            "sigma_B2": params.BEACON_VAR, "sigma_A2": params.BEARING_VAR}


def _j54(n: dict) -> Finding:
    lines, circle = n["min_distance_to_lines"], n["min_distance_to_circle"]
    ours = (f"designed candidates come within {_g(lines['algorithm4'], 2)} / {_g(lines['algorithm5'], 2)} m of a line through "
            f"two beacons (Alg. 4 / 5) and stay >= {_g(circle['algorithm4'], 2)} / {_g(circle['algorithm5'], 2)} m from the "
            f"circle; variance on such lines (Table 1, sigma_B^2 = {n['sigma_B2']:g}, sigma_A^2 = {n['sigma_A2']:g}) at most "
            f"{_g(n['max_variance_on_lines'], 2)} m^2")
    if min(lines.values()) > NEAR:
        return Finding("reproduced", ours, "test: the optimization keeps every candidate off the lines")
    return Finding("corrected", ours,
                   "a candidate on a line through two beacons is not a high-uncertainty location: the lines are not "
                   "singular (exact covariance, design.py docstring), so the optimization has no reason to avoid them "
                   "and does not; it avoids the circle, the only singular set.")


def _m55(ctx: Context) -> dict:
    matched = ctx.dep["matched"]
    key = next(k for k in matched["strategies"]["algorithm5"] if k.startswith("fraction_below"))
    return {"beacons": matched["beacons"],
            "strategies": {k: {"mean": s["mean_variance"], "fraction_below": s[key]} for k, s in matched["strategies"].items()}}


def _j55(n: dict) -> Finding:
    s = n["strategies"]
    best_mean = min(s, key=lambda k: s[k]["mean"])
    best_fraction = max(s, key=lambda k: s[k]["fraction_below"])
    ours = (f"all strategies at {n['beacons']} beacons: Algorithm 5 mean {_g(s['algorithm5']['mean'], 2)} m^2, "
            f"{s['algorithm5']['fraction_below']:.1%} below the threshold; best other mean "
            f"{_g(min(v['mean'] for k, v in s.items() if k != 'algorithm5'), 2)} m^2")
    if best_mean == "algorithm5" and best_fraction == "algorithm5":
        return Finding("reproduced", ours, "test: at equal beacon count Algorithm 5 has the "
                       "lowest mean variance and the largest well-localized fraction of all strategies")
    return Finding("differs", ours, f"at equal beacon count {best_mean} has the lowest mean variance and {best_fraction} "
                   "the largest well-localized fraction, not Algorithm 5")


# Figs. 56-61 (and 37) ------------------------------------------------------------------------


def _m56(ctx: Context) -> dict:
    from scipy.ndimage import maximum_filter

    from beaconswarm.agents.coverage.density import thesis_density
    from beaconswarm.agents.coverage.params import THESIS_PEAKS

    xs = np.arange(0.0, 1.0 + 0.0025, 0.005)
    gx, gy = np.meshgrid(xs, xs)
    R = thesis_density(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    iy, ix = np.nonzero((R == maximum_filter(R, size=9, mode="nearest")) & (R > 0.1 * R.max()))
    maxima = np.column_stack([xs[ix], xs[iy]])
    centres = np.array([c for c, _ in THESIS_PEAKS])
    k = int(np.argmax(R))
    return {"argmax": [float(gx.ravel()[k]), float(gy.ravel()[k])], "maxima": maxima.tolist(),
            "max_offset_from_centres": float(max(np.min(np.linalg.norm(maxima - c, axis=1)) for c in centres)) if len(maxima) else None,
            "R_at_centres": thesis_density(centres).tolist()}


def _j56(n: dict) -> Finding:
    ours = (f"R(x) on a 5 mm grid: global maximum at ({n['argmax'][0]:.3f}, {n['argmax'][1]:.3f}); {len(n['maxima'])} local "
            f"maxima, each within {_g(n['max_offset_from_centres'], 2)} m of P1, P2, P3; R there "
            + ", ".join(f"{r:.2f}" for r in n["R_at_centres"]))
    p1 = np.hypot(n["argmax"][0] - 0.8, n["argmax"][1] - 0.8) < NEAR
    if p1 and len(n["maxima"]) == 3 and n["max_offset_from_centres"] < 0.05:
        return Finding("reproduced", ours, "test: three peaks at P1-P3 (R's contours are drawn under the gradient paths), the "
                       "highest at P1 (0.8, 0.8)")
    return Finding("differs", ours, "R's peaks are not where Eqs. 55-56 put them")


def _m56b(ctx: Context) -> dict:
    from beaconswarm.agents.coverage import params as P
    from beaconswarm.agents.coverage.density import thesis_density
    from beaconswarm.agents.coverage.sensing import detection_probability

    sensing = ctx.coverage_setup["params"].sensing
    p2 = np.array([[0.4, 0.5]])
    distances = [float(np.min(np.linalg.norm(r.positions[:, 0] - r.positions[:, 1], axis=1))) for r in ctx.gradient_runs]
    return {"R_at_P2": float(thesis_density(p2)[0]),
            "weight_at_P2_with_neighbour_there": float(thesis_density(p2)[0] * (1 - detection_probability(p2, p2[0], sensing)[0])),
            "min_robot_distance": distances, "overlap_distance": 2 * sensing.radius, "D": sensing.radius,
            "replay_matches_experiment": [len(r.cells) == c["iterations"] for r, c in
                                          zip(ctx.gradient_runs, ctx.cov["gradient"]["configurations"])],
            "starts": [list(map(list, s)) for s in P.GRADIENT_STARTS],
            "figure": ctx.cov.get("attenuation"),
            "figure_drawn": (ctx.out / C / "weight_attenuated.png").is_file()}


def _j56b(n: dict) -> Finding:
    ours = (f"R(P2) = {n['R_at_P2']:.2f}; with a neighbour on P2 the weight R (1 - p_k) there is "
            f"{_g(n['weight_at_P2_with_neighbour_there'], 2)} (p0 = 1): the peak becomes a minimum; in our two runs the robots "
            "come no closer than " + " / ".join(f"{d:.2f}" for d in n["min_robot_distance"])
            + f" m (disks overlap below {n['overlap_distance']:.1f} m)")
    f = n["figure"]
    if f:
        ours += (f"; our figure: robot 1 at ({f['robot'][0]:.3f}, {f['robot'][1]:.3f}) after the first run, neighbour "
                 f"placed on P2 {f['distance']:.3f} m away (< D = {f['D']}): R-hat at P2 {f['rhat_at_peak']:.3f} (disk "
                 f"max {f['rhat_disk_max']:.3f}), weight at P2 {_g(f['weight_at_peak'], 2)} (disk min "
                 f"{_g(f['weight_disk_min'], 2)}, max {f['weight_disk_max']:.3f})")
    acted = min(n["min_robot_distance"]) < n["overlap_distance"]
    computed = n["weight_at_P2_with_neighbour_there"] < 0.01 * n["R_at_P2"]
    drawn = bool(f) and n["figure_drawn"]
    shown = drawn and (f["distance"] < f["D"] and f["rhat_at_peak"] >= (1 - SAME) * f["rhat_disk_max"]
                       and f["weight_at_peak"] <= f["weight_disk_min"] + 0.01 * f["rhat_at_peak"])
    runs = (" In our runs the robots never come within D of each other by themselves (closest "
            + " / ".join(f"{d:.2f}" for d in n["min_robot_distance"]) + " m"
            + ("; the disks overlap in at least one run, so the attenuation acts there at the disks' rim)" if acted else
               "; the disks never overlap, so it never acts)")
            + ", so the figure places the neighbour on P2 at robot 1's last position.")
    if computed and shown:
        return Finding("reproduced", ours,
                       "test: R(P2) (1 - p_k(P2)) < 1 % of R(P2) with a neighbour on P2, and in our figure (weight_attenuated.png) "
                       "P2 is the maximum of robot 1's R-hat on its disk (within 10 %) and the minimum of the weight R-hat "
                       "(1 - p_k) there (within 1 % of R-hat(P2))." + runs)
    if not drawn:
        why = "the figure is missing (weight_attenuated.png not drawn in this run)"
    elif not computed:
        why = "the weight at P2 with a neighbour there is not attenuated below 1 % of R(P2)"
    else:
        why = "in our figure P2 is not both the peak of R-hat and the minimum of the weight on robot 1's disk"
    return Finding("differs", ours, why + ("; the statement checks out as computed" if computed else "") + "." + runs)


def _m57a(ctx: Context) -> dict:
    c = ctx.cov["gradient"]["configurations"][0]
    return {"converged_to": c["converged_to"], "distance_to_local_maximum": c["distance_to_it"],
            "reached_global": c["reached_global"], "stopped": c["stopped"], "iterations": c["iterations"],
            "D": ctx.cov["parameters"]["D"]}


def _j57a(n: dict) -> Finding:
    ends = ", ".join(f"({x:.2f}, {y:.2f})" for x, y in n["converged_to"])
    ours = (f"D = {n['D']} m; first starts: both robots stop after {n['iterations']} iterations at {ends}, within "
            + " / ".join(f"{d:.3f}" for d in n["distance_to_local_maximum"]) + " m of a local maximum of F; "
            f"global maximum P1 reached: {n['reached_global']}")
    if n["stopped"] and not any(n["reached_global"]) and max(n["distance_to_local_maximum"]) < NEAR:
        return Finding("reproduced", ours, "test: both converge to local maxima and neither reaches P1")
    return Finding("differs", ours, "the robots do not both stop at local maxima away from P1")


def _m57b(ctx: Context) -> dict:
    confs = ctx.cov["gradient"]["configurations"]
    ends = [sorted(map(tuple, c["nearest_local_maximum"])) for c in confs]
    return {"starts": [c["starts"] for c in confs], "local_maxima_reached": ends, "different": ends[0] != ends[1],
            "reached_global": [c["reached_global"] for c in confs]}


def _j57b(n: dict) -> Finding:
    ours = "; ".join(f"starts {s} -> maxima " + ", ".join(f"({x:.2f}, {y:.2f})" for x, y in e)
                     for s, e in zip(n["starts"], n["local_maxima_reached"]))
    if n["different"]:
        return Finding("reproduced", ours, "test: other starts, other convergence points")
    return Finding("differs", ours, "both pairs of starts end at the same maxima")


def _visits_rank(ctx: Context, name: str) -> float:
    return _spearman(ctx.cov[name]["visits"], ctx.coverage_setup["centroid_R"])


def _m58a(ctx: Context) -> dict:
    return {"iterations": ctx.cov["parameters"]["iterations"],
            **{k: {"visited": ctx.cov[k]["visited_cells"], "cells": ctx.cov[k]["cells"], "all_visited_at": ctx.cov[k]["all_visited_at"]}
               for k in ("F2", "F3")}}


def _j58a(n: dict) -> Finding:
    ours = "; ".join(f"{k}: {n[k]['visited']} of {n[k]['cells']} cells in {n['iterations']} iterations"
                     + (f" (all at {n[k]['all_visited_at']})" if n[k]["all_visited_at"] is not None else "") for k in ("F2", "F3"))
    if all(n[k]["visited"] == n[k]["cells"] for k in ("F2", "F3")):
        return Finding("reproduced", ours, "test: every Voronoi cell visited at least once "
                       "with F2 (the caption's Eq. 58) and F3 (the text's Eq. 59)")
    return Finding("differs", ours, f"not every cell is visited within {n['iterations']} iterations")


def _m58b(ctx: Context) -> dict:
    return {"rank_visits_R": {k: _visits_rank(ctx, k) for k in ("F2", "F3")},
            "rank_dwell_R": {k: _spearman(ctx.cov[k]["iterations_in_cell"], ctx.coverage_setup["centroid_R"]) for k in ("F2", "F3")},
            "visits_range": {k: [min(ctx.cov[k]["visits"]), max(ctx.cov[k]["visits"])] for k in ("F2", "F3")},
            "same_cells_as_experiment": ctx.coverage_setup["same_cells"]}


def _j58b(n: dict) -> Finding:
    rv, rd, vr = n["rank_visits_R"], n["rank_dwell_R"], n["visits_range"]
    ours = (f"Spearman rho(visits per cell, R at its centroid): F2 {rv['F2']:.2f}, F3 {rv['F3']:.2f} (visits per cell "
            f"{vr['F2'][0]}-{vr['F2'][1]} / {vr['F3'][0]}-{vr['F3'][1]}); rho(iterations spent in the cell, R): "
            f"{rd['F2']:.2f} / {rd['F3']:.2f}")
    if min(rv.values()) >= STRONG_RANK:
        return Finding("reproduced", ours, f"test: rho >= {STRONG_RANK} for both")
    return Finding("differs", ours,
                   f"peaks are not visited clearly more often (rho < {STRONG_RANK}): in Eqs. 58-59 a cell's interest is "
                   "|V_j| rho(t - k) (F3: over the distance), which does not depend on R, so the next cell does not favour "
                   "the peaks; R acts only through the robot's own coverage term, which holds it longer at rich spots (dwell).")


def _m59(ctx: Context) -> dict:
    f3 = ctx.cov["F3"]
    first = ctx.explorations["F3"]["first_visit"]  # a prefix of the experiment's run
    if ctx.cov["parameters"]["iterations"] < 100:
        first = ctx.exploration("F3", 100)["first_visit"]
    return {"visited_at_100": int(np.sum(first < 100)), "cells": f3["cells"], "all_visited_at": f3["all_visited_at"],
            "travel_until_all": f3["travel"], "max_step": ctx.cov["parameters"]["max_step"],
            "visited_90_at": float(np.sort(first)[int(np.ceil(ALMOST_ALL * f3["cells"])) - 1])}


def _j59(n: dict) -> Finding:
    t90 = n["visited_90_at"]
    t_all = n["all_visited_at"]
    ours = (f"F3: {n['visited_at_100']} of {n['cells']} cells visited by iteration 100; 90 % "
            + ("never reached" if t90 is None else f"at {int(t90)}") + ", all "
            + ("never" if t_all is None else f"at {t_all}")
            + (f" after {n['travel_until_all']:.2f} m of travel" if n["travel_until_all"] else ""))
    if n["visited_at_100"] >= ALMOST_ALL * n["cells"]:
        return Finding("reproduced", ours, "test: >= 90 % of the cells by iteration 100")
    return Finding("differs", ours,
                   f"our robot moves at most {n['max_step']} m per iteration (our choice, coverage params: the thesis gives "
                   f"no speed), so 100 iterations are at most {100 * n['max_step']:.1f} m of travel"
                   + (f", less than the {n['travel_until_all']:.2f} m the tour of all cells takes" if n["travel_until_all"] else ""))


def _m60(ctx: Context) -> dict:
    return {"distinct_edges": {k: ctx.cov[k]["distinct_edges"] for k in ("F2", "F3")},
            "rank_visits_R": {k: _visits_rank(ctx, k) for k in ("F2", "F3")}}


def _j60(n: dict) -> Finding:
    e, r = n["distinct_edges"], n["rank_visits_R"]
    ours = (f"distinct edges of the visit graph: F2 {e['F2']}, F3 {e['F3']}; rho(visits, R): F2 {r['F2']:.2f}, F3 {r['F3']:.2f}")
    connected = e["F2"] > e["F3"]
    informative = r["F3"] >= STRONG_RANK and r["F3"] > r["F2"] + SAME
    if connected and informative:
        return Finding("reproduced", ours, "test: F2's graph has more edges, and F3's visits follow R more")
    return Finding("differs", ours,
                   f"F2's graph more connected: {'yes' if connected else 'no'}; F3 visiting the informative cells more "
                   f"often: no (needs rho >= {STRONG_RANK} and above F2's by {SAME}): the interest terms do not depend on R (58b)")


def _m61(ctx: Context) -> dict:
    R = ctx.coverage_setup["centroid_R"]
    top = np.argsort(-R)[:5]
    out = {}
    for k in ("F2", "F3"):
        first = ctx.explorations[k]["first_visit"]
        seen = np.isfinite(first)
        out[k] = {"all_visited_at": ctx.cov[k]["all_visited_at"], "travel": ctx.cov[k]["travel"],
                  "rank_first_visit_R": _spearman(first[seen], R[seen]) if seen.sum() > 2 else None,
                  "first_visit_of_5_richest": float(np.mean(first[top])) if np.all(seen[top]) else None}
    return out


def _j61(n: dict) -> Finding:
    f2, f3 = n["F2"], n["F3"]
    ours = (f"all cells visited at F2 {f2['all_visited_at'] or 'never'} / F3 {f3['all_visited_at'] or 'never'}, after "
            f"{_g(f2['travel'])} / {_g(f3['travel'])} m; the 5 richest cells first visited on average at "
            f"{_g(f2['first_visit_of_5_richest'])} / {_g(f3['first_visit_of_5_richest'])}; rho(first visit, R) "
            f"{_g(f2['rank_first_visit_R'], 2)} / {_g(f3['rank_first_visit_R'], 2)} (negative: rich cells first)")
    big = float("inf")
    slower = (f2["all_visited_at"] or big) > (f3["all_visited_at"] or big)
    farther = (f2["travel"] or big) > (f3["travel"] or big)
    earlier = (None not in (f2["first_visit_of_5_richest"], f3["first_visit_of_5_richest"])
               and f2["first_visit_of_5_richest"] < f3["first_visit_of_5_richest"])
    if slower and farther and earlier:
        return Finding("reproduced", ours, "test: F2 takes longer and travels farther, but reaches the rich cells first")
    return Finding("differs", ours,
                   f"F2 slower to visit all: {'yes' if slower else 'no'}; F2 travelling farther: {'yes' if farther else 'no'}; "
                   f"F2 reaching the interesting cells earlier: {'yes' if earlier else 'no'} - with interest terms "
                   "that ignore R (58b) nothing steers F2 to the rich cells first")


def _m37(ctx: Context) -> dict:
    it = ctx.cov["iterative"]
    return {"model_error": [e["model_error"] for e in it], "known_fraction": [e["known_fraction"] for e in it],
            "F_updated": [e["F_updated"] for e in it], "F_stale": [e["F_stale"] for e in it]}


def _j37(n: dict) -> Finding:
    pairs = [(u, s) for u, s in zip(n["F_updated"], n["F_stale"]) if s is not None]
    ours = ("F under the true R(., t) per phase, updated vs stale model: "
            + ", ".join(f"{u:.3f} vs {s:.3f}" for u, s in pairs)
            + "; model error " + ", ".join(f"{e:g}" for e in n["model_error"]))
    zero = all(e == 0 for e in n["model_error"])
    note = (" Note: the model-error metric is 0 by construction (noise-free samples of R, frozen within a phase, every "
            "cell re-sensed: known fraction " + ", ".join(f"{k:g}" for k in n["known_fraction"]) + "), so it shows nothing;"
            " the benefit of updating shows in F only.") if zero else ""
    if pairs and all(u > s for u, s in pairs):
        return Finding("reproduced", "ch. 5 - " + ours,
                       "test: every phase's updated placement covers the drifted R better than the stale one." + note)
    return Finding("differs", "ch. 5 - " + ours, "updating the model does not improve the coverage." + note)


# Section claims: results the thesis discusses outside ch. 6's figures ---------------------------


def _mquadrotor(ctx: Context) -> dict:
    from beaconswarm.agents.localization.quadrotor import monte_carlo

    r = monte_carlo(ctx.options["sections"]["quadrotor_runs"], seed=ctx.seed)
    per_step = {k: np.sqrt(np.mean(e ** 2, axis=0)) for k, e in r.errors.items()}
    return {"runs": r.runs, "steps": int(r.errors["ekf"].shape[1]), "rmse": r.rmse, "fixes_arrived": r.arrived,
            "fixes_fused": r.fused, "mean_nees": float(np.mean(r.ekf_nees)),
            "steps_ekf_best": float(np.mean((per_step["ekf"] < per_step["dead_reckoning"]) & (per_step["ekf"] < per_step["total"])))}


def _jquadrotor(n: dict) -> Finding:
    e = n["rmse"]
    ours = (f"figure-eight, {n['runs']} Monte Carlo runs of {n['steps']} steps, Table 2 beacons, a fix arriving with "
            f"probability 0.5 ({n['fixes_arrived']:.1f} usable per run, {n['fixes_fused']:.1f} fused): position RMSE "
            f"dead reckoning {e['dead_reckoning']:.3f} m, ToTal alone {e['total']:.3f} m, EKF {e['ekf']:.4f} m; the EKF "
            f"is best at {n['steps_ekf_best']:.0%} of the steps; mean NEES {n['mean_nees']:.2f} (5 dof)")
    if e["ekf"] < e["dead_reckoning"] and e["ekf"] < e["total"]:
        return Finding("reproduced", ours, "test: the EKF's RMSE is below both dead reckoning's and ToTal alone's "
                       f"({e['ekf'] / min(e['dead_reckoning'], e['total']):.2f} of the better one)")
    return Finding("differs", ours, "the EKF does not beat both dead reckoning and ToTal alone on the quadrotor")


def _mtradeoff(ctx: Context) -> dict:
    from dataclasses import replace

    from beaconswarm.agents.coverage.params import DEFAULT, MotionParams, RadioEnergyParams
    from beaconswarm.agents.coverage.tradeoff import tradeoff_curve

    o = ctx.options["sections"]
    c = tradeoff_curve(o["omega2"], np.array(TRADEOFF_START), 1.0, o["ascent_steps"],
                       energy=RadioEnergyParams(**TRADEOFF_ENERGY), params=replace(DEFAULT, motion=MotionParams(**TRADEOFF_MOTION)))
    return {"omega2": c.omega2, "F": c.F, "G": c.G, "J": c.J, "mean_hops": c.hops, "steps": o["ascent_steps"],
            "robots": len(TRADEOFF_START)}


def _jtradeoff(n: dict) -> Finding:
    ours = (f"J(s) = F - w2 G, {n['robots']} robots from the same start, base (0, 0), {n['steps']} ascent steps; final "
            + "; ".join(f"w2 {w:g}: F {f:.3f}, G {g:.4f}" for w, f, g in zip(n["omega2"], n["F"], n["G"])))
    f_down, g_down = bool(np.all(np.diff(n["F"]) <= 0)), bool(np.all(np.diff(n["G"]) <= 0))
    if f_down and g_down and n["F"][-1] < n["F"][0] and n["G"][-1] < n["G"][0]:
        return Finding("reproduced", ours, "test: the final F and G are non-increasing as w2 grows (detection traded for "
                       "communication energy) and both fall overall")
    return Finding("differs", ours, f"F non-increasing in w2: {'yes' if f_down else 'no'}; G non-increasing: "
                   f"{'yes' if g_down else 'no'}")


def _mpatterns(ctx: Context) -> dict:
    from beaconswarm.agents.deployment import params as DP
    from beaconswarm.agents.deployment.patterns import PATTERNS, coverage_density, quality_versus_density

    c = quality_versus_density(densities=(PATTERN_DENSITY,), per_side=PATTERN_SAMPLES)
    return {"patterns": list(PATTERNS), "d_max": DP.D_MAX,
            "coverage_density": [coverage_density(name, DP.D_MAX) for name in PATTERNS],
            "density": PATTERN_DENSITY, "U": c.U[:, 0], "mean_variance": c.mean_variance[:, 0], "covered": c.covered[:, 0]}


def _jpatterns(n: dict) -> Finding:
    names = n["patterns"]
    ours = (f"d_max = {n['d_max']} m: density for 3 beacons within d_max everywhere "
            + ", ".join(f"{p} {r:.1f}" for p, r in zip(names, n["coverage_density"]))
            + f" per m^2; at {n['density']:g} per m^2 worst-point U (Eq. 30) "
            + ", ".join(f"{p} {u:.4f}" for p, u in zip(names, n["U"])) + " m^2, mean "
            + ", ".join(f"{p} {m:.4f}" for p, m in zip(names, n["mean_variance"])) + " m^2")
    tri = names.index("triangle")
    lowest_density = int(np.argmin(n["coverage_density"])) == tri
    lowest_u = n["U"][tri] is not None and int(np.argmin([np.inf if u is None else u for u in n["U"]])) == tri
    means_close = max(n["mean_variance"]) < (1 + 0.1) * min(n["mean_variance"])
    if lowest_density and lowest_u and means_close:
        return Finding("reproduced", ours, "test: the triangle lattice needs the lowest density and, at equal density, has "
                       "the lowest worst-point variance U; the three means agree within 10 % (no ordering claimed there)")
    return Finding("differs", ours, f"triangle lowest density: {'yes' if lowest_density else 'no'}; lowest U: "
                   f"{'yes' if lowest_u else 'no'}; means within 10 %: {'yes' if means_close else 'no'}")


def _madaptive(ctx: Context) -> dict:
    from beaconswarm.agents.coverage import params as P
    from beaconswarm.agents.coverage.adaptive import VisitModel, adaptive_tessellation, explore, visit_rank_correlation
    from beaconswarm.agents.coverage.density import thesis_density
    from beaconswarm.agents.coverage.robot import CoverageContext
    from beaconswarm.agents.coverage.space import MissionSpace, grid
    from beaconswarm.agents.coverage.voronoi import tessellate

    square = MissionSpace.unit_square()
    g = grid(square, P.DEFAULT.grid_spacing)
    iterations = ctx.options["sections"]["explore_iterations"]
    uniform = tessellate(g, P.DEFAULT.exploration.cells, np.random.default_rng(ctx.seed), P.DEFAULT.exploration.lloyd_iterations)
    out: dict = {"iterations": iterations, "cells": P.DEFAULT.exploration.cells}
    runs = {"uniform": {s: explore(CoverageContext(square, g, uniform, P.DEFAULT, s), thesis_density, P.EXPLORATION_START, iterations)
                        for s in ("F2", "F3")}}
    # Sec. 5.4.2's two phases: the adaptive cells come from the R-hat the uniform F3 run sensed
    adaptive = adaptive_tessellation(g, P.DEFAULT.exploration.cells, np.random.default_rng(ctx.seed), runs["uniform"]["F3"].rhat)
    runs["adaptive"] = {s: explore(CoverageContext(square, g, adaptive, P.DEFAULT, s), thesis_density, P.EXPLORATION_START, iterations)
                        for s in ("F2", "F3")}
    for name, tess in (("uniform", uniform), ("adaptive", adaptive)):
        out[name] = {s: {"rank_per_area": visit_rank_correlation(r.visits, tess, thesis_density),
                         "all_visited_at": r.all_visited_at} for s, r in runs[name].items()}
    memoryless = explore(CoverageContext(square, g, uniform, P.DEFAULT, "F2"), thesis_density, P.EXPLORATION_START, iterations,
                         VisitModel())
    out["memoryless_cells_visited"] = int(np.count_nonzero(memoryless.visits))
    return out


def _jadaptive(n: dict) -> Finding:
    u, a = n["uniform"], n["adaptive"]
    ours = (f"{n['cells']} cells, {n['iterations']} iterations; rank correlation of visits per unit area with R: "
            + "; ".join(f"{s} uniform {u[s]['rank_per_area']:.2f} -> adaptive {a[s]['rank_per_area']:.2f}" for s in ("F2", "F3"))
            + "; every cell visited at " + ", ".join(f"{s} {u[s]['all_visited_at']} -> {a[s]['all_visited_at']}" for s in ("F2", "F3"))
            + f"; a robot without memory (Example 5.4.1, P_v ~ N) visits {n['memoryless_cells_visited']} of {n['cells']} cells")
    better = all(a[s]["rank_per_area"] > u[s]["rank_per_area"] and a[s]["all_visited_at"] is not None for s in ("F2", "F3"))
    if better:
        return Finding("reproduced", ours, "test: on the density-adaptive tessellation (cell area ~ R-hat^-1, Gersho's law) "
                       "peaks get more visits per unit area than on the uniform one, for F2 and F3, and every cell is still "
                       "visited; much of it is the smaller cells at the peaks, not the robot's choice. Example 5.4.1's "
                       "memoryless Gaussian visit model does not explore: its interest ignores which cells were visited "
                       "(Prop. 5.4.1's Eq. 45 needs 1 - P_v = 1 on unvisited cells)")
    return Finding("differs", ours, "the adaptive tessellation does not raise the visits per unit area at the peaks for both strategies")


def _mresidual(ctx: Context) -> dict:
    mixed = ctx.cov["mixed"]
    return {k: mixed[k] for k in ("F_residual_robots", "F_residual_controller", "F_residual_controller_over_greedy",
                                      "controller_iterations", "controller_converged", "F_residual_greedy_then_controller")}


def _jresidual(n: dict) -> Finding:
    ours = (f"F on the residual R-hat (1 - C_static): greedy placement {n['F_residual_robots']:.5f}; the distributed "
            f"gradient controller from the peak sites {n['F_residual_controller']:.5f} ({n['F_residual_controller_over_greedy']:.3f} "
            f"of greedy, {n['controller_iterations']} iterations, converged: {n['controller_converged']}); greedy then the "
            f"controller {n['F_residual_greedy_then_controller']:.5f}")
    if n["F_residual_controller_over_greedy"] >= 0.99 and n["F_residual_greedy_then_controller"] >= n["F_residual_robots"]:
        return Finding("reproduced", ours, "test: robots that only know their neighbours (Eq. 37 on the residual density) reach "
                       ">= 99 % of the centralized greedy placement, and improve on it when started there (the thesis "
                       "states the scheme, Sec. 5.5.2, with no ch. 6 result to compare)")
    return Finding("differs", ours, "the distributed controller falls more than 1 % short of greedy placement")


L = "localization/"
D = "deployment/"
C = "coverage/"

CLAIMS: tuple[Claim, ...] = (
    Claim("40", "6.1.1", "Dead reckoning with casual errors R_w = 0.01 m^2: the localization error keeps growing as the "
          "errors integrate (40b); the estimated trajectory deviates ever more from the actual one (40a).",
          _m40, _j40, (L + "errors.png", L + "trajectory.png")),
    Claim("41", "6.1.1", "Wheel slip at t = 23 and 24: the dead-reckoning estimate drastically gets worse.",
          _m41, _j41, (L + "errors.png",)),
    Claim("42a", "6.1.2.1", "B1 uncertain (sigma_B^2 = 0.01 m^2): the variance is flat, of the order of sigma_B^2 almost "
          "everywhere, and diverges (> 1 m^2) on the lines joining beacons and on the circle through them.",
          _m42a, _j42a, (L + "variance_beacon_B1.png",)),
    Claim("42b", "6.1.2.1", "B2 uncertain: greater uncertainty than with B1 or B3 - B2 plays a key role (the frame is "
          "translated to B2), so B2 should be the most precise beacon.",
          _m42b, _j42b, (L + "variance_beacon_B2.png",)),
    Claim("42c", "6.1.2.1", "B3 uncertain: similar to Fig. 42a (B1).", _m42c, _j42c, (L + "variance_beacon_B3.png",)),
    Claim("43", "6.1.2.1", "Only the centres of two triangulation circles (C12, C23) are involved in Eqs. 53-54; "
          "B1's uncertainty affects C12 only.", _m43, _j43),
    Claim("44", "6.1.2.2", "Bearing noise sigma_A^2 = 0.01 rad^2: compared with Fig. 42 the high-uncertainty regions grow "
          "and the rest has higher variance (bearing noise is like uncertainty on all three beacons).",
          _m44, _j44, (L + "variance_bearing_0.01.png", L + "variance_beacon_B1.png")),
    Claim("45", "6.1.2.2", "sigma_A^2 = 0.001 rad^2: the uncertain regions remain but are smaller than in Fig. 44; "
          "better localization everywhere.", _m45, _j45, (L + "variance_bearing_0.001.png",)),
    Claim("46", "6.1.2.3", "Typical trajectory among the Table 2 beacons: the straight leg crosses the beacons' circle "
          "(steps 3-6); the circular part stays inside the circle and crosses the lines joining beacons "
          "(steps 17-20, 25-27).", _m46, _j46, (L + "trajectory.png", L + "variance_table2.png")),
    Claim("47a", "6.1.2.3", "ToTal's error is high at steps 3-6 (circle crossing) and grows at 13-14 (near the circle); "
          "elsewhere it is low and does not drift.", _m47a, _j47a, (L + "errors.png",)),
    Claim("47b", "6.1.2.3", "ToTal's variance is high where the robot crosses the lines joining beacons (steps 17-20, "
          "25-27), while the error stays low there.", _m47b, _j47b, (L + "variance_table2.png",)),
    Claim("48", "6.1.3", "The intermittent Kalman filter (threshold 0.02) beats both dead reckoning and ToTal; its "
          "measurement updates (steps 7, 24, 29) cut the error, also after the slip.", _m48, _j48, (L + "errors.png",)),
    Claim("49", "6.1.3", "Actual and estimated trajectories: near the beacons' circle (iteration 7) triangulation is "
          "inaccurate and dead reckoning is preferred.", _m49, _j49, (L + "trajectory.png",), illustration=True),
    Claim("50", "6.2.1", "Equilateral-triangle grid, d_max = 0.25 m: variance below 0.1 m^2 for most of the space except "
          "on the lines joining beacons, no circle artefacts; the pattern is both the minimum-uncertainty and the "
          "minimum-density one.", _m50, _j50, (D + "selection.png", D + "variance_maps.png")),
    Claim("51", "6.2.1", "A bounded space needs extra border beacons (d_MAX); with the common three-closest selection, "
          "asymmetric peaks appear and the variance on the lines grows: the selection criterion is fundamental.",
          _m51, _j51, (D + "selection.png",)),
    Claim("52", "6.2.2", "A new beacon's location arises from the cooperation of a pair of existing beacons (nodes 1 and "
          "3 design an exact equilateral triangle).", _m52, _j52,
          (D + "algorithm5_steps.png", D + "consensus_traces.png"), illustration=True),
    Claim("53", "6.2.2", "Deployment by cooperating pairs covers the whole space; the result is exactly the "
          "equilateral-triangle grid of Sec. 6.2.1.", _m53, _j53, (D + "variance_maps.png",)),
    Claim("54", "6.2.3", "The equilateral vertex can lie on a line joining two beacons, a high-uncertainty location; "
          "the optimization moves the candidate off it.", _m54, _j54, (D + "algorithm5_steps.png",)),
    Claim("55", "6.2.3", "Algorithm 5 (variance weighted by distance) gives the minimal-uncertainty deployment; where "
          "the map shows unacceptable variance the candidate moves closer to the cooperating nodes.",
          _m55, _j55, (D + "algorithm5_steps.png", D + "quality_vs_beacons.png", D + "variance_maps.png"), illustration=True),
    Claim("56", "6.3", "Event density R(x): the mean of three Gaussians at P1 (0.8, 0.8), P2 (0.4, 0.5), P3 (0.8, 0.2) "
          "(Eqs. 55-56); P1 is the global maximum.", _m56, _j56, (C + "gradient_paths.png",), illustration=True),
    Claim("56 (2nd)", "6.3.1", "Robot 1's R-hat and weight F: when the robots come within sensing range, R is "
          "attenuated by the neighbour's sensing; the peak at P2 turns into a minimum of F and robot 1 heads for "
          "other peaks.", _m56b, _j56b, (C + "weight_attenuated.png", C + "rhat_gradient_robot1.png")),
    Claim("57a", "6.3.2", "Two robots with local knowledge only (D = 0.2 m): both converge to local maxima of F while the "
          "global maximum at P1 is neglected.", _m57a, _j57a, (C + "gradient_paths.png",), illustration=True),
    Claim("57b", "6.3.2", "Other initial positions lead to other convergence points.",
          _m57b, _j57b, (C + "gradient_paths.png",), illustration=True),
    Claim("58a", "6.3.2", "One robot with F2 (caption: Eq. 58; text: Eq. 59) for 1000 iterations visits every Voronoi cell "
          "at least once.", _m58a, _j58a, (C + "exploration_paths.png",), illustration=True),
    Claim("58b", "6.3.2", "Its visit graph: cells and edges at the peaks of R are visited more often than the rest.",
          _m58b, _j58b, (C + "visit_graph.png",)),
    Claim("59", "6.3.2", "With Eq. 59 (F3) the robot visits almost all partitions in about 100 iterations.",
          _m59, _j59, (C + "visited_cells.png",)),
    Claim("60", "6.3.2", "F2's visit graph is highly connected (long trips to far cells); with F3 the robot visits the "
          "high-informativeness regions more often.", _m60, _j60, (C + "visit_graph.png",)),
    Claim("61", "6.3.2", "With F2 the robot travels farther to reach the more interesting partitions first; although "
          "they are visited earlier, visiting all partitions takes longer than with F3.",
          _m61, _j61, (C + "visited_cells.png", C + "exploration_paths.png")),
    Claim("37", "5.4.2", "Iterative update (chapter 5): alternating exploration and coverage keeps the model of a slowly "
          "changing R(x, t) fresh, so coverage stays good.", _m37, _j37),
)

#: Results the thesis discusses in other sections (no ch. 6 figure); their labels name the section.
SECTION_CLAIMS: tuple[Claim, ...] = (
    Claim("§3.5.3", "3.5.3", "Quadrotor model (and the localization of Sec. 3.5): fusing intermittent ToTal fixes with the "
          "model's prediction in an EKF localizes better than dead reckoning or triangulation alone.",
          _mquadrotor, _jquadrotor),
    Claim("App. A", "App. A", "J(s) = w1 F(s) - w2 G(s): weighting the communication cost G more (larger w2) trades "
          "detection F for communication energy.", _mtradeoff, _jtradeoff),
    Claim("§4.3.1", "4.3.1", "Example 4.3.1: the triangle pattern needs the minimum beacon density to give every point three "
          "beacons within d_max, and is the minimum-uncertainty pattern.", _mpatterns, _jpatterns),
    Claim("§5.4", "5.4", "Exploration over a shared tessellation (Eqs. 41-47); Example 5.4.1: P_v ~ N(mu, sigma), central "
          "points examined more often; the partition approximates R where not yet visited.", _madaptive, _jadaptive),
    Claim("§5.5.2", "5.5.2", "Mixed networks: static sensors on the highly informative region, robots cover the rest of "
          "the mission space.", _mresidual, _jresidual),
)


# ----------------------------------------------------------------------------------------------
# Running, the report and the table.
# ----------------------------------------------------------------------------------------------


def figure_number(figure: str) -> int | None:
    """The thesis's figure number of a claim's label ("42b" -> 42, "56 (2nd)" -> 56); None for a
    section claim's label ("§3.5.3", "App. A")."""
    match = re.match(r"\d+", figure)
    return int(match.group()) if match else None


def run_experiments(out: Path, seed: int, options: dict[str, dict]) -> tuple[dict[str, dict], dict[str, float]]:
    """Run the three experiments into ``out/<name>``; their metrics and wall seconds."""
    import importlib

    metrics, seconds = {}, {}
    for name, module in EXPERIMENTS.items():
        started = time.monotonic()
        metrics[name] = importlib.import_module(module).run(out=out / name, seed=seed, **options[name])
        seconds[name] = round(time.monotonic() - started, 1)
    return metrics, seconds


def evaluate(claim: Claim, ctx: Context) -> dict:
    """One claim's row: the statement, our numbers, what we get, the verdict and why."""
    started = time.monotonic()
    numbers = _plain(claim.measure(ctx))
    finding = claim.judge(numbers)
    seconds = round(time.monotonic() - started, 2)
    drawn = [f for f in claim.figures if (ctx.out / f).exists()]
    if claim.illustration and finding.verdict == "reproduced":
        if drawn:
            finding = finding._replace(reason=f"{finding.reason.rstrip('.')}. Our picture: {', '.join(drawn)}.")
        else:
            finding = Finding("differs", finding.ours, "our picture is not drawn in this run (figures off: "
                              f"{', '.join(claim.figures)}); the computed test passes - {finding.reason}")
    if finding.verdict not in VERDICTS:
        raise ValueError(f"Fig. {claim.figure}: verdict {finding.verdict!r} not in {VERDICTS}")
    if finding.verdict != "reproduced" and not finding.reason.strip():
        raise ValueError(f"Fig. {claim.figure}: {finding.verdict!r} needs a reason")
    number = figure_number(claim.figure)
    return {"figure": claim.figure, "number": number, "kind": "figure" if number is not None else "section",
            "section": claim.section,
            "thesis": claim.thesis, "ours": finding.ours, "verdict": finding.verdict, "reason": finding.reason,
            "numbers": numbers, "figures": drawn,
            "missing_figures": [f for f in claim.figures if not (ctx.out / f).exists()], "seconds": seconds}



def arguments(parser: argparse.ArgumentParser) -> None:
    """``swarm experiment thesis``'s options (``run``'s keywords)."""
    parser.add_argument("--quick", action="store_true", help="small sizes: a smoke test, not the thesis's numbers")

def run(out: Path, seed: int = 0, quick: bool = False) -> dict:
    """Run every experiment, evaluate every claim; write ``REPRODUCTION.md`` and ``reproduction.json``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    options = QUICK_OPTIONS if quick else FULL_OPTIONS
    started = time.monotonic()
    metrics, seconds = run_experiments(out, seed, options)
    ctx = Context(out, seed, metrics, options)
    claims_started = time.monotonic()
    claims = [evaluate(c, ctx) for c in CLAIMS + SECTION_CLAIMS]
    seconds["claims"] = round(time.monotonic() - claims_started, 1)
    seconds["total"] = round(time.monotonic() - started, 1)
    result = {
        "seed": seed, "quick": quick, "options": options, "seconds": seconds,
        "experiments": {name: f"{name}/metrics.json" for name in EXPERIMENTS},
        "counts": {v: sum(c["verdict"] == v for c in claims) for v in VERDICTS},
        "claims": claims,
    }
    (out / METRICS_FILE).write_text(json.dumps(result, indent=2, allow_nan=False))
    (out / REPORT_FILE).write_text(markdown(result))
    return result


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown(result: dict) -> str:
    """The reproduction report: settings, counts, then one table row per claim."""
    counts = ", ".join(f"{n} {v}" for v, n in result["counts"].items())
    size = "quick (small sizes, a smoke test)" if result["quick"] else "full (the experiments' defaults)"
    lines = [
        "# Reproduction of the thesis's chapter 6",
        "",
        f"Seed {result['seed']}, {size}; experiments took "
        + ", ".join(f"{k} {v} s" for k, v in result["seconds"].items() if k not in ("claims", "total"))
        + f", the claims {result['seconds']['claims']} s. Every number below was computed by this run "
        "(`launcher/lab/experiments/thesis.py`); each experiment's own metrics are in its folder's `metrics.json`.",
        "",
        f"**Verdicts:** {counts}.",
        "",
        "Verdicts: *reproduced* (the stated test passes), *corrected* (the thesis is wrong for a known reason; our "
        "number is the correct one), *differs* (our result differs; the reason says how and why), *not applicable* "
        "(nothing to compute). The thesis has two captions numbered 56: the second is \"56 (2nd)\". Fig. 37 "
        "(chapter 5) is added after the figures, then results of other sections that no ch. 6 figure shows, "
        "labelled by section (" + ", ".join(f"\"{c.figure}\"" for c in SECTION_CLAIMS) + ").",
        "",
        "| Fig. | § | thesis says | we get | verdict | why | our figures |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in result["claims"]:
        links = ", ".join(f"[{Path(f).stem}]({f})" for f in c["figures"])
        if c["missing_figures"]:
            links += (", " if links else "") + "not drawn: " + ", ".join(c["missing_figures"])
        lines.append(f"| {c['figure']} | {c['section']} | {_cell(c['thesis'])} | {_cell(c['ours'])} | "
                     f"**{c['verdict']}** | {_cell(c['reason'])} | {links or '-'} |")
    return "\n".join(lines) + "\n"


def format_table(metrics: dict) -> str:
    """A compact summary: the counts per verdict, then one line per figure."""
    lines = ["thesis reproduction: " + ", ".join(f"{n} {v}" for v, n in metrics["counts"].items())]
    for c in metrics["claims"]:
        ours = c["ours"] if len(c["ours"]) <= 110 else c["ours"][:107] + "..."
        label = f"Fig. {c['figure']}" if c.get("kind", "figure") == "figure" else c["figure"]
        lines.append(f"{label:<14}{c['verdict']:<16}{ours}")
    return "\n".join(lines)
