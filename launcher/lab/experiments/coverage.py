"""``swarm experiment coverage``: §6.3 of the thesis (Figs. 57-61) plus the CVT anchors.

* local gradient (Eq. 37), two robots, two pairs of starts: where they stop (Fig. 57);
  robot 1's R-hat and its weight R-hat (1 - p_k) with a neighbour within D (the 2nd Fig. 56);
* one robot exploring with F2 (Eq. 58) and with F3 (Eq. 59) over a CVT for 1000 iterations
  (and with F1, Eq. 41, whose interest does not grow):
  when every cell has been visited, how far it travelled, the visit graph (Figs. 58-61);
* Proposition 5.4.1's bound t*; N*H of Lloyd on the uniform unit square for N = 4, 16, 64;
* mixed coverage (§5.5), communication cost (App. A), iterative update (§5.4.2) as summaries.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from beaconswarm.agents.coverage import params as P
from beaconswarm.agents.coverage.communication import combined_objective, communication_cost, data_rates, delivery_costs
from beaconswarm.agents.coverage.density import drifting_density, peak_value, thesis_density
from beaconswarm.agents.coverage.exploration import visit_bound, visit_bound_with_travel
from beaconswarm.agents.coverage.iterative import greedy_placement, iterative_update
from beaconswarm.agents.coverage.mixed import place_static_sensors, residual_density
from beaconswarm.agents.coverage.objective import coverage_objective
from beaconswarm.agents.coverage.robot import CoverageContext
from beaconswarm.agents.coverage.simulate import first_all_visited, path_length, simulate
from beaconswarm.agents.coverage.space import Grid, MissionSpace, grid as make_grid
from beaconswarm.agents.coverage.voronoi import hexagonal_bound, quantization_cost, tessellate


def single_sensor_maxima(space: MissionSpace, g: Grid, values: np.ndarray, params: P.CoverageParams, step: float = 0.02) -> list[list[float]]:
    """Local maxima of F for one robot (Eq. 33 with N = 1) over positions on a ``step`` lattice."""
    from scipy.ndimage import maximum_filter

    xs = np.arange(step / 2, 1.0, step)
    F = np.array([[coverage_objective([[x, y]], values, g, params.sensing) for x in xs] for y in xs])
    peaks = np.nonzero(F == maximum_filter(F, size=5, mode="nearest"))
    return [[float(xs[ix]), float(xs[iy])] for iy, ix in zip(*peaks)]


def _gradient_runs(space: MissionSpace, g: Grid, tess, values: np.ndarray, params: P.CoverageParams, maxima, iterations: int):
    context = CoverageContext(space, g, tess, params, "gradient")
    out, runs = [], []
    peaks = np.array(maxima)
    for starts in P.GRADIENT_STARTS:
        run = simulate(starts, context, thesis_density, iterations, stop_when_all_stopped=True, snapshot_times=(0, 5, 10, 20, 40))
        final = run.positions[-1]
        nearest = [int(np.argmin(np.linalg.norm(peaks - p, axis=1))) for p in final]
        out.append(
            {
                "starts": [list(s) for s in starts],
                "converged_to": final.round(4).tolist(),
                "nearest_local_maximum": [peaks[i].tolist() for i in nearest],
                "distance_to_it": [float(np.linalg.norm(peaks[i] - p)) for i, p in zip(nearest, final)],
                "final_F": coverage_objective(final, values, g, params.sensing),
                "iterations": int(len(run.cells)),
                "stopped": bool(run.stopped[-1].all()),
                "reached_global": [bool(np.linalg.norm(p - np.array(P.GLOBAL_MAXIMUM)) < 0.06) for p in final],
            }
        )
        runs.append(run)
    return out, runs


def _attenuation(g: Grid, run, params: P.CoverageParams) -> tuple[dict, np.ndarray, np.ndarray]:
    """The thesis's second Fig. 56 at robot 1's last position of the first local-gradient run:
    its local R-hat and the weight R-hat (1 - p_k) of Eq. 37 (``sensing.joint_detection``) with a
    neighbour k placed on the peak P2 that robot 1 climbed, i.e. within its sensing radius D (in
    our runs the two robots never come that close by themselves). Numbers over robot 1's disk."""
    from beaconswarm.agents.coverage.sensing import joint_detection

    rhat = run.states[0].map.value
    robot = run.positions[-1, 0]
    peak = np.array(P.THESIS_PEAKS[1][0])
    weight = rhat * (1.0 - joint_detection(g.centres, peak[None], params.sensing))
    disk = (np.linalg.norm(g.centres - robot, axis=1) <= params.sensing.radius) & np.isfinite(rhat)
    at_peak = int(np.argmin(np.linalg.norm(g.centres - peak, axis=1)))
    numbers = {
        "robot": robot.round(4).tolist(), "neighbour": peak.tolist(),
        "distance": float(np.linalg.norm(robot - peak)), "D": params.sensing.radius,
        "rhat_at_peak": float(rhat[at_peak]), "rhat_disk_max": float(rhat[disk].max()),
        "weight_at_peak": float(weight[at_peak]), "weight_disk_min": float(weight[disk].min()),
        "weight_disk_max": float(weight[disk].max()),
    }
    return numbers, rhat, weight


def _exploration(space: MissionSpace, g: Grid, tess, params: P.CoverageParams, strategy: str, iterations: int):
    context = CoverageContext(space, g, tess, params, strategy)
    snaps = tuple(t for t in (25, 100, 250, iterations - 1) if 0 <= t < iterations)
    run = simulate([P.EXPLORATION_START], context, thesis_density, iterations, snapshot_times=snaps)
    visits = run.visits[:, 0]
    t_all = first_all_visited(run.visits, len(tess.areas))
    # a visit episode starts when the robot reaches a centroid it was not at on the step before
    starts = np.nonzero((visits >= 0) & (np.concatenate([[-2], visits[:-1]]) != visits))[0]
    sequence = visits[starts]
    edges: dict[tuple[int, int], int] = {}
    for a, b in zip(sequence[:-1], sequence[1:]):
        key = (int(min(a, b)), int(max(a, b)))
        edges[key] = edges.get(key, 0) + 1
    seen, visited_over_time = np.zeros(len(tess.areas), dtype=bool), []
    for v in visits:
        if v >= 0:
            seen[v] = True
        visited_over_time.append(int(seen.sum()))
    metrics = {
        "cells": int(len(tess.areas)),
        "visited_cells": int(seen.sum()),
        "all_visited_at": t_all,
        "travel": path_length(run.positions, t_all) if t_all is not None else None,
        "total_travel": path_length(run.positions),
        "visits": np.bincount(sequence, minlength=len(tess.areas)).tolist(),
        "iterations_in_cell": np.bincount(run.cells[:, 0], minlength=len(tess.areas)).tolist(),
        "distinct_edges": int(len(edges)),
        "model_known_fraction": float(np.count_nonzero(run.states[0].map.known & g.free) / np.count_nonzero(g.free)),
    }
    return metrics, run, edges, visited_over_time


def _team_exploration(space: MissionSpace, g: Grid, tess, params: P.CoverageParams, iterations: int) -> dict:
    """Two F3 robots from opposite corners that merge maps on encounter (radio range 2D)."""
    from beaconswarm.agents.coverage.maps import maps_equal, merge

    context = CoverageContext(space, g, tess, params, "F3")
    run = simulate(P.TEAM_STARTS, context, thesis_density, iterations)
    a, b = run.states[0].map, run.states[1].map
    return {
        "starts": [list(s) for s in P.TEAM_STARTS],
        "all_visited_at": first_all_visited(run.visits, len(tess.areas)),
        "travel": path_length(run.positions, first_all_visited(run.visits, len(tess.areas))),
        "visited_known_to_each": [int(np.count_nonzero(m.visited >= 0)) for m in (a, b)],
        "merge_commutes": maps_equal(merge(a, b), merge(b, a)),
    }


def _lloyd(seed: int, restarts: int, points_per_side: int) -> tuple[dict, dict]:
    g = make_grid(MissionSpace.unit_square(), 1.0 / points_per_side)
    result, generators = {}, {}
    for n in P.LLOYD_SIZES:
        best, best_z = np.inf, None
        for r in range(restarts):
            tess = tessellate(g, n, np.random.default_rng([seed, n, r]), iterations=1000)
            nh = quantization_cost(tess.generators, g)
            if nh < best:
                best, best_z = nh, tess.generators
        result[str(n)] = best
        generators[str(n)] = best_z
    return result, generators


def run(out: Path, seed: int = 0, iterations: int | None = None, lloyd_restarts: int = 3, lloyd_grid: int = P.LLOYD_GRID, figures: bool = True) -> dict:
    """Run the experiment, write ``out/metrics.json`` and PNG figures, return the metrics."""
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    params = P.DEFAULT
    iterations = params.exploration.iterations if iterations is None else iterations
    if iterations < 1 or lloyd_restarts < 1 or lloyd_grid < 10:
        raise ValueError(f"need iterations >= 1, lloyd_restarts >= 1, lloyd_grid >= 10; got {iterations}, {lloyd_restarts}, {lloyd_grid}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)

    space = MissionSpace.unit_square()
    g = make_grid(space, params.grid_spacing)
    values = np.where(g.free, thesis_density(g.centres), 0.0)
    tess = tessellate(g, params.exploration.cells, rng, params.exploration.lloyd_iterations)
    maxima = single_sensor_maxima(space, g, values, params)

    gradient, gradient_runs = _gradient_runs(space, g, tess, values, params, maxima, P.GRADIENT_ITERATIONS)
    attenuation, rhat1, weight1 = _attenuation(g, gradient_runs[0], params)
    f1 = _exploration(space, g, tess, params, "F1", iterations)[0]
    f2, run2, edges2, seen2 = _exploration(space, g, tess, params, "F2", iterations)
    f3, run3, edges3, seen3 = _exploration(space, g, tess, params, "F3", iterations)
    team = _team_exploration(space, g, tess, params, iterations)
    r_bar = peak_value()
    t_star = visit_bound(tess.areas, r_bar, g.area)
    t_travel = {
        name: visit_bound_with_travel(tess.areas, r_bar, g.area, space.diameter, params.motion.max_step, name)
        for name in ("F2", "F3")
    }
    lloyd, lloyd_z = _lloyd(seed, lloyd_restarts, lloyd_grid)

    model = run3.states[0].map.value
    sites, achieved = place_static_sensors(model, g, params.r_min, params.coverage_threshold, params.range_sensor)
    residual = residual_density(model, g, sites, params.range_sensor)
    mixed_robots = greedy_placement(residual, g, P.MIXED_ROBOTS, params.sensing)
    # §5.5.2 distributed alternative: the robots climb Eq. 37 on the residual from the sites where
    # they dropped the peak sensors; and the same controller refining greedy's placement
    from beaconswarm.agents.coverage.residual import compare_with_greedy, deployment_starts, residual_controller

    controller_starts = deployment_starts(sites, P.MIXED_ROBOTS)
    controller = residual_controller(controller_starts, residual, g, space, params.sensing, params.motion)
    versus_greedy = compare_with_greedy(controller, residual, g, params.sensing, greedy=mixed_robots)
    refined = residual_controller(mixed_robots, residual, g, space, params.sensing, params.motion)
    final = np.array(gradient[0]["converged_to"])
    rates = data_rates(final, values, g, params.sensing, bits_per_detection=1000.0)
    costs = delivery_costs(final, np.zeros(2), params.energy)
    G = communication_cost(rates, costs)
    iterative_context = CoverageContext(space, g, tess, params, "F3")
    iterative = iterative_update(iterative_context, drifting_density(), [P.EXPLORATION_START], phases=3, explore_iterations=max(iterations // 3, 1))

    metrics = {
        "seed": seed,
        "parameters": {
            "D": params.sensing.radius, "p0": params.sensing.p0, "lambda": params.sensing.lam,
            "grid_spacing": params.grid_spacing, "cells": params.exploration.cells,
            "iterations": iterations, "memory": params.exploration.memory, "max_step": params.motion.max_step,
        },
        "single_robot_local_maxima": maxima,
        "gradient": {**gradient[0], "configurations": gradient},
        "attenuation": attenuation,
        "F1": f1,
        "F2": f2,
        "F3": f3,
        "F3_two_robots": team,
        "bound_t_star": t_star,
        "bound_t_star_with_travel": t_travel,
        "R_bar": r_bar,
        "cell_areas": [float(tess.areas.min()), float(tess.areas.max())],
        "lloyd": lloyd,
        "lloyd_reference": {"square_lattice": 1.0 / 6.0, "hexagonal_bound": hexagonal_bound(), "restarts": lloyd_restarts, "grid": lloyd_grid},
        "mixed": {
            "R_MIN": params.r_min, "C_th": params.coverage_threshold, "static_sensors": sites.round(4).tolist(),
            "min_coverage_informative": achieved,
            "residual_mass_fraction": float(residual.sum() / max(np.nansum(np.where(g.free, np.nan_to_num(model), 0)), 1e-12)),
            "robots": mixed_robots.round(4).tolist(),
            "R_hat_at_robots": g.interpolate(model, mixed_robots).tolist(),
            "F_residual_robots": coverage_objective(mixed_robots, residual, g, params.sensing),
            "controller_starts": controller_starts.round(4).tolist(),
            "controller_robots": controller.positions[-1].round(4).tolist(),
            "controller_iterations": controller.iterations,
            "controller_converged": controller.converged,
            "controller_final_gradient_norm": float(np.linalg.norm(controller.gradients[-1], axis=1).max()),
            "F_residual_controller": versus_greedy["F_controller"],
            "F_residual_controller_over_greedy": versus_greedy["ratio"],
            "greedy_then_controller_robots": refined.positions[-1].round(4).tolist(),
            "greedy_then_controller_iterations": refined.iterations,
            "F_residual_greedy_then_controller": float(refined.F[-1]),
        },
        "communication": {
            "base": [0.0, 0.0], "bits_per_detection": 1000.0, "G": G,
            "F": gradient[0]["final_F"], "J": combined_objective(gradient[0]["final_F"], G, 1.0, 1e3),
            "weights": [1.0, 1e3],
        },
        "iterative": iterative,
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    if figures:
        from beaconswarm.launcher.lab.figures import coverage as fig

        fig.gradient_paths(out / "gradient_paths.png", g, values, gradient_runs, params.sensing.radius)
        fig.weight_attenuated(out / "weight_attenuated.png", g, rhat1, weight1, np.array(attenuation["robot"]),
                              np.array(attenuation["neighbour"]), params.sensing.radius, P.THESIS_PEAKS[1][0])
        fig.model_snapshots(out / "rhat_gradient_robot1.png", g, gradient_runs[0].snapshots, robot=0, title="R-hat of robot 1, local gradient")
        fig.model_snapshots(out / "rhat_F3.png", g, run3.snapshots, robot=0, title="R-hat, F3 exploration")
        fig.exploration_paths(out / "exploration_paths.png", g, tess, {"F2": run2, "F3": run3})
        fig.visit_graph(out / "visit_graph.png", tess, {"F2": (f2, edges2), "F3": (f3, edges3)})
        fig.visited_over_time(out / "visited_cells.png", {"F2": seen2, "F3": seen3}, len(tess.areas), t_star)
        fig.lloyd_cells(out / "lloyd.png", lloyd_z, lloyd)
        fig.mixed(out / "mixed.png", g, model, residual, sites, mixed_robots, params.sensing.radius)
    return metrics


def format_table(metrics: dict) -> str:
    gr, f2, f3, ll = metrics["gradient"], metrics["F2"], metrics["F3"], metrics["lloyd"]
    lines = ["coverage (thesis §6.3)", ""]
    for i, c in enumerate(gr["configurations"]):
        ends = ", ".join(f"({x:.3f}, {y:.3f})" for x, y in c["converged_to"])
        lines.append(f"gradient config {i + 1}: stops at {ends}   F = {c['final_F']:.4f}   reached (0.8, 0.8): {c['reached_global']}")
    lines.append("")
    lines.append(f"{'':6}{'cells':>7}{'visited':>9}{'all visited at':>16}{'travel (m)':>12}{'total (m)':>11}{'visits':>8}{'R-hat known':>13}")
    for name, m in (("F1", metrics["F1"]), ("F2", f2), ("F3", f3)):
        travel = "-" if m["travel"] is None else f"{m['travel']:.2f}"
        lines.append(f"{name:6}{m['cells']:>7}{m['visited_cells']:>9}{'never' if m['all_visited_at'] is None else str(m['all_visited_at']):>16}{travel:>12}{m['total_travel']:>11.2f}{sum(m['visits']):>8}{m['model_known_fraction']:>13.1%}")
    team = metrics["F3_two_robots"]
    lines.append(
        f"F3, two robots merging maps: all visited at {team['all_visited_at']}, "
        f"cells each robot knows visited: {team['visited_known_to_each']}"
    )
    tt = metrics["bound_t_star_with_travel"]
    lines.append(
        f"Proposition 5.4.1 bound t* = {metrics['bound_t_star']:.0f} iterations (R-bar = {metrics['R_bar']:.3f}); "
        f"with travel time: F2 {tt['F2']:.0f}, F3 {tt['F3']:.0f}"
    )
    lines.append("")
    ref = metrics["lloyd_reference"]
    lines.append("Lloyd, uniform unit square: " + "  ".join(f"N={n}: N*H={v:.4f}" for n, v in ll.items()))
    lines.append(f"  square lattice 1/6 = {ref['square_lattice']:.4f}, hexagonal bound = {ref['hexagonal_bound']:.4f}")
    mx, cm = metrics["mixed"], metrics["communication"]
    lines.append(f"mixed: {len(mx['static_sensors'])} static sensors, min coverage of R-hat > {mx['R_MIN']}: {mx['min_coverage_informative']:.3f} (C_th {mx['C_th']})")
    lines.append(f"  {len(mx['robots'])} robots on the rest, at R-hat = " + ", ".join(f"{r:.2f}" for r in mx["R_hat_at_robots"]))
    lines.append(f"communication: G = {cm['G']:.3e} J, J = F - 1e3 G = {cm['J']:.4f}")
    it = metrics["iterative"]
    lines.append("iterative update: " + "; ".join(
        f"t={e['t']}: model err {e['model_error']:.3f}, F {e['F_updated']:.3f}" + ("" if e["F_stale"] is None else f" (stale {e['F_stale']:.3f})")
        for e in it))
    return "\n".join(lines)
