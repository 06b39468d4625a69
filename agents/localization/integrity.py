"""Fault detection and exclusion for a bearing fix (RAIM-style integrity monitoring).

With ``n >= 4`` beacons the bearings over-determine the pose (ToTal needs 3), so a beacon whose
believed position is wrong — moved since it last said where it is — shows as a bearing the noise
cannot explain. The EKF's gate (:class:`agents.localization.ekf.IntermittentEKF`) cannot tell such
a fix from a lost filter: the displaced beacon biases every fix the same way, consecutive fixes
agree, and the filter resets onto them. Here the inconsistency is found before the fix reaches the
filter, among the bearings of one tick:

1. **detection**: the normalized residual of each bearing,
   ``z_i = wrap(theta_i - bearing_i(pose)) / sigma_i`` with ``sigma_i^2 = bearing_var +
   beacon_var_i / d_i^2`` (the beacon's position variance seen across the line of sight at
   distance ``d_i``), at the pose that minimizes ``sum z_i^2`` (Gauss–Newton from the fix):
   consistent if ``min sum z_i^2 <= chi2_{n-3}(1 - alpha)``
   (at a ToTal fix from one triplet the sum is not minimal, and not chi-square: its median was
   twice the chi-square's);
2. **exclusion**, which needs ``n >= 5``: with 4 beacons any 3 fit exactly, so every subset is
   consistent and the culprit cannot be told (measured: leaving out "the worst" blamed a good
   beacon 96 times in 97 on the demo). Leave each beacon out in turn and keep the subset whose own
   test statistic is smallest, if it passes; repeat while more than 4 remain. A fix that is
   inconsistent and cannot be repaired is refused (``valid = False``): the filter keeps its
   odometry rather than take it.

Pure numpy/scipy; no I/O.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from scipy import stats

from agents.localization.fusion import Estimate, localize
from agents.localization.geometry import bearings_to, wrap_angle

#: False-alarm probability of the consistency test on a fault-free fix.
ALPHA = 1e-3


@functools.lru_cache(maxsize=256)
def chi2_bound(alpha: float, dof: int) -> float:
    """The ``1 - alpha`` quantile of chi-square with ``dof`` degrees of freedom (scipy's ``ppf``
    costs ~0.2 ms a call: a robot asks it at every checked fix)."""
    return float(stats.chi2.ppf(1.0 - alpha, dof))


class Checked(NamedTuple):
    """A fix after the integrity test: the ``estimate`` from the beacons kept, the indices
    ``excluded`` (into the input arrays), and the final test statistic ``chi2`` (None with 3 beacons:
    nothing to test)."""

    estimate: Estimate
    excluded: tuple[int, ...]
    chi2: float | None


def residuals(pose: np.ndarray, beacons: np.ndarray, bearings: np.ndarray, beacon_var: np.ndarray,
              bearing_var: float) -> np.ndarray:
    """Normalized bearing residuals ``z`` (n,) of ``bearings`` (n,) (robot frame, rad) to ``beacons``
    (n, 2) with isotropic position variances ``beacon_var`` (n,) (m^2), seen from ``pose`` (3,)."""
    d = beacons - pose[:2]
    predicted = bearings_to(pose, beacons)
    distance2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    sigma = np.sqrt(bearing_var + np.asarray(beacon_var, dtype=float) / distance2)
    return wrap_angle(bearings - predicted) / sigma


def checked_fix(beacons: np.ndarray, bearings: np.ndarray, beacon_var: np.ndarray, bearing_var: float,
                method: str = "best", alpha: float = ALPHA) -> Checked:
    """The fix of :func:`agents.localization.fusion.localize` from the beacons that pass the
    integrity test (module doc): ``beacons`` (n, 2), ``bearings`` (n,), ``beacon_var`` (n,).
    An invalid fix along the way ends the test with what it has (never raises for the numbers)."""
    beacons = np.asarray(beacons, dtype=float)
    bearings = np.asarray(bearings, dtype=float)
    beacon_var = np.broadcast_to(np.asarray(beacon_var, dtype=float), bearings.shape)
    keep = list(range(len(bearings)))
    excluded: list[int] = []
    estimate = localize(beacons, bearings, beacon_var, bearing_var, method=method)
    if len(keep) <= 3 or not estimate.valid:
        return Checked(estimate, (), None)
    chi2 = _statistic(estimate, beacons, bearings, beacon_var, bearing_var, keep)
    while chi2 > chi2_bound(alpha, len(keep) - 3):
        best = None
        if len(keep) >= 5:
            for j in range(len(keep)):
                rest = keep[:j] + keep[j + 1:]
                other = localize(beacons[rest], bearings[rest], beacon_var[rest], bearing_var, method=method)
                if other.valid:
                    c = _statistic(other, beacons, bearings, beacon_var, bearing_var, rest)
                    if best is None or c < best[0]:
                        best = (c, j, other)
        if best is None:  # 4 beacons, or no valid subset: detected, not identifiable
            return Checked(estimate._replace(valid=False), tuple(excluded), chi2)
        chi2, j, estimate = best
        excluded.append(keep.pop(j))
    return Checked(estimate, tuple(excluded), chi2)


#: Gauss-Newton iterations of the minimum residual from a fix (it starts within noise of it).
ITERATIONS = 4


def _statistic(estimate: Estimate, beacons: np.ndarray, bearings: np.ndarray, beacon_var: np.ndarray,
               bearing_var: float, keep: list[int]) -> float:
    """``min over the pose of sum z_i^2`` for the beacons ``keep``, by Gauss–Newton from the fix's
    pose with the analytic Jacobian of the bearings (d bearing / d(x, y, theta) =
    (dy / d^2, -dx / d^2, -1)); inf if it fails numerically. A step that does not lower the sum
    is not taken."""
    b, t, v = beacons[keep], bearings[keep], beacon_var[keep]
    pose = np.asarray(estimate.pose, dtype=float).copy()
    z = residuals(pose, b, t, v, bearing_var)
    best = float(z @ z)
    for _ in range(ITERATIONS):
        d = b - pose[:2]
        d2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
        sigma = np.sqrt(bearing_var + v / d2)
        # z = wrap(t - bearing(pose)) / sigma: dz/dq = -d bearing/dq / sigma
        jacobian = -np.column_stack([d[:, 1] / d2, -d[:, 0] / d2, -np.ones(len(d2))]) / sigma[:, None]
        try:
            step = np.linalg.lstsq(jacobian, -z, rcond=None)[0]
        except np.linalg.LinAlgError:
            break
        trial = pose + step
        z_trial = residuals(trial, b, t, v, bearing_var)
        value = float(z_trial @ z_trial)
        if not value < best:
            break
        pose, z, best = trial, z_trial, value
    return best if np.isfinite(best) else float("inf")
