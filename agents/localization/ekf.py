"""EKF with intermittent observations (Sec. 3.5.4-3.5.5; Sinopoli et al. 2004).

The state is the pose (x, y, theta). Prediction is the unicycle driven by odometry (v, omega)
with covariance Q = G Sigma_u G^T; the observation, when there is one, is the ToTal pose with its
first-order covariance (``total_covariance``) as R_v(k). A step without an observation is a pure
prediction (the arrival indicator gamma_k = 0 in Sinopoli et al.). Observations are
Mahalanobis-gated so that triangulations whose covariance understates their error are rejected
(near the beacons' circle the first-order covariance does; the unscented one,
``total_covariance_unscented``, is close to consistent there and makes those fixes weak instead). A gate alone has a failure mode: after an unmodelled
odometry error (wheel slip) the filter is confidently wrong and would reject every good
observation from then on. So ``reset_after`` consecutive rejected observations that agree with
each other (each consistent with the previous one carried forward by the odometry) re-initialize
the filter on the latest (x = z, P = R): a lost filter recovers. Only *sharp* rejected fixes count
(position covariance at most ``reset_precision`` times the filter's): near the beacons' circle
consecutive fixes are correlated (the robot stays near the circle for several steps and the
ToTal errors there are systematic), so they do agree with each other; with their consistent,
large covariance (``total_covariance_unscented``) they are rejected as evidence and the filter
keeps its odometry (thesis Sec. 6.1.3: near the circle, dead reckoning is preferred).

Triggers decide whether to ask for an observation at all: the thesis's rule on the true error
(:func:`error_trigger`, a comparison only: a robot never knows its true error) and the practical
rule on the filter's own covariance (:func:`covariance_trigger`).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from agents.localization.checks import as_array
from agents.localization.geometry import wrap_angle
from agents.localization.motion import unicycle, unicycle_jacobian

#: Gate: reject observations beyond the 99 % chi-square quantile of a 3-D innovation
#: (scipy.stats.chi2.ppf(0.99, 3); a constant so agent processes need not import scipy.stats).
GATE_99 = 11.344866730144373

_H = np.eye(3)


def _residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.asarray(a, dtype=float).reshape(3) - np.asarray(b, dtype=float).reshape(3)
    d[2] = wrap_angle(d[2])
    return d.reshape(-1, 1) if np.ndim(a) == 2 else d


class IntermittentEKF(ExtendedKalmanFilter):
    """Pose EKF on filterpy's ``ExtendedKalmanFilter`` with intermittent ToTal observations.

    Parameters
    ----------
    pose0 : (3,) initial pose (x, y, theta).
    P0 : (3, 3) initial covariance.
    odometry_var : (2, 2) covariance of the measured (v, omega), or a scalar variance of v alone.
    gate : Mahalanobis gate on the innovation (chi-square, 3 dof); ``None`` disables gating.
    reset_after : consecutive gated-out observations after which the filter re-initializes on the
        observation; ``None`` never resets.
    reset_precision : only a gated-out observation whose position covariance is at most this
        multiple of the filter's (tr R_xy <= reset_precision * tr P_xy) counts towards a reset;
        vaguer ones are rejected without touching the count. ``None`` counts every rejection
        (the rule before this guard).

    Attributes ``rejections`` (consecutive) and ``resets`` (total) count the gate's decisions.
    """

    def __init__(self, pose0: np.ndarray, P0: np.ndarray, odometry_var, gate: float | None = GATE_99,
                 reset_after: int | None = 3, reset_precision: float | None = 4.0) -> None:
        super().__init__(dim_x=3, dim_z=3)
        self.x = as_array(pose0, "pose0", trailing=(3,)).reshape(3).copy()
        P0 = as_array(P0, "P0", trailing=(3, 3))
        if P0.shape != (3, 3):
            raise ValueError(f"P0: expected shape (3, 3), got {P0.shape}")
        self.P = P0.copy()
        q = as_array(odometry_var, "odometry_var")
        if q.ndim == 0:
            q = np.diag([float(q), 0.0])
        if q.shape != (2, 2):
            raise ValueError(f"odometry_var: expected a scalar or shape (2, 2), got {q.shape}")
        if np.any(np.diag(q) < 0):
            raise ValueError("odometry_var: variances must be >= 0")
        self.odometry_var = q
        if reset_after is not None and reset_after < 1:
            raise ValueError(f"reset_after: must be >= 1 or None, got {reset_after}")
        if reset_precision is not None and not reset_precision > 0:
            raise ValueError(f"reset_precision: must be > 0 or None, got {reset_precision}")
        self.gate = gate
        self.reset_after = reset_after
        self.reset_precision = reset_precision
        self.rejections = 0
        self.resets = 0
        self._u = (0.0, 0.0, 0.0)
        self._pending: tuple[np.ndarray, np.ndarray] | None = None  # last rejected (z, R), carried forward

    def predict_x(self, u=0) -> None:
        v, omega, dt = self._u
        self.x = unicycle(self.x, v, omega, dt)

    def predict(self, v: float, omega: float, dt: float) -> None:  # type: ignore[override]
        """Propagate with odometry (v, omega) over dt: x = f(x, u), P = F P F^T + G Sigma_u G^T."""
        f, g = unicycle_jacobian(self.x, v, omega, dt)
        self.F = f
        self.Q = g @ self.odometry_var @ g.T
        self._u = (float(v), float(omega), float(dt))
        if self._pending is not None:
            z, r = self._pending
            fz, gz = unicycle_jacobian(z, v, omega, dt)
            self._pending = (unicycle(z, v, omega, dt), fz @ r @ fz.T + gz @ self.odometry_var @ gz.T)
        super().predict()

    def mahalanobis2(self, z: np.ndarray, R: np.ndarray) -> float:
        """Squared Mahalanobis distance y^T (P + R)^-1 y of observation z (3,) with covariance R (3, 3)
        (y = z - x, heading wrapped); inf if P + R is singular or not finite."""
        return _mahalanobis2(_residual(z, self.x), self.P + R)

    def _sharp(self, R: np.ndarray) -> bool:
        """Whether a rejected fix is precise enough to count as evidence that the filter is lost.

        A reset replaces (x, P) by (z, R). It is only sound when the fix is about as informative
        as the state it discards: tr R_xy <= ``reset_precision`` * tr P_xy (position blocks). Fixes
        near the beacons' circle have a large (consistent, see ``total_covariance_unscented``)
        R and, being correlated from step to step there (the robot stays near the circle for
        several steps), would otherwise "agree" with each other and adopt an outlier.
        """
        if self.reset_precision is None:
            return True
        return bool(R[0, 0] + R[1, 1] <= self.reset_precision * (self.P[0, 0] + self.P[1, 1]))

    def update(self, z: np.ndarray, R: np.ndarray) -> bool:  # type: ignore[override]
        """Fuse an observed pose z (3,) with covariance R (3, 3).

        Returns False if the gate rejected it or it is not finite (state unchanged), True if it
        was fused or, on the ``reset_after``-th consecutive sharp rejection, taken as the new state.
        """
        z = as_array(z, "z", trailing=(3,), finite=False).reshape(3)
        R = as_array(R, "R", trailing=(3, 3), finite=False)
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(R))):
            return False  # an unusable fix (e.g. invalid triangulation): neither fused nor evidence
        if self.gate is not None and not self.mahalanobis2(z, R) <= self.gate:
            if not self._sharp(R):
                # Too vague to prove the filter lost (e.g. a fix near the beacons' circle): it
                # neither counts towards a reset nor breaks the chain of sharp ones.
                return False
            agrees = False
            if self._pending is not None:
                pz, pr = self._pending
                y = _residual(z, pz)
                agrees = _mahalanobis2(y, pr + R) <= self.gate
            self.rejections = self.rejections + 1 if agrees else 1
            self._pending = (z.copy(), R.copy())
            if self.reset_after is None or self.rejections < self.reset_after:
                return False
            self.x = z.copy()
            self.x[2] = wrap_angle(self.x[2])
            self.P = R.copy()
            self.rejections = 0
            self._pending = None
            self.resets += 1
            return True
        self.rejections = 0
        self._pending = None
        try:
            super().update(z, HJacobian=lambda x: _H, Hx=lambda x: x, R=R, residual=_residual)
        except np.linalg.LinAlgError:  # singular P + R (only reachable with gate=None): not fused
            return False
        self.x = np.asarray(self.x, dtype=float).reshape(3)
        self.x[2] = wrap_angle(self.x[2])
        return True


def _mahalanobis2(y: np.ndarray, S: np.ndarray) -> float:
    """y^T S^-1 y for y (3,) and S (3, 3); inf when S is singular or anything is not finite."""
    try:
        d2 = float(y @ np.linalg.solve(S, y))
    except np.linalg.LinAlgError:
        return float("inf")
    return d2 if np.isfinite(d2) and d2 >= 0.0 else float("inf")


def covariance_trigger(P: np.ndarray, threshold: float) -> bool:
    """Ask for an observation when the filter's own position std sqrt(P_xx + P_yy) exceeds ``threshold`` (m)."""
    return bool(np.sqrt(P[0, 0] + P[1, 1]) > threshold)


def error_trigger(estimate: np.ndarray, truth: np.ndarray, threshold: float) -> bool:
    """The thesis's rule (Sec. 6.1.3): observe when the true position error exceeds ``threshold`` (m).

    Needs the ground truth, which a robot never has: kept only as a comparison.
    """
    return bool(np.hypot(estimate[0] - truth[0], estimate[1] - truth[1]) > threshold)
