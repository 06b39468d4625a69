"""More than three beacons in view (the thesis's future work, Sec. 7).

Three estimators from N >= 3 bearings:

- ``"best"``: the triplet whose predicted position variance (var_x + var_y) is smallest;
- ``"fused"``: covariance-weighted (information-form) fusion of every valid triplet. Triplets
  share measurements, so their errors are correlated and the fused covariance is optimistic;
- ``"lsq"``: weighted least squares on all N bearing equations (the equations of
  ``covariance``: F_i = atan2(y_i - y, x_i - x) - theta - a_i, weights 1 / (sigma_Bi^2 / r_i^2 +
  sigma_ai^2)), solved by a damped Gauss-Newton (Levenberg-Marquardt) iteration with a trust
  region, started from the best triplet, with covariance (J^T W J)^-1 — the estimator that uses
  every bearing once.

Triplet covariances are the unscented ones (``total_covariance_unscented``): the first-order
covariance at a noisy estimate near a triplet's circumcircle is far too small, which made the
"best" triplet and the fusion pick and trust near-circle triplets.

``localize`` never raises on numbers: non-finite inputs, singular or ill-conditioned geometry
and any linear-algebra failure give an invalid :class:`Estimate` (``valid=False``, NaN pose).
Only misuse (wrong shapes, fewer than 3 beacons, an unknown method, negative variances) raises
``ValueError``.
"""

from __future__ import annotations

import functools
from itertools import combinations
from typing import NamedTuple

import numpy as np

from beaconswarm.agents.localization.checks import as_array
from beaconswarm.agents.localization.covariance import unscented_rows
from beaconswarm.agents.localization.ekf import GATE_99
from beaconswarm.agents.localization.geometry import wrap_angle

METHODS = ("best", "fused", "lsq")


class Estimate(NamedTuple):
    """A pose estimate: ``pose`` (3,), ``covariance`` (3, 3), ``valid``, ``triplet`` (indices of the best triplet)."""

    pose: np.ndarray
    covariance: np.ndarray
    valid: bool
    triplet: tuple[int, int, int] | None


def _invalid(triplet: tuple[int, int, int] | None = None) -> Estimate:
    """A fresh invalid estimate (NaN pose and covariance)."""
    return Estimate(np.full(3, np.nan), np.full((3, 3), np.nan), False, triplet)


#: chi-square 99.99 % quantiles, dof 1..30 (scipy.stats.chi2.ppf(0.9999, k); checked in the tests).
CHI2_9999 = (15.1367, 18.4207, 21.1075, 23.5127, 25.7448, 27.8563, 29.8775, 31.8276, 33.7199, 35.564,
             37.367, 39.1344, 40.8707, 42.5793, 44.2632, 45.9249, 47.5664, 49.1894, 50.7955, 52.386,
             53.962, 55.5246, 57.0746, 58.613, 60.1403, 61.6573, 63.1645, 64.6624, 66.1517, 67.6326)
#: Reciprocal condition number of the (Jacobi-scaled) normal matrix below which the geometry is
#: treated as degenerate: the covariance would be numerically meaningless.
RCOND_MIN = 1e-10


def chi2_9999(dof: int) -> float:
    """99.99 % quantile of chi-square with ``dof`` >= 1 degrees of freedom (table, then
    Wilson-Hilferty beyond 30 dof: within 0.5 %, on the high side)."""
    if dof <= len(CHI2_9999):
        return CHI2_9999[dof - 1]
    z, c = 3.7190164854556804, 2.0 / (9.0 * dof)
    return dof * (1.0 - c + z * np.sqrt(c)) ** 3


def triplets(n: int) -> np.ndarray:
    """All index triplets of n beacons, (C(n, 3), 3)."""
    return _triplets(n).copy()


@functools.lru_cache(maxsize=64)
def _triplets(n: int) -> np.ndarray:
    """:func:`triplets`, shared (read-only): a robot asks for them at every fix."""
    out = np.array(list(combinations(range(n), 3)), dtype=np.intp).reshape(-1, 3)
    out.flags.writeable = False
    return out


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
    beacons = as_array(beacons, "beacons", trailing=(2,), finite=False)
    bearings = as_array(bearings, "bearings", finite=False)
    if beacons.ndim != 2 or bearings.shape != (beacons.shape[0],):
        raise ValueError(f"beacons (N, 2) and bearings (N,): got {beacons.shape} and {bearings.shape}")
    n = beacons.shape[0]
    if n < 3:
        raise ValueError(f"beacons: need at least 3, got {n}")
    bvar = np.broadcast_to(as_array(beacon_var, "beacon_var", finite=False), (n,))
    avar = np.broadcast_to(as_array(bearing_var, "bearing_var", finite=False), (n,))
    if np.any(bvar < 0) or np.any(avar < 0):
        raise ValueError("beacon_var, bearing_var: variances must be >= 0")
    if not (np.all(np.isfinite(beacons)) and np.all(np.isfinite(bearings))
            and np.all(np.isfinite(bvar)) and np.all(np.isfinite(avar))):
        return _invalid()
    try:
        with np.errstate(all="ignore"):
            return _localize(beacons, bearings, bvar, avar, method)
    except (np.linalg.LinAlgError, ArithmeticError, ValueError):
        # A numerical failure is a failed fix, never a dead robot process.
        return _invalid()


def _localize(beacons: np.ndarray, bearings: np.ndarray, bvar: np.ndarray, avar: np.ndarray, method: str) -> Estimate:
    """:func:`localize` on checked, finite inputs: beacons (N, 2), bearings, bvar, avar (N,)."""
    n = beacons.shape[0]
    idx = _triplets(n)
    # ToTal and its unscented covariance in one ToTal call (the centre is one of the sigma points).
    pose, valid, cov = unscented_rows(beacons[idx].reshape(-1, 6), bearings[idx], bvar[idx], avar[idx])
    score = cov[:, 0, 0] + cov[:, 1, 1]
    ok = valid & np.isfinite(score) & np.all(np.isfinite(cov), axis=(1, 2))
    if not ok.any():
        return _invalid()
    best = int(np.flatnonzero(ok)[np.argmin(score[ok])])
    best_pose = pose[best].copy()
    triplet = tuple(int(i) for i in idx[best])
    if method == "best":
        return Estimate(best_pose, cov[best], True, triplet)
    if method == "fused":
        est = _fuse(pose, cov, ok, best_pose, cov[best], triplet)
    else:
        est = _least_squares(beacons, bearings, bvar, avar, best_pose, cov[best], triplet)
    if est.valid and not (np.all(np.isfinite(est.pose)) and np.all(np.isfinite(est.covariance))):
        return _invalid(triplet)
    return est


def _fuse(poses: np.ndarray, cov: np.ndarray, ok: np.ndarray, ref: np.ndarray, ref_cov: np.ndarray, triplet) -> Estimate:
    """Information-form fusion P = (sum_k C_k^-1)^-1, x = P sum_k C_k^-1 x_k of the triplet poses
    (K, 3) with covariances cov (K, 3, 3) that pass a 99 % gate against the best triplet ``ref``."""
    poses = poses[ok]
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


def _bearing_terms(beacons, bearings, bvar, avar, pose):
    """Residuals, Jacobian and weights of the N bearing equations at ``pose`` (3,).

    Returns residual (N,) = a_i - (atan2(y_i - y, x_i - x) - theta) (wrapped), jac (N, 3) =
    d(predicted bearing)/d(x, y, theta) = (u_i, v_i, -1) as in ``covariance``, weights (N,) =
    1 / (sigma_Bi^2 / r_i^2 + sigma_ai^2), and r^2 (N,).
    """
    dx = beacons[:, 0] - pose[0]
    dy = beacons[:, 1] - pose[1]
    r2 = dx * dx + dy * dy
    residual = wrap_angle(bearings - (np.arctan2(dy, dx) - pose[2]))
    jac = np.stack([dy / r2, -dx / r2, -np.ones_like(r2)], axis=1)
    w = 1.0 / (bvar / r2 + avar + 1e-300)
    return residual, jac, w, r2


def _least_squares(beacons, bearings, bvar, avar, pose0, cov0, triplet, iterations: int = 50) -> Estimate:
    """Weighted least squares pose from N bearings, by Levenberg-Marquardt from ``pose0`` (3,).

    Minimizes chi^2(p) = sum_i w_i F_i(p)^2 over the bearing equations (module docstring; the
    N-beacon form of the equations behind Eqs. 20-21). Each iteration solves the damped normal
    equations (J^T W J + lambda diag(J^T W J)) dp = J^T W F (Marquardt), with the position step
    bounded by half the distance to the nearest beacon (the bearing model is singular at a
    beacon and strongly curved near one) and the heading step by 0.5 rad; a step is taken only
    if chi^2 decreases, otherwise lambda grows tenfold.

    Returns a valid :class:`Estimate` with covariance (J^T W J)^-1 (3, 3) only if all hold:

    - the Jacobi-scaled normal matrix is well conditioned (reciprocal condition > ``RCOND_MIN``);
    - the residual chi^2 is below the 99.99 % quantile with N - 3 degrees of freedom (N > 3);
    - the result is consistent with the starting triplet's fix: (p - p0)^T (C + C0)^-1 (p - p0)
      below the 99.99 % quantile of chi^2(3) (a local minimum elsewhere is not trusted);
    - no beacon lies inside the result's own 99.99 % position ellipse (chi^2(2)): the
      linearization behind the covariance is meaningless across a beacon.

    Otherwise the estimate is invalid (``triplet`` kept). Inputs: beacons (N, 2), bearings, bvar,
    avar (N,), pose0 (3,), cov0 (3, 3).
    """
    pose = pose0.copy()
    residual, jac, w, r2 = _bearing_terms(beacons, bearings, bvar, avar, pose)
    if not np.all(r2 > 0):
        return _invalid(triplet)
    cost = float(np.sum(w * residual * residual))
    lam = 1e-3
    for _ in range(iterations):
        normal = jac.T @ (w[:, None] * jac)
        grad = jac.T @ (w * residual)
        diag = np.diag(normal).copy()
        if not np.all(np.isfinite(normal)) or not np.all(diag > 0):
            return _invalid(triplet)
        radius = 0.5 * np.sqrt(np.min(r2))
        improved = False
        while lam <= 1e10:
            step = np.linalg.solve(normal + lam * np.diag(diag), grad)
            length = np.hypot(step[0], step[1])
            if length > radius:
                step[:2] *= radius / length
            step[2] = np.clip(step[2], -0.5, 0.5)
            trial = pose + step
            trial[2] = wrap_angle(trial[2])
            t_res, t_jac, t_w, t_r2 = _bearing_terms(beacons, bearings, bvar, avar, trial)
            t_cost = float(np.sum(t_w * t_res * t_res)) if np.all(t_r2 > 0) else np.inf
            if t_cost <= cost:
                improved = True
                small = np.max(np.abs(step)) < 1e-12 or cost - t_cost <= 1e-14 * max(cost, 1e-300)
                pose, residual, jac, w, r2, cost = trial, t_res, t_jac, t_w, t_r2, t_cost
                lam = max(lam / 10.0, 1e-12)
                break
            lam *= 10.0
        if not improved or small:
            break
    normal = jac.T @ (w[:, None] * jac)
    diag = np.diag(normal)
    if not np.all(np.isfinite(normal)) or not np.all(diag > 0):
        return _invalid(triplet)
    scale = 1.0 / np.sqrt(diag)
    eig, vec = np.linalg.eigh(normal * scale[:, None] * scale[None, :])
    if not eig[0] > RCOND_MIN * eig[-1]:
        return _invalid(triplet)
    covariance = (vec * (1.0 / eig)) @ vec.T * scale[:, None] * scale[None, :]
    n = beacons.shape[0]
    if n > 3 and not cost <= chi2_9999(n - 3):
        return _invalid(triplet)
    diff = pose - pose0
    diff[2] = wrap_angle(diff[2])
    if not diff @ np.linalg.solve(covariance + cov0, diff) <= CHI2_9999[2]:
        return _invalid(triplet)
    rel = beacons - pose[:2]
    inside = np.einsum("ki,ki->k", rel, np.linalg.solve(covariance[:2, :2], rel.T).T)
    if not np.all(inside > CHI2_9999[1]):
        return _invalid(triplet)
    if not _linear_over_ellipse(beacons, bearings, bvar, avar, pose, covariance, cost):
        return _invalid(triplet)
    return Estimate(pose, covariance, True, triplet)


#: On the 99.99 % ellipse of a valid least-squares estimate the profile chi^2 increase must be at
#: least this fraction of the linearized one (which is exactly the quantile). 0.25 measured: 5
#: random beacons, sigma_A^2 = 0.001, 3000 trials: 15 % invalid, 0 confidently wrong, 0.1-0.2 %
#: of the valid ones outside their own 99.99 % ellipse (0.5: 26 % invalid; 0.1: 10 % invalid but
#: 2 confidently wrong).
LINEARITY_MIN = 0.25


def _linear_over_ellipse(beacons, bearings, bvar, avar, pose, covariance, cost, iterations: int = 8) -> bool:
    """Whether chi^2's profile grows as the linearization predicts out to the 99.99 % ellipse.

    For each eigenvector v_k of the covariance (3, 3) with variance lambda_k, the profile
    chi^2 at p_hat + t v_k, t = +-sqrt(q lambda_k), q = chi2_9999(3), minimized over the two
    coordinates orthogonal to v_k (a few Gauss-Newton steps), is exactly chi^2(p_hat) + q for a
    linear model. If the profile rises by less than ``LINEARITY_MIN`` q, the likelihood's valley
    is curved or flat (a banana: narrow field of view, near-degenerate geometry) and the truth
    may lie far outside the ellipse with a chi^2 as low as the estimate's: the covariance is
    not trusted. ``pose`` (3,), ``cost`` = chi^2(pose).
    """
    q = CHI2_9999[2]
    lam, vec = np.linalg.eigh(covariance)
    if not lam[0] > 0:
        return False
    for k in range(3):
        basis = np.delete(vec, k, axis=1)  # (3, 2), orthogonal to v_k
        for sign in (1.0, -1.0):
            base = pose + sign * np.sqrt(q * lam[k]) * vec[:, k]
            c = np.zeros(2)
            best = np.inf
            for _ in range(iterations):
                p = base + basis @ c
                res, jac, w, r2 = _bearing_terms(beacons, bearings, bvar, avar, p)
                if not np.all(r2 > 0):
                    return False
                best = min(best, float(np.sum(w * res * res)))
                if best - cost < LINEARITY_MIN * q:
                    return False
                jb = jac @ basis
                step = np.linalg.lstsq(jb.T @ (w[:, None] * jb), jb.T @ (w * res), rcond=None)[0]
                size = np.linalg.norm(step)
                limit = 0.5 * np.sqrt(np.min(r2))
                c = c + (step * (limit / size) if size > limit else step)
    return True
