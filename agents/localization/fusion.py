"""More than three beacons in view (the thesis's future work, Sec. 7).

Three estimators from N >= 3 bearings:

- ``"best"``: the triplet whose predicted position variance (var_x + var_y) is smallest;
- ``"fused"``: covariance-weighted (information-form) fusion of every valid triplet. Triplets
  share measurements, so their errors are correlated and the fused covariance is optimistic;
- ``"lsq"``: Gauss-Newton weighted least squares on all N bearing equations, started from the
  best triplet, with covariance (J^T W J)^-1 — the estimator that uses every bearing once.
"""

from __future__ import annotations

from itertools import combinations
from typing import NamedTuple

import numpy as np

from agents.localization.checks import as_array
from agents.localization.covariance import total_covariance
from agents.localization.ekf import GATE_99
from agents.localization.geometry import wrap_angle
from agents.localization.total import total

METHODS = ("best", "fused", "lsq")


class Estimate(NamedTuple):
    """A pose estimate: ``pose`` (3,), ``covariance`` (3, 3), ``valid``, ``triplet`` (indices of the best triplet)."""

    pose: np.ndarray
    covariance: np.ndarray
    valid: bool
    triplet: tuple[int, int, int] | None


_INVALID = Estimate(np.full(3, np.nan), np.full((3, 3), np.nan), False, None)


def triplets(n: int) -> np.ndarray:
    """All index triplets of n beacons, (C(n, 3), 3)."""
    return np.array(list(combinations(range(n), 3)), dtype=np.intp).reshape(-1, 3)


def localize(beacons: np.ndarray, bearings: np.ndarray, beacon_var, bearing_var, method: str = "best") -> Estimate:
    """Pose from N >= 3 beacon bearings.

    Parameters
    ----------
    beacons : (N, 2) believed beacon positions.
    bearings : (N,) measured bearings (rad).
    beacon_var : scalar or (N,) isotropic beacon position variance (m^2).
    bearing_var : scalar or (N,) bearing variance (rad^2).
    method : "best", "fused" or "lsq" (see the module docstring).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    beacons = as_array(beacons, "beacons", trailing=(2,))
    bearings = as_array(bearings, "bearings")
    if beacons.ndim != 2 or bearings.shape != (beacons.shape[0],):
        raise ValueError(f"beacons (N, 2) and bearings (N,): got {beacons.shape} and {bearings.shape}")
    n = beacons.shape[0]
    if n < 3:
        raise ValueError(f"beacons: need at least 3, got {n}")
    bvar = np.broadcast_to(as_array(beacon_var, "beacon_var"), (n,))
    avar = np.broadcast_to(as_array(bearing_var, "bearing_var"), (n,))
    if np.any(bvar < 0) or np.any(avar < 0):
        raise ValueError("beacon_var, bearing_var: variances must be >= 0")
    idx = triplets(n)
    tri = total(beacons[idx], bearings[idx])
    cov = total_covariance(beacons[idx], bearings[idx], bvar[idx], avar[idx])
    score = cov[:, 0, 0] + cov[:, 1, 1]
    ok = tri.valid & np.isfinite(score)
    if not ok.any():
        return _INVALID
    best = int(np.flatnonzero(ok)[np.argmin(score[ok])])
    best_pose = np.array([*tri.position[best], tri.heading[best]])
    triplet = tuple(int(i) for i in idx[best])
    if method == "best":
        return Estimate(best_pose, cov[best], True, triplet)
    if method == "fused":
        return _fuse(tri, cov, ok, best_pose, cov[best], triplet)
    return _least_squares(beacons, bearings, bvar, avar, best_pose, cov[best], triplet)


def _fuse(tri, cov: np.ndarray, ok: np.ndarray, ref: np.ndarray, ref_cov: np.ndarray, triplet) -> Estimate:
    poses = np.concatenate([tri.position[ok], tri.heading[ok, None]], axis=1)
    poses[:, 2] = ref[2] + wrap_angle(poses[:, 2] - ref[2])
    cov = cov[ok]
    # Triplets near their own circumcircle give far-off poses with understated covariance:
    # keep those consistent with the best triplet (99 % gate), which always passes.
    diff = poses - ref
    d2 = np.einsum("ki,ki->k", diff, np.linalg.solve(cov + ref_cov, diff[..., None])[..., 0])
    keep = d2 <= GATE_99
    poses, cov = poses[keep], cov[keep]
    info = np.linalg.pinv(cov, hermitian=True)
    total_info = info.sum(axis=0)
    p = np.linalg.pinv(total_info, hermitian=True)
    pose = p @ np.einsum("kij,kj->i", info, poses)
    pose[2] = wrap_angle(pose[2])
    return Estimate(pose, p, True, triplet)


def _least_squares(beacons, bearings, bvar, avar, pose0, cov0, triplet, iterations: int = 5) -> Estimate:
    pose = pose0.copy()
    for _ in range(iterations):
        dx = beacons[:, 0] - pose[0]
        dy = beacons[:, 1] - pose[1]
        r2 = dx * dx + dy * dy
        if np.any(r2 == 0):
            return Estimate(pose0, cov0, True, triplet)
        residual = wrap_angle(bearings - (np.arctan2(dy, dx) - pose[2]))
        jac = np.stack([dy / r2, -dx / r2, -np.ones_like(r2)], axis=1)  # d(predicted bearing)/d pose
        w = 1.0 / (bvar / r2 + avar + 1e-300)
        normal = jac.T @ (w[:, None] * jac)
        step = np.linalg.solve(normal, jac.T @ (w * residual))
        pose = pose + step
        pose[2] = wrap_angle(pose[2])
        if np.max(np.abs(step)) < 1e-12:
            break
    covariance = np.linalg.inv(normal)
    return Estimate(pose, covariance, bool(np.all(np.isfinite(covariance))), triplet)
