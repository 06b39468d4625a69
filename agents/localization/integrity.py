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
import math
from typing import NamedTuple

import numpy as np
from scipy import stats

from beaconswarm.agents.localization.fusion import Estimate, localize
from beaconswarm.agents.localization.geometry import bearings_to, wrap, wrap_angle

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
    is not taken.

    In plain floats: a handful of beacons, where each numpy call costs more than the arithmetic
    (0.5 ms -> ~0.1 ms for 5 beacons here). The normal equations J^T J dq = -J^T z (3 x 3) are
    solved by Cholesky; a Jacobian without full rank (geometry that fixes no pose) falls back to
    numpy's least squares, the minimum-norm step.
    """
    points = [(float(beacons[i, 0]), float(beacons[i, 1]), float(bearings[i]), float(beacon_var[i])) for i in keep]
    var = float(bearing_var)
    x, y, theta = (float(c) for c in estimate.pose)
    z = _normalized(points, var, x, y, theta)
    best = sum(r * r for r in z)
    for _ in range(ITERATIONS):
        rows = []
        for (bx, by, _, bv), r in zip(points, z):
            dx, dy = bx - x, by - y
            d2 = max(dx * dx + dy * dy, 1e-12)
            sigma = math.sqrt(var + bv / d2)
            # z = wrap(t - bearing(pose)) / sigma: dz/dq = -d bearing/dq / sigma
            rows.append((-dy / d2 / sigma, dx / d2 / sigma, 1.0 / sigma, r))
        step = _gauss_newton_step(rows)
        if step is None:
            break
        tx, ty, tt = x + step[0], y + step[1], theta + step[2]
        z_trial = _normalized(points, var, tx, ty, tt)
        value = sum(r * r for r in z_trial)
        if not value < best:
            break
        x, y, theta, z, best = tx, ty, tt, z_trial, value
    return best if math.isfinite(best) else float("inf")


def _normalized(points: list[tuple[float, float, float, float]], var: float, x: float, y: float,
                theta: float) -> list[float]:
    """:func:`residuals` in floats: ``points`` are (beacon x, beacon y, bearing, beacon variance)."""
    out = []
    for bx, by, t, bv in points:
        dx, dy = bx - x, by - y
        predicted = wrap(math.atan2(dy, dx) - theta)
        out.append(wrap(t - predicted) / math.sqrt(var + bv / max(dx * dx + dy * dy, 1e-12)))
    return out


def _gauss_newton_step(rows: list[tuple[float, float, float, float]]) -> tuple[float, float, float] | None:
    """The step q minimizing |J q + z|^2 for rows (J_i0, J_i1, J_i2, z_i); None if not finite."""
    a00 = a01 = a02 = a11 = a12 = a22 = g0 = g1 = g2 = 0.0
    for j0, j1, j2, r in rows:
        a00 += j0 * j0
        a01 += j0 * j1
        a02 += j0 * j2
        a11 += j1 * j1
        a12 += j1 * j2
        a22 += j2 * j2
        g0 -= j0 * r
        g1 -= j1 * r
        g2 -= j2 * r
    # Cholesky of the normal matrix, with a relative pivot floor: below it the rank is deficient.
    floor = 1e-12 * max(a00, a11, a22)
    l00 = a00
    if l00 > floor and math.isfinite(l00):
        l00 = math.sqrt(l00)
        l10, l20 = a01 / l00, a02 / l00
        l11 = a11 - l10 * l10
        if l11 > floor:
            l11 = math.sqrt(l11)
            l21 = (a12 - l20 * l10) / l11
            l22 = a22 - l20 * l20 - l21 * l21
            if l22 > floor:
                l22 = math.sqrt(l22)
                y0 = g0 / l00
                y1 = (g1 - l10 * y0) / l11
                y2 = (g2 - l20 * y0 - l21 * y1) / l22
                q2 = y2 / l22
                q1 = (y1 - l21 * q2) / l11
                q0 = (y0 - l10 * q1 - l20 * q2) / l00
                return (q0, q1, q2) if math.isfinite(q0 + q1 + q2) else None
    jacobian = np.array([row[:3] for row in rows])
    z = np.array([row[3] for row in rows])
    if not (np.isfinite(jacobian).all() and np.isfinite(z).all()):
        return None
    try:
        q = np.linalg.lstsq(jacobian, -z, rcond=None)[0]
    except np.linalg.LinAlgError:
        return None
    return float(q[0]), float(q[1]), float(q[2])
