"""The three experiments' metrics and the direct computations several claims share."""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np

from beaconswarm.launcher.lab.thesis.claim import CIRCLE_MARGIN, NO_SLIP_RUNS, circumcircle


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
        centre, radius = circumcircle(b)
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
        centre, radius = circumcircle(beacons)
        gx, gy = np.meshgrid(self.grid_1mm, self.grid_1mm)
        return np.abs(np.hypot(gx - centre[0], gy - centre[1]) - radius) < width

    def line_variance(self, beacon_var, bearing_var) -> float:
        """Largest (var_x + var_y)/2 on the three Table 1 lines through two beacons, inside the
        unit square, at least CIRCLE_MARGIN from the circle and 0.02 m from the beacons."""
        from beaconswarm.agents.localization import params
        from beaconswarm.agents.localization.covariance import total_covariance
        from beaconswarm.agents.localization.geometry import bearings_to

        b = params.beacons_table1()
        centre, radius = circumcircle(b)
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
