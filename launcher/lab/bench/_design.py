"""`swarm bench deployment`: time of one candidate design and of the whole experiment.

One design (Algorithm 4 or 5: variance map over Omega-bar + minimization, coarse-to-fine) is
timed beside two brute-force alternatives measured in the same run — the objective on a 1 mm
lattice over the bounding box of Omega-bar, and the thesis's 1 mm `variance_map` of all of
Omega (10^6 points) masked to Omega-bar — and against the 50 ms budget of one beacon tick.
CPU time (process_time) decides the budget: on a shared machine wall time measures the load.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment.design import acceptable, design_candidate, objective
from beaconswarm.agents.localization import variance_map

def _median_time(fn, repeats: int) -> tuple[float, float]:
    """Median (wall, CPU) seconds of `fn`: on a shared machine the CPU time is the cost itself."""
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return float(np.median(wall)), float(np.median(cpu))


def brute_force(triplet, covariances, taken, polygon, d_max, bearing_var, separation, algorithm, spacing=1e-3):
    """The objective on a `spacing` lattice over Omega-bar's bounding box; returns (point, value)."""
    a, b = np.asarray(triplet, dtype=float)[:2]
    lo, hi = np.maximum(a, b) - d_max, np.minimum(a, b) + d_max
    xs = np.arange(lo[0], hi[0] + spacing / 2, spacing)
    ys = np.arange(lo[1], hi[1] + spacing / 2, spacing)
    pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    pts = pts[acceptable(pts, a, b, triplet[2], taken, polygon, d_max, separation)]
    obj = objective(pts, triplet, covariances, bearing_var, algorithm)[0]
    i = int(np.argmin(obj))
    return pts[i], float(obj[i]), len(pts)


def full_map(triplet, covariances, taken, polygon, d_max, bearing_var, separation, algorithm, spacing=1e-3):
    """The thesis's way: `variance_map` of the triplet over all of Omega, then the best of Omega-bar."""
    lo, hi = np.min(polygon, axis=0), np.max(polygon, axis=0)
    xs = np.arange(lo[0] + spacing / 2, hi[0], spacing)
    ys = np.arange(lo[1] + spacing / 2, hi[1], spacing)
    vm = variance_map(np.asarray(triplet, dtype=float), xs, ys, covariances, bearing_var).mean
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    ok = acceptable(pts, *np.asarray(triplet, dtype=float), taken, polygon, d_max, separation)
    obj = vm.ravel().copy()
    if algorithm == 5:
        obj = obj / np.linalg.norm(pts - np.asarray(triplet, dtype=float)[0], axis=1)
    obj[~ok] = np.inf
    i = int(np.argmin(obj))
    return pts[i], float(obj[i])


def run(quick: bool = False) -> dict:
    """Time designs and the experiment; `quick` uses small sizes (a smoke run of a few seconds)."""
    polygon = poly_.validate_polygon(poly_.UNIT_SQUARE)
    anchors = np.asarray(P.ANCHORS)
    tri = anchors[[0, 1, 2]]
    args = (tri, P.BEACON_VAR, anchors, polygon, P.D_MAX, P.BEARING_VAR, P.SEPARATION)
    repeats = 3 if quick else 20
    result: dict = {"tick_budget_ms": P.TICK_BUDGET_S * 1e3}
    for alg in (4, 5):
        design_candidate(*args, algorithm=alg)  # warm-up: imports and first-call costs out of the timing
        t_design, c_design = _median_time(lambda: design_candidate(*args, algorithm=alg), repeats)
        spacing = 5e-3 if quick else 1e-3
        t_brute, c_brute = _median_time(lambda: brute_force(*args, algorithm=alg, spacing=spacing), 1 if quick else 3)
        t_map, c_map = _median_time(lambda: full_map(*args, algorithm=alg, spacing=spacing), 1)
        bp, bv, n = brute_force(*args, algorithm=alg, spacing=spacing)
        d = design_candidate(*args, algorithm=alg)
        result[f"algorithm{alg}"] = {
            "design_ms": t_design * 1e3,
            "design_cpu_ms": c_design * 1e3,
            "evaluations": d.evaluations,
            "brute_force_ms": t_brute * 1e3,
            "brute_force_cpu_ms": c_brute * 1e3,
            "brute_force_points": n,
            "full_map_cpu_ms": c_map * 1e3,
            "full_map_points": int(round(1.0 / spacing)) ** 2,
            "full_map_speedup_cpu": c_map / max(c_design, 1e-9),
            "brute_force_spacing_m": spacing,
            "speedup_cpu": c_brute / max(c_design, 1e-9),
            "within_tick": c_design <= P.TICK_BUDGET_S,
            "objective": d.objective,
            "brute_force_objective": bv,
        }
    from beaconswarm.launcher.lab.experiments import deployment as experiment

    per_side, budget = (30, 20) if quick else (P.GRID_POINTS, P.BUDGET)
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        experiment.run(Path(tmp), seed=0, per_side=per_side, budget=budget, figures=not quick)
        result["experiment_s"] = time.perf_counter() - t0
        result["experiment_cpu_s"] = time.process_time() - c0
    result["experiment_per_side"] = per_side
    result["experiment_budget"] = budget
    return result


def format_table(result: dict) -> str:
    """The timings as a text table (CPU time decides the tick budget; wall time beside it)."""
    lines = [
        f"{'design':<11} {'cpu ms':>7} {'wall ms':>8} {'evals':>6} {'lens grid ms':>13} {'points':>7} {'speedup':>8}"
        f" {'full map ms':>12} {'points':>8}  cpu <= {result['tick_budget_ms']:.0f} ms"
    ]
    for alg in (4, 5):
        r = result[f"algorithm{alg}"]
        lines.append(
            f"algorithm{alg:<2} {r['design_cpu_ms']:>7.2f} {r['design_ms']:>8.2f} {r['evaluations']:>6d} "
            f"{r['brute_force_cpu_ms']:>13.1f} {r['brute_force_points']:>7d} {r['speedup_cpu']:>7.1f}x "
            f"{r['full_map_cpu_ms']:>12.1f} {r['full_map_points']:>8d}  "
            f"{'yes' if r['within_tick'] else 'NO'}"
        )
    lines.append(
        f"whole experiment ({result['experiment_per_side']}x{result['experiment_per_side']} points, "
        f"budget {result['experiment_budget']}): {result['experiment_cpu_s']:.1f} s CPU, {result['experiment_s']:.1f} s wall"
    )
    return "\n".join(lines)
