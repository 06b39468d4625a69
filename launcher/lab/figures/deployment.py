"""PNG figures of the deployment experiment (in the spirit of Figs. 50-55). Matplotlib, Agg."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from beaconswarm.agents.deployment import consensus as cons  # noqa: E402
from beaconswarm.agents.deployment import params as P  # noqa: E402
from beaconswarm.agents.deployment.quality import point_variance  # noqa: E402

_NORM = LogNorm(1e-3, P.VARIANCE_CAP)


def _map(ax, points, variance, cfg, polygon):
    n = cfg.per_side
    img = np.minimum(variance, cfg.cap).reshape(n, n)  # the unit square fills its box
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    return ax.imshow(img, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), norm=_NORM, cmap="viridis")


def variance_maps(path: Path, growths: dict, cfg, polygon) -> None:
    """Final variance map of every strategy with its beacons (Figs. 51, 55)."""
    cols = -(-len(growths) // 2)
    fig, axes = plt.subplots(2, cols, figsize=(4.4 * cols, 8.5), constrained_layout=True, squeeze=False)
    for ax in axes.ravel()[len(growths):]:
        ax.set_visible(False)
    for ax, (name, g) in zip(axes.ravel(), growths.items()):
        im = _map(ax, g.points, g.variance, cfg, polygon)
        b = g.network.positions
        ax.scatter(b[:, 0], b[:, 1], c="w", s=12, edgecolors="k", linewidths=0.5)
        frac = np.mean(g.variance < cfg.threshold)
        ax.set_title(f"{name}: {len(b)} beacons, {frac:.1%} < {cfg.threshold:g} m$^2$")
        ax.set_aspect("equal")
    fig.colorbar(im, ax=axes, label="(var_x + var_y)/2  [m$^2$]", shrink=0.8)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def growth_steps(path: Path, g, cfg, polygon, panels: int = 6) -> None:
    """Algorithm 5 step by step: map before the step, designers, their candidates, agreed point."""
    steps = g.steps
    picks = np.unique(np.linspace(0, len(steps) - 1, panels).round().astype(int))
    fig, axes = plt.subplots(2, (len(picks) + 1) // 2, figsize=(4 * ((len(picks) + 1) // 2), 8), constrained_layout=True)
    n0 = len(g.network) - len(steps)
    for ax, k in zip(np.ravel(axes), picks):
        before = g.history[k - 1] if k > 0 else point_variance(
            g.points, g.network.positions[:n0], g.network.covariances[:n0], cfg.bearing_var, cfg.d_max)
        _map(ax, g.points, before, cfg, polygon)
        b = g.network.positions[: n0 + k]
        st = steps[k]
        ax.scatter(b[:, 0], b[:, 1], c="w", s=10, edgecolors="k", linewidths=0.5)
        d = g.network.positions[list(st.designers)]
        ax.scatter(d[:, 0], d[:, 1], c="m", s=40, label="designers")
        ax.scatter(st.candidates[:, 0], st.candidates[:, 1], c="c", s=20, marker="x", label="own candidates")
        ax.scatter(*st.position, c="lime", s=40, marker="*", label="agreed")
        ax.set_title(f"step {k + 1}")
        ax.set_aspect("equal")
    np.ravel(axes)[0].legend(loc="lower left", fontsize=7)
    for ax in np.ravel(axes)[len(picks):]:
        ax.axis("off")
    fig.savefig(path, dpi=72)
    plt.close(fig)


def quality_vs_beacons(path: Path, growths: dict, key: str) -> None:
    """Fraction below the threshold and mean variance against the number of beacons."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for name, g in growths.items():
        n = [r["beacons"] for r in g.trajectory]
        a.plot(n, [r[key] for r in g.trajectory], label=name)
        b.plot(n, [r["mean_variance"] for r in g.trajectory], label=name)
    a.set_xlabel("beacons")
    a.set_ylabel(key.replace("_", " ") + " m$^2$")
    b.set_xlabel("beacons")
    b.set_ylabel("mean variance (saturated) [m$^2$]")
    b.set_yscale("log")
    a.legend(fontsize=8)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def consensus_traces(path: Path, seed: int) -> None:
    """Both designers' estimates (x coordinate) over ticks, acknowledged vs plain averaging."""
    fig, axes = plt.subplots(1, len(P.CONSENSUS_LOSS), figsize=(12, 3.6), constrained_layout=True, sharey=True)
    a, b = np.array([0.2, 0.3]), np.array([0.8, 0.6])
    for ax, p in zip(axes, P.CONSENSUS_LOSS):
        rng = np.random.default_rng(seed + 3000)
        _, tr, _ = cons.simulate([cons.start(0, 1, a), cons.start(1, 0, b)], cons.step, p, rng, 30)
        _, nt, _ = cons.simulate([cons.NaiveState(0, 1, tuple(a)), cons.NaiveState(1, 0, tuple(b))], cons.naive_step, p, rng, 30)
        for i, c in enumerate(("tab:blue", "tab:orange")):
            ax.step(range(len(tr)), tr[:, i, 0], where="post", color=c, label=f"acknowledged, node {i}")
            ax.plot(range(len(nt)), nt[:, i, 0], ":", color=c, label=f"plain averaging, node {i}")
        ax.axhline(0.5 * (a[0] + b[0]), color="k", lw=0.5)
        ax.set_title(f"loss p = {p:g}")
        ax.set_xlabel("tick")
    axes[0].set_ylabel("x of the candidate [m]")
    axes[0].legend(fontsize=7)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def selection(path: Path, g, cfg, polygon) -> None:
    """Triangle grid with border beacons, all surveyed with sigma_B^2: best-triplet vs
    three-closest selection (Fig. 51)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6), constrained_layout=True)
    net = g.network
    for ax, rule in zip(axes, ("best", "closest")):
        v = point_variance(g.points, net.positions, cfg.beacon_var, cfg.bearing_var, cfg.d_max, rule=rule)
        im = _map(ax, g.points, v, cfg, polygon)
        ax.scatter(net.positions[:, 0], net.positions[:, 1], c="w", s=12, edgecolors="k", linewidths=0.5)
        ax.set_title(f"triangle grid, {rule} triplet: {np.mean(v < cfg.threshold):.1%} < {cfg.threshold:g}")
        ax.set_aspect("equal")
    fig.colorbar(im, ax=axes, label="m$^2$")
    fig.savefig(path, dpi=72)
    plt.close(fig)


def hops(path: Path, growths: dict, monte_carlo: dict | None = None) -> None:
    """Each beacon's own predicted variance against its hop count from the anchors, and the
    Monte Carlo mean squared error per hop of Algorithm 5's network."""
    fig, ax = plt.subplots(figsize=(6.5, 4.2), constrained_layout=True)
    jitter = np.random.default_rng(0)
    for name, g in growths.items():
        ax.scatter(g.network.hops + jitter.uniform(-0.2, 0.2, len(g.network)), g.network.variance(), s=8, label=name)
    if monte_carlo:
        h = sorted(int(k) for k in monte_carlo)
        ax.plot(h, [monte_carlo[str(k)]["empirical_mse"] for k in h], "k-", label="algorithm5, Monte Carlo |e|$^2$/2")
        ax.plot(h, [monte_carlo[str(k)]["predicted"] for k in h], "k--", label="algorithm5, first order (mean)")
    ax.set_yscale("log")
    ax.set_xlabel("hops from the anchors")
    ax.set_ylabel("beacon's own (var_x + var_y)/2 [m$^2$]")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=72)
    plt.close(fig)
