"""Results the thesis discusses outside ch. 6's figures (§3.5.3, App. A, §4.3.1, §5.4, §5.5.2):
``measure_<name>(ctx)`` and ``judge_<name>(numbers)``."""

from __future__ import annotations

import numpy as np

from beaconswarm.launcher.lab.thesis.claim import Finding, PATTERN_DENSITY, PATTERN_SAMPLES, TRADEOFF_ENERGY, TRADEOFF_MOTION, TRADEOFF_START
from beaconswarm.launcher.lab.thesis.context import Context


# Section claims: results the thesis discusses outside ch. 6's figures ---------------------------


def measure_quadrotor(ctx: Context) -> dict:
    from beaconswarm.agents.localization.quadrotor import monte_carlo

    r = monte_carlo(ctx.options["sections"]["quadrotor_runs"], seed=ctx.seed)
    per_step = {k: np.sqrt(np.mean(e ** 2, axis=0)) for k, e in r.errors.items()}
    return {"runs": r.runs, "steps": int(r.errors["ekf"].shape[1]), "rmse": r.rmse, "fixes_arrived": r.arrived,
            "fixes_fused": r.fused, "mean_nees": float(np.mean(r.ekf_nees)),
            "steps_ekf_best": float(np.mean((per_step["ekf"] < per_step["dead_reckoning"]) & (per_step["ekf"] < per_step["total"])))}


def judge_quadrotor(n: dict) -> Finding:
    e = n["rmse"]
    ours = (f"figure-eight, {n['runs']} Monte Carlo runs of {n['steps']} steps, Table 2 beacons, a fix arriving with "
            f"probability 0.5 ({n['fixes_arrived']:.1f} usable per run, {n['fixes_fused']:.1f} fused): position RMSE "
            f"dead reckoning {e['dead_reckoning']:.3f} m, ToTal alone {e['total']:.3f} m, EKF {e['ekf']:.4f} m; the EKF "
            f"is best at {n['steps_ekf_best']:.0%} of the steps; mean NEES {n['mean_nees']:.2f} (5 dof)")
    if e["ekf"] < e["dead_reckoning"] and e["ekf"] < e["total"]:
        return Finding("reproduced", ours, "test: the EKF's RMSE is below both dead reckoning's and ToTal alone's "
                       f"({e['ekf'] / min(e['dead_reckoning'], e['total']):.2f} of the better one)")
    return Finding("differs", ours, "the EKF does not beat both dead reckoning and ToTal alone on the quadrotor")


def measure_tradeoff(ctx: Context) -> dict:
    from dataclasses import replace

    from beaconswarm.agents.coverage.params import DEFAULT, MotionParams, RadioEnergyParams
    from beaconswarm.agents.coverage.tradeoff import tradeoff_curve

    o = ctx.options["sections"]
    c = tradeoff_curve(o["omega2"], np.array(TRADEOFF_START), 1.0, o["ascent_steps"],
                       energy=RadioEnergyParams(**TRADEOFF_ENERGY), params=replace(DEFAULT, motion=MotionParams(**TRADEOFF_MOTION)))
    return {"omega2": c.omega2, "F": c.F, "G": c.G, "J": c.J, "mean_hops": c.hops, "steps": o["ascent_steps"],
            "robots": len(TRADEOFF_START)}


def judge_tradeoff(n: dict) -> Finding:
    ours = (f"J(s) = F - w2 G, {n['robots']} robots from the same start, base (0, 0), {n['steps']} ascent steps; final "
            + "; ".join(f"w2 {w:g}: F {f:.3f}, G {g:.4f}" for w, f, g in zip(n["omega2"], n["F"], n["G"])))
    f_down, g_down = bool(np.all(np.diff(n["F"]) <= 0)), bool(np.all(np.diff(n["G"]) <= 0))
    if f_down and g_down and n["F"][-1] < n["F"][0] and n["G"][-1] < n["G"][0]:
        return Finding("reproduced", ours, "test: the final F and G are non-increasing as w2 grows (detection traded for "
                       "communication energy) and both fall overall")
    return Finding("differs", ours, f"F non-increasing in w2: {'yes' if f_down else 'no'}; G non-increasing: "
                   f"{'yes' if g_down else 'no'}")


def measure_patterns(ctx: Context) -> dict:
    from beaconswarm.agents.deployment import params as DP
    from beaconswarm.agents.deployment.patterns import PATTERNS, coverage_density, quality_versus_density

    c = quality_versus_density(densities=(PATTERN_DENSITY,), per_side=PATTERN_SAMPLES)
    return {"patterns": list(PATTERNS), "d_max": DP.D_MAX,
            "coverage_density": [coverage_density(name, DP.D_MAX) for name in PATTERNS],
            "density": PATTERN_DENSITY, "U": c.U[:, 0], "mean_variance": c.mean_variance[:, 0], "covered": c.covered[:, 0]}


def judge_patterns(n: dict) -> Finding:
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


def measure_adaptive(ctx: Context) -> dict:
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


def judge_adaptive(n: dict) -> Finding:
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


def measure_residual(ctx: Context) -> dict:
    mixed = ctx.cov["mixed"]
    return {k: mixed[k] for k in ("F_residual_robots", "F_residual_controller", "F_residual_controller_over_greedy",
                                      "controller_iterations", "controller_converged", "F_residual_greedy_then_controller")}


def judge_residual(n: dict) -> Finding:
    ours = (f"F on the residual R-hat (1 - C_static): greedy placement {n['F_residual_robots']:.5f}; the distributed "
            f"gradient controller from the peak sites {n['F_residual_controller']:.5f} ({n['F_residual_controller_over_greedy']:.3f} "
            f"of greedy, {n['controller_iterations']} iterations, converged: {n['controller_converged']}); greedy then the "
            f"controller {n['F_residual_greedy_then_controller']:.5f}")
    if n["F_residual_controller_over_greedy"] >= 0.99 and n["F_residual_greedy_then_controller"] >= n["F_residual_robots"]:
        return Finding("reproduced", ours, "test: robots that only know their neighbours (Eq. 37 on the residual density) reach "
                       ">= 99 % of the centralized greedy placement, and improve on it when started there (the thesis "
                       "states the scheme, Sec. 5.5.2, with no ch. 6 result to compare)")
    return Finding("differs", ours, "the distributed controller falls more than 1 % short of greedy placement")
