"""``swarm bench coverage``: one gradient step and one Lloyd step against N and grid size.

Every row is measured beside a dense reference in the same run. The gradient runs at a fixed
density (one robot per (2D)^2, the square's side grows as sqrt N), where the local gradient
(Eq. 37 with a KD-tree for B_i) should cost the same per robot for every N.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from beaconswarm.agents.coverage.objective import dense_gradient, disk_quadrature, gradient_step, neighbour_lists
from beaconswarm.agents.coverage.params import DEFAULT
from beaconswarm.agents.coverage.space import MissionSpace, grid as make_grid
from beaconswarm.agents.coverage.voronoi import lloyd_step

DENSE_GRADIENT_MAX_N = 100
DENSE_LLOYD_MAX_PAIRS = 10_000_000  # M * N distances in memory at once


def _best_time(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm-up: caches, first-touch allocations
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return float(best)


def _uniform(points: np.ndarray) -> np.ndarray:
    return np.ones(len(points))


def gradient_rows(sizes: tuple[int, ...], repeat: int, seed: int = 0, dense_max_n: int = DENSE_GRADIENT_MAX_N) -> list[dict]:
    sensing = DEFAULT.sensing
    area_per_robot = (2.0 * sensing.radius) ** 2
    rows = []
    for n in sizes:
        side = float(np.sqrt(n * area_per_robot))
        space = MissionSpace.polygon(((0, 0), (side, 0), (side, side), (0, side)))
        positions = np.random.default_rng([seed, n]).uniform(0.0, side, size=(n, 2))
        local = _best_time(lambda: gradient_step(positions, _uniform, space, sensing), repeat)
        q = disk_quadrature(sensing)
        nodes = len(q.weights) + len(q.rim_weights)
        pairs = sum(len(b) for b in neighbour_lists(positions, sensing))
        row = {
            "N": n,
            "side_m": side,
            "local_s": local,
            "local_per_robot_us": 1e6 * local / n,
            # node x sensor evaluations of the local gradient: the cost model, free of timing noise
            "local_work_per_robot": nodes * (n + pairs) / n,
        }
        if n <= dense_max_n:
            dense = _best_time(lambda: dense_gradient(positions, _uniform, space, sensing), repeat)
            a = gradient_step(positions, _uniform, space, sensing)
            b = dense_gradient(positions, _uniform, space, sensing)
            row.update(
                dense_s=dense,
                dense_over_local=dense / local,
                max_abs_difference=float(np.max(np.abs(a - b))),
            )
        rows.append(row)
    return rows


def lloyd_rows(sizes: tuple[int, ...], grids: tuple[int, ...], repeat: int, seed: int = 0) -> list[dict]:
    rows = []
    for points_per_side in grids:
        g = make_grid(MissionSpace.unit_square(), 1.0 / points_per_side)
        for n in sizes:
            z = np.random.default_rng([seed, n]).uniform(0.0, 1.0, size=(n, 2))
            kd = _best_time(lambda: lloyd_step(z, g), repeat)
            row = {"grid_points": len(g.centres), "N": n, "kdtree_s": kd}
            if len(g.centres) * n <= DENSE_LLOYD_MAX_PAIRS:
                dense = _best_time(lambda: lloyd_step(z, g, dense=True), repeat)
                same = np.allclose(lloyd_step(z, g)[0], lloyd_step(z, g, dense=True)[0])
                row.update(dense_s=dense, dense_over_kdtree=dense / kd, same_result=bool(same))
            rows.append(row)
    return rows


def run(quick: bool = False) -> dict:
    """Measure; ``quick`` uses small sizes (a few seconds)."""
    if quick:
        gradient = gradient_rows((10, 30, 100), repeat=1, dense_max_n=30)
        lloyd = lloyd_rows((10, 100), (100,), repeat=1)
    else:
        gradient = gradient_rows((10, 30, 100, 300, 1000), repeat=3)
        lloyd = lloyd_rows((10, 100, 1000), (100, 200, 400), repeat=3)
    per_robot = [r["local_per_robot_us"] for r in gradient]
    work = [r["local_work_per_robot"] for r in gradient]
    return {
        "local_work_per_robot_ratio_largest_to_smallest": work[-1] / work[0],
        "quick": quick,
        "gradient": gradient,
        "lloyd": lloyd,
        # linear in N at fixed density <=> the per-robot cost stays flat
        "local_per_robot_ratio_largest_to_smallest": per_robot[-1] / per_robot[0],
    }


def format_table(result: dict) -> str:
    lines = ["gradient step (Eq. 37), fixed density: one robot per (2D)^2", ""]
    lines.append(f"{'N':>6}{'local (ms)':>12}{'per robot (us)':>16}{'evals/robot':>13}{'dense (ms)':>12}{'dense/local':>13}{'max |diff|':>12}")
    for r in result["gradient"]:
        dense = f"{1e3 * r['dense_s']:>12.2f}{r['dense_over_local']:>13.1f}{r['max_abs_difference']:>12.1e}" if "dense_s" in r else f"{'-':>12}{'-':>13}{'-':>12}"
        lines.append(f"{r['N']:>6}{1e3 * r['local_s']:>12.2f}{r['local_per_robot_us']:>16.1f}{r['local_work_per_robot']:>13.0f}{dense}")
    lines.append(
        f"per-robot cost, largest N / smallest N: time {result['local_per_robot_ratio_largest_to_smallest']:.2f}, "
        f"node-sensor evaluations {result['local_work_per_robot_ratio_largest_to_smallest']:.2f} (1 = linear in N)"
    )
    lines.append("")
    lines.append("Lloyd step: KD-tree + bincount vs dense (M x N) argmin")
    lines.append(f"{'grid':>8}{'N':>6}{'kd-tree (ms)':>14}{'dense (ms)':>12}{'dense/kd':>10}{'same':>6}")
    for r in result["lloyd"]:
        dense = f"{1e3 * r['dense_s']:>12.2f}{r['dense_over_kdtree']:>10.1f}{str(r['same_result']):>6}" if "dense_s" in r else f"{'-':>12}{'-':>10}{'-':>6}"
        lines.append(f"{r['grid_points']:>8}{r['N']:>6}{1e3 * r['kdtree_s']:>14.2f}{dense}")
    return "\n".join(lines)
