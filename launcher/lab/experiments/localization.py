"""The thesis's localization experiments (Sec. 6.1): dead reckoning, ToTal, intermittent EKF.

``run`` is the driver of ``swarm experiment localization``: it simulates ``runs`` Monte Carlo
runs of the typical trajectory (Sec. 6.1.1) among the Table 2 beacons, compares the estimators,
compares the multi-beacon estimators, and writes ``metrics.json`` and the figures.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import NamedTuple

import numpy as np

from beaconswarm.agents.localization import params
from beaconswarm.agents.localization.covariance import total_covariance_unscented
from beaconswarm.agents.localization.ekf import IntermittentEKF, covariance_trigger, error_trigger
from beaconswarm.agents.localization.fusion import METHODS, localize
from beaconswarm.agents.localization.geometry import bearings_to, wrap_angle
from beaconswarm.agents.localization.motion import dead_reckoning
from beaconswarm.agents.localization.total import total

#: Margin (m) of "worse than dead reckoning" in :func:`excess_over_dead_reckoning`'s figure.
WORSE_MARGIN = 0.1

ESTIMATORS = ("dead_reckoning", "total", "ekf_error_trigger", "ekf_covariance_trigger", "ekf_every_step")


class Run(NamedTuple):
    """One simulated run: truth (T+1, 3) and each estimator's poses (T+1, 3), updates per EKF."""

    truth: np.ndarray
    estimates: dict[str, np.ndarray]
    updates: dict[str, np.ndarray]


def simulate_run(rng: np.random.Generator, beacons: np.ndarray, bearing_var: float = params.BEARING_VAR,
                 speed_var: float = params.ODOMETRY_SPEED_VAR, threshold: float = params.TRIGGER_THRESHOLD,
                 slip: bool = True, dt: float = params.DT) -> Run:
    """Simulate the typical trajectory once and run every estimator on the same readings.

    The EKFs observe ToTal's pose with its unscented covariance (``total_covariance_unscented``):
    the first-order one at the noisy estimate is far too small near the beacons' circle, which
    made the covariance-triggered EKF > 0.1 m worse than dead reckoning before the slip in ~9-12 %
    of runs (see ``excess_over_dead_reckoning``).
    """
    v, omega = params.typical_trajectory(dt)
    steps = v.size
    pose0 = np.zeros(3)
    truth = dead_reckoning(pose0, v, omega, dt)
    v_meas = v + rng.normal(0.0, np.sqrt(speed_var), steps)
    omega_meas = omega + (rng.normal(0.0, np.sqrt(params.ODOMETRY_TURN_VAR), steps) if params.ODOMETRY_TURN_VAR else 0.0)
    if slip:
        for t in params.SLIP_STEPS:  # the thesis counts iterations from 1
            v_meas[t - 1] += params.SLIP_EXTRA_SPEED
    bearings = bearings_to(truth[1:], beacons) + rng.normal(0.0, np.sqrt(bearing_var), (steps, 3))
    tri = total(np.broadcast_to(beacons, (steps, 3, 2)), bearings)
    observed = np.concatenate([tri.position, tri.heading[:, None]], axis=1)
    obs_cov = total_covariance_unscented(np.broadcast_to(beacons, (steps, 3, 2)), bearings, 0.0, bearing_var)

    estimates = {"dead_reckoning": dead_reckoning(pose0, v_meas, omega_meas, dt)}
    total_poses = np.vstack([pose0, observed])
    estimates["total"] = total_poses
    odometry_var = np.diag([speed_var, params.ODOMETRY_TURN_VAR])
    updates: dict[str, np.ndarray] = {}
    rules = {
        "ekf_error_trigger": lambda ekf, k: error_trigger(ekf.x, truth[k + 1], threshold),
        "ekf_covariance_trigger": lambda ekf, k: covariance_trigger(ekf.P, threshold),
        "ekf_every_step": lambda ekf, k: True,
    }
    for name, wants in rules.items():
        ekf = IntermittentEKF(pose0, np.diag([1e-6, 1e-6, 1e-6]), odometry_var)
        poses = np.empty((steps + 1, 3))
        poses[0] = pose0
        used = np.zeros(steps, dtype=bool)
        for k in range(steps):
            ekf.predict(v_meas[k], omega_meas[k] if np.ndim(omega_meas) else omega[k], dt)
            if wants(ekf, k) and tri.valid[k] and np.all(np.isfinite(obs_cov[k])):
                used[k] = ekf.update(observed[k], obs_cov[k])
            poses[k + 1] = ekf.x
        estimates[name] = poses
        updates[name] = used
    return Run(truth, estimates, updates)


def position_errors(run: Run) -> dict[str, np.ndarray]:
    """Euclidean position error per step (T,) of each estimator (NaN where ToTal was invalid)."""
    return {name: np.hypot(*(poses[1:, :2] - run.truth[1:, :2]).T) for name, poses in run.estimates.items()}


def excess_over_dead_reckoning(run: Run, name: str = "ekf_covariance_trigger",
                               before: int = params.SLIP_STEPS[0] - 1) -> float:
    """Largest excess (m) of ``name``'s position error over dead reckoning's in steps 1..``before``.

    The default window ends before the wheel slip (the thesis counts iterations from 1, the slip
    at t = 23 first corrupts the pose after step 23): there dead reckoning is only drifting, and
    a filter that is much worse than it has adopted a bad fix (Sec. 6.1.3: near the beacons'
    circle, dead reckoning is to be preferred). errors: (T,) per estimator, see
    :func:`position_errors`.
    """
    errors = position_errors(run)
    return float(np.max(errors[name][:before] - errors["dead_reckoning"][:before]))


def multi_beacon_comparison(rng: np.random.Generator, runs: int, bearing_var: float = params.BEARING_VAR) -> dict:
    """Best triplet vs fused triplets vs least squares with five beacons, robot anywhere in the unit square."""
    beacons = np.vstack([params.beacons_table1(), [[0.1, 0.1], [0.9, 0.9]]])
    sq = {m: [] for m in METHODS}
    nees = {m: [] for m in METHODS}
    for _ in range(runs):
        pose = np.array([*rng.uniform(0.05, 0.95, 2), rng.uniform(-np.pi, np.pi)])
        bearings = bearings_to(pose, beacons) + rng.normal(0.0, np.sqrt(bearing_var), len(beacons))
        for m in METHODS:
            est = localize(beacons, bearings, 0.0, bearing_var, m)
            if not est.valid:
                continue
            e = est.pose - pose
            e[2] = wrap_angle(e[2])
            sq[m].append(e[0] ** 2 + e[1] ** 2)
            nees[m].append(float(e @ np.linalg.lstsq(est.covariance, e, rcond=None)[0]))
    # NEES of a consistent estimator is chi-square(3): median 2.37, 95 % below 7.81.
    out = {m: {"rmse": float(np.sqrt(np.mean(sq[m]))), "median_error": float(np.sqrt(np.median(sq[m]))),
               "median_nees": float(np.median(nees[m])),
               "consistent_fraction": float(np.mean(np.array(nees[m]) <= 7.81))} for m in METHODS}
    out["best_method"] = min(METHODS, key=lambda m: out[m]["rmse"])
    out["beacons"] = len(beacons)
    return out


def arguments(parser: argparse.ArgumentParser) -> None:
    """``swarm experiment localization``'s options (``run``'s keywords)."""
    from beaconswarm.launcher.commands.arguments import positive_int

    parser.add_argument("--runs", type=positive_int, default=100, help="Monte Carlo runs (default: 100)")


def run(out: Path, seed: int = 0, runs: int = 100, figures: bool = True) -> dict:
    """Run the experiment; write ``out/metrics.json`` (and figures) and return the metrics."""
    if runs < 1:
        raise ValueError(f"runs: must be >= 1, got {runs}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    beacons = params.beacons_table2()
    errors = {name: [] for name in ESTIMATORS}
    updates = {name: [] for name in ("ekf_error_trigger", "ekf_covariance_trigger", "ekf_every_step")}
    first = None
    worse_before_slip = 0
    for _ in range(runs):
        result = simulate_run(rng, beacons)
        first = first or result
        worse_before_slip += excess_over_dead_reckoning(result) > WORSE_MARGIN
        for name, err in position_errors(result).items():
            errors[name].append(err)
        for name, used in result.updates.items():
            updates[name].append(int(used.sum()))
    methods = {}
    for name in ESTIMATORS:
        err = np.array(errors[name])
        methods[name] = {
            "rmse": float(np.sqrt(np.nanmean(err ** 2))),
            "final_error": float(np.nanmean(err[:, -1])),
            "max_error": float(np.nanmax(err)),
        }
        if name in updates:
            methods[name]["updates"] = float(np.mean(updates[name]))
    # Fraction of runs in which the covariance-triggered EKF is > WORSE_MARGIN worse than dead
    # reckoning at some step before the slip.
    methods["ekf_covariance_trigger"]["worse_than_dead_reckoning_before_slip"] = worse_before_slip / runs
    metrics = {
        "runs": runs,
        "seed": seed,
        "parameters": {
            "beacons": beacons.tolist(), "dt": params.DT, "odometry_speed_var": params.ODOMETRY_SPEED_VAR,
            "bearing_var": params.BEARING_VAR, "threshold": params.TRIGGER_THRESHOLD,
            "slip_steps": list(params.SLIP_STEPS), "slip_extra_speed": params.SLIP_EXTRA_SPEED,
        },
        "methods": methods,
        "multi_beacon": multi_beacon_comparison(rng, runs=max(runs, 200)),
    }
    if figures:
        from beaconswarm.launcher.lab.figures import localization as fig

        metrics["figures"] = fig.write_all(out, first, {k: np.array(v) for k, v in errors.items()})
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def format_table(metrics: dict) -> str:
    """The metrics as a text table."""
    lines = [f"localization: {metrics['runs']} Monte Carlo runs of the typical trajectory (Table 2 beacons)",
             f"{'method':<24}{'RMSE [m]':>10}{'final [m]':>11}{'updates':>9}"]
    for name, m in metrics["methods"].items():
        upd = f"{m['updates']:.1f}" if "updates" in m else "-"
        lines.append(f"{name:<24}{m['rmse']:>10.4f}{m['final_error']:>11.4f}{upd:>9}")
    mb = metrics["multi_beacon"]
    lines.append(f"\n{mb['beacons']} beacons in view: estimator comparison")
    lines.append(f"{'estimator':<24}{'RMSE [m]':>10}{'median NEES':>13}{'NEES<=7.81':>12}")
    for m in METHODS:
        lines.append(f"{m:<24}{mb[m]['rmse']:>10.4f}{mb[m]['median_nees']:>13.2f}{mb[m]['consistent_fraction']:>12.2f}")
    lines.append(f"best: {mb['best_method']}")
    return "\n".join(lines)
