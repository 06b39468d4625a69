"""Figures of the localization experiment (Figs. 40-49 and the variance maps), written as PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from beaconswarm.agents.localization import params
from beaconswarm.agents.localization.covariance import variance_map


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _uncertain(beacon_var, n: int) -> np.ndarray:
    """(n,) bool: which beacons have a non-zero position variance (scalar, (n,) or (n, 2, 2))."""
    v = np.asarray(beacon_var, dtype=float)
    if v.ndim == 0:
        return np.full(n, bool(v != 0))
    return np.any(v.reshape(n, -1) != 0, axis=1)


def variance_map_figure(path: Path, beacons: np.ndarray, beacon_var, bearing_var, title: str, step: float = params.MAP_STEP) -> None:
    """A saturated mean-variance map over the unit square (Figs. 42-45).

    As in the thesis's Fig. 42, an uncertain beacon (non-zero position variance) is marked red and
    the exact ones plainly (white with a black edge); with no uncertain beacon all are plain."""
    plt = _pyplot()
    xs = np.arange(0.0, 1.0 + step / 2, step)
    vm = variance_map(beacons, xs, xs, beacon_var, bearing_var)
    fig, ax = plt.subplots(figsize=(5, 4.3))
    from matplotlib.colors import LogNorm

    shown = np.minimum(vm.mean, params.MAP_SATURATION)
    # Log scale: the variance spans many decades between the triangle's inside and the circle.
    floor = max(float(np.nanmin(shown)), params.MAP_SATURATION * 1e-6)
    image = ax.imshow(shown, origin="lower", extent=(0, 1, 0, 1), cmap="viridis", norm=LogNorm(vmin=floor, vmax=params.MAP_SATURATION))
    uncertain = _uncertain(beacon_var, len(beacons))
    if np.any(~uncertain):
        ax.scatter(beacons[~uncertain, 0], beacons[~uncertain, 1], c="white", edgecolors="black", s=30, marker="^",
                   label="exact beacon")
    if np.any(uncertain):
        ax.scatter(beacons[uncertain, 0], beacons[uncertain, 1], c="red", edgecolors="black", s=60, marker="^",
                   label="uncertain beacon")
    ax.legend(loc="upper right", fontsize=7)
    fig.colorbar(image, ax=ax, label="(var x + var y) / 2  [m$^2$], saturated at 1")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_all(out: Path, run, errors: dict[str, np.ndarray]) -> list[str]:
    """Write every figure into ``out``; returns the file names."""
    plt = _pyplot()
    names = []
    t1 = params.beacons_table1()
    for i in range(3):
        var = np.zeros(3)
        var[i] = params.BEACON_VAR
        name = f"variance_beacon_B{i + 1}.png"
        variance_map_figure(out / name, t1, var, 0.0, f"Fig. 42: B{i + 1} position variance {params.BEACON_VAR} m$^2$")
        names.append(name)
    for var, label in ((params.BEARING_VAR, "45"), (0.01, "44")):
        name = f"variance_bearing_{var:g}.png"
        variance_map_figure(out / name, t1, 0.0, var, f"Fig. {label}: bearing variance {var:g} rad$^2$")
        names.append(name)
    name = "variance_table2.png"
    variance_map_figure(out / name, params.beacons_table2(), 0.0, params.BEARING_VAR, "Table 2 beacons, bearing variance 0.001 rad$^2$")
    names.append(name)

    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.plot(*run.truth[:, :2].T, "k-o", ms=3, label="truth")
    for key, style in (("dead_reckoning", "b--"), ("total", "g:x"), ("ekf_covariance_trigger", "m-")):
        ax.plot(*run.estimates[key][:, :2].T, style, ms=4, label=key)
    b = params.beacons_table2()
    ax.scatter(b[:, 0], b[:, 1], c="red", marker="^", s=50, label="beacons")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 49: typical trajectory, one run", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "trajectory.png", dpi=90)
    plt.close(fig)
    names.append("trajectory.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    steps = np.arange(1, next(iter(errors.values())).shape[1] + 1)
    for key, err in errors.items():
        ax.plot(steps, np.sqrt(np.nanmean(err ** 2, axis=0)), label=key)
    for k in np.flatnonzero(run.updates["ekf_covariance_trigger"]):
        ax.axvline(k + 1, color="m", alpha=0.2)
    ax.set_xlabel("step")
    ax.set_ylabel("RMS position error [m]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 48: error per step (Monte Carlo RMS); lines: covariance-trigger updates of run 1", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "errors.png", dpi=90)
    plt.close(fig)
    names.append("errors.png")
    return names
