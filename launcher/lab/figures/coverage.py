"""PNG figures of the coverage experiment (matplotlib, Agg backend). Only ``experiment`` calls these."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from beaconswarm.agents.coverage.space import Grid  # noqa: E402


def _extent(g: Grid) -> tuple[float, float, float, float]:
    (x0, y0), (ny, nx), h = g.origin, g.shape, g.spacing
    return (x0, x0 + nx * h, y0, y0 + ny * h)


def _field(ax, g: Grid, values: np.ndarray, cmap: str = "viridis", **kw):
    return ax.imshow(np.asarray(values, float).reshape(g.shape), origin="lower", extent=_extent(g), cmap=cmap, **kw)


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def gradient_paths(path: Path, g: Grid, values: np.ndarray, runs, radius: float) -> None:
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 5))
    for k, (ax, run) in enumerate(zip(np.atleast_1d(axes), runs)):
        ax.contour(*np.meshgrid(np.unique(g.centres[:, 0]), np.unique(g.centres[:, 1])), values.reshape(g.shape), 12, cmap="Greys", linewidths=0.6)
        for i in range(run.positions.shape[1]):
            p = run.positions[:, i]
            ax.plot(p[:, 0], p[:, 1], "-", lw=1.5, label=f"robot {i + 1}")
            ax.plot(*p[0], "o", color="k", ms=4)
            ax.add_patch(plt.Circle(p[-1], radius, fill=False, ls="--", color="C%d" % i))
        ax.plot(0.8, 0.8, "r*", ms=10, label="global max of R")
        ax.set(xlim=(0, 1), ylim=(0, 1), aspect="equal", title=f"local gradient (Eq. 37), starts {k + 1}")
        ax.legend(loc="lower left", fontsize=8)
    _save(fig, path)


def model_snapshots(path: Path, g: Grid, snapshots: dict, robot: int, title: str) -> None:
    times = sorted(snapshots)
    if not times:
        return
    fig, axes = plt.subplots(1, len(times), figsize=(3.2 * len(times), 3.4))
    vmax = max(float(np.nanmax(snapshots[t][robot])) if np.any(np.isfinite(snapshots[t][robot])) else 1.0 for t in times)
    for ax, t in zip(np.atleast_1d(axes), times):
        _field(ax, g, snapshots[t][robot], vmin=0, vmax=vmax)
        ax.set(title=f"t = {t}", xticks=[], yticks=[])
    fig.suptitle(title)
    _save(fig, path)


def exploration_paths(path: Path, g: Grid, tess, runs: dict) -> None:
    fig, axes = plt.subplots(1, len(runs), figsize=(5 * len(runs), 5))
    for ax, (name, run) in zip(np.atleast_1d(axes), runs.items()):
        _field(ax, g, np.where(tess.labels >= 0, tess.labels % 10, np.nan), cmap="tab10", alpha=0.25)
        p = run.positions[:, 0]
        ax.plot(p[:, 0], p[:, 1], "k-", lw=0.6)
        ax.plot(tess.centroids[:, 0], tess.centroids[:, 1], "r.", ms=6)
        ax.set(xlim=(0, 1), ylim=(0, 1), aspect="equal", title=f"{name}: {len(p) - 1} iterations")
    _save(fig, path)


def visit_graph(path: Path, tess, graphs: dict) -> None:
    fig, axes = plt.subplots(1, len(graphs), figsize=(5 * len(graphs), 5))
    for ax, (name, (metrics, edges)) in zip(np.atleast_1d(axes), graphs.items()):
        c = tess.centroids
        top = max(edges.values()) if edges else 1
        for (a, b), count in edges.items():
            ax.plot(c[[a, b], 0], c[[a, b], 1], "-", color="0.4", lw=0.5 + 3.0 * count / top)
        sc = ax.scatter(c[:, 0], c[:, 1], c=metrics["visits"], s=120, cmap="plasma", zorder=3)
        fig.colorbar(sc, ax=ax, shrink=0.7, label="visits")
        ax.set(xlim=(0, 1), ylim=(0, 1), aspect="equal", title=f"{name}: {len(edges)} edges")
    _save(fig, path)


def visited_over_time(path: Path, curves: dict, cells: int, t_star: float) -> None:
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, curve in curves.items():
        ax.plot(curve, label=name)
    ax.axhline(cells, color="k", lw=0.6)
    if t_star <= 1.2 * max(len(c) for c in curves.values()):
        ax.axvline(t_star, color="r", ls="--", label="bound t*")
    ax.set(xlabel="iteration", ylabel="cells visited", title=f"visited cells (t* = {t_star:.0f})")
    ax.legend()
    _save(fig, path)


def lloyd_cells(path: Path, generators: dict, values: dict) -> None:
    fig, axes = plt.subplots(1, len(generators), figsize=(4 * len(generators), 4))
    for ax, (n, z) in zip(np.atleast_1d(axes), generators.items()):
        ax.plot(z[:, 0], z[:, 1], "k.")
        try:
            from scipy.spatial import Voronoi, voronoi_plot_2d

            mirrored = np.vstack([z, z * [-1, 1], z * [1, -1], [2, 0] + z * [-1, 1], [0, 2] + z * [1, -1]])
            voronoi_plot_2d(Voronoi(mirrored), ax=ax, show_points=False, show_vertices=False, line_width=0.6)
        except Exception:  # a degenerate diagram only loses the drawing, not the metric
            pass
        ax.set(xlim=(0, 1), ylim=(0, 1), aspect="equal", title=f"N = {n}, N*H = {values[n]:.4f}")
    _save(fig, path)


def mixed(path: Path, g: Grid, model: np.ndarray, residual: np.ndarray, sites: np.ndarray, robots: np.ndarray, radius: float) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    _field(axes[0], g, model)
    axes[0].plot(sites[:, 0], sites[:, 1], "w^", ms=7)
    axes[0].set(title="R-hat and static sensors")
    _field(axes[1], g, residual)
    axes[1].plot(robots[:, 0], robots[:, 1], "ro", ms=6)
    for r in robots:
        axes[1].add_patch(plt.Circle(r, radius, fill=False, ls="--", color="r"))
    axes[1].set(title="left for the robots: R-hat (1 - C_static), robots in red", xlim=(0, 1), ylim=(0, 1))
    _save(fig, path)


def weight_attenuated(path: Path, g: Grid, rhat: np.ndarray, weight: np.ndarray, robot: np.ndarray, neighbour: np.ndarray,
                      radius: float, peak: tuple[float, float]) -> None:
    """The thesis's second Fig. 56: robot 1's local R-hat, and the weight R-hat (1 - p_k) it
    integrates (Eq. 37) with the neighbour k within its sensing radius: the peak becomes a minimum."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    known = np.isfinite(rhat)
    vmax = float(np.nanmax(rhat)) if np.any(known) else 1.0
    titles = ("R-hat of robot 1 (local knowledge)", "weight R-hat (1 - p_k): neighbour within D")
    for ax, values, title in zip(axes, (rhat, weight), titles):
        image = _field(ax, g, values, vmin=0, vmax=vmax)
        ax.plot(*robot, "wo", ms=7, mec="k", label="robot 1")
        ax.add_patch(plt.Circle(robot, radius, fill=False, ls="--", color="w"))
        ax.plot(*neighbour, "rs", ms=6, mec="k", label="neighbour")
        ax.add_patch(plt.Circle(neighbour, radius, fill=False, ls=":", color="r"))
        ax.plot(*peak, "k+", ms=10, label=f"peak P2 {peak}")
        ax.set(xlim=(0, 1), ylim=(0, 1), aspect="equal", title=title)
        fig.colorbar(image, ax=ax, shrink=0.8)
    axes[0].legend(loc="lower left", fontsize=7)
    _save(fig, path)
