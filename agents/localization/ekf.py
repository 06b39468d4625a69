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

import math

import numpy as np

from beaconswarm.agents.localization.checks import as_array
from beaconswarm.agents.localization.geometry import wrap
from beaconswarm.agents.localization.motion import _unicycle_step

#: Gate: reject observations beyond the 99 % chi-square quantile of a 3-D innovation
#: (scipy.stats.chi2.ppf(0.99, 3); a constant so agent processes need not import scipy.stats).
GATE_99 = 11.344866730144373

_INF = float("inf")


class IntermittentEKF:
    """Pose EKF with intermittent ToTal observations, computed on 3x3 Python floats.

    The equations are those of filterpy's ``ExtendedKalmanFilter`` (on which this class used to
    be built, and against which tests/agents/localization/test_ekf.py checks it step by step):

    * predict: x = f(x, u) (:func:`~agents.localization.motion.unicycle`), P = F P F^T + Q with
      F = df/dx, Q = G Sigma_u G^T, G = df/du (:func:`~agents.localization.motion.unicycle_jacobian`);
    * update (H = I): S = P + R, K = P S^-1, y = z - x (heading wrapped), x = x + K y (heading
      wrapped), and Joseph's form P = (I - K) P (I - K)^T + K R K^T (no symmetrization, as in filterpy).

    Each robot runs one every 0.1 s tick; on a (3,) state numpy's per-call overhead (~1 us a
    call, plus shape validation) is most of the cost, so ``predict`` and ``update`` unpack x, P,
    z and R into floats, compute by hand and build the new ``x``, ``P`` arrays once (~10x faster).
    Full 3x3 products are kept (P is not assumed symmetric) so that the result is filterpy's up to
    rounding.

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

    Attributes ``x`` (3,) and ``P`` (3, 3) are the state (float arrays, replaced, not mutated,
    by each step); ``F`` (3, 3) and ``Q`` (3, 3) those of the last prediction (identity before
    any); ``rejections`` (consecutive) and ``resets`` (total) count the gate's decisions.
    """

    def __init__(self, pose0: np.ndarray, P0: np.ndarray, odometry_var, gate: float | None = GATE_99,
                 reset_after: int | None = 3, reset_precision: float | None = 4.0) -> None:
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
        check_reset(reset_after, reset_precision)
        self.gate = gate
        self.reset_after = reset_after
        self.reset_precision = reset_precision
        self.rejections = 0
        self.resets = 0
        # F and Q are built as arrays only when read (nothing on the hot path reads them): the
        # last prediction's non-constant entries are kept in floats instead.
        self._F: np.ndarray | None = np.eye(3)
        self._Q: np.ndarray | None = np.eye(3)
        self._fq: tuple[float, ...] = ()
        # Last rejected fix carried forward: (z (3 floats, heading as observed), R (9 floats,
        # row-major)), or None.
        self._pending: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    @property
    def F(self) -> np.ndarray:
        """(3, 3) state Jacobian df/dx of the last prediction."""
        if self._F is None:
            f02, f12 = self._fq[:2]
            self._F = np.array([[1.0, 0.0, f02], [0.0, 1.0, f12], [0.0, 0.0, 1.0]])
        return self._F

    @F.setter
    def F(self, value: np.ndarray) -> None:
        self._F = value

    @property
    def Q(self) -> np.ndarray:
        """(3, 3) process noise G Sigma_u G^T of the last prediction."""
        if self._Q is None:
            self._Q = np.array(self._fq[2:]).reshape(3, 3)
        return self._Q

    @Q.setter
    def Q(self, value: np.ndarray) -> None:
        self._Q = value

    def predict(self, v: float, omega: float, dt: float) -> None:
        """Propagate with odometry (v, omega) over dt: x = f(x, u), P = F P F^T + G Sigma_u G^T."""
        v, omega, dt = float(v), float(omega), float(dt)
        (s00, s01), (s10, s11) = self.odometry_var.tolist()
        x, p, fq = _propagate(_floats3(self.x, "x"), _floats33(self.P, "P"), v, omega, dt, s00, s01, s10, s11)
        self.x = np.array(x)
        self.P = np.array(p).reshape(3, 3)
        self._fq = fq
        self._F = self._Q = None
        if self._pending is not None:
            z, r = self._pending
            z, r, _ = _propagate(z, r, v, omega, dt, s00, s01, s10, s11)
            self._pending = (z, r)

    def mahalanobis2(self, z: np.ndarray, R: np.ndarray) -> float:
        """Squared Mahalanobis distance y^T (P + R)^-1 y of observation z (3,) with covariance R (3, 3)
        (y = z - x, heading wrapped); inf if P + R is singular or not finite."""
        x0, x1, x2 = _floats3(self.x, "x")
        z0, z1, z2 = _floats3(z, "z")
        y = (z0 - x0, z1 - x1, wrap(z2 - x2))
        return _mahalanobis2(y, _add9(_floats33(self.P, "P"), _floats33(R, "R")))[0]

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

    def update(self, z: np.ndarray, R: np.ndarray) -> bool:
        """Fuse an observed pose z (3,) with covariance R (3, 3).

        Returns False if the gate rejected it or it is not finite (state unchanged), True if it
        was fused or, on the ``reset_after``-th consecutive sharp rejection, taken as the new state.
        """
        zf = _floats3(z, "z")
        r = _floats33(R, "R")
        isfinite = math.isfinite
        if not all(map(isfinite, zf)) or not all(map(isfinite, r)):
            return False  # an unusable fix (e.g. invalid triangulation): neither fused nor evidence
        z0, z1, z2 = zf
        x0, x1, x2 = _floats3(self.x, "x")
        p = _floats33(self.P, "P")
        y = (z0 - x0, z1 - x1, wrap(z2 - x2))  # the residual z - Hx, H = I
        s = _add9(p, r)  # S = H P H^T + R
        si = None
        if self.gate is not None:
            d2, si = _mahalanobis2(y, s)
            if not d2 <= self.gate:
                # ``_sharp`` on floats: tr R_xy <= reset_precision * tr P_xy.
                if self.reset_precision is not None and not r[0] + r[4] <= self.reset_precision * (p[0] + p[4]):
                    # Too vague to prove the filter lost (e.g. a fix near the beacons' circle): it
                    # neither counts towards a reset nor breaks the chain of sharp ones.
                    return False
                agrees = False
                if self._pending is not None:
                    (q0, q1, q2), pr = self._pending
                    agrees = _mahalanobis2((z0 - q0, z1 - q1, wrap(z2 - q2)), _add9(pr, r))[0] <= self.gate
                self.rejections = self.rejections + 1 if agrees else 1
                self._pending = (zf, r)
                if self.reset_after is None or self.rejections < self.reset_after:
                    return False
                self.x = np.array([z0, z1, wrap(z2)])
                self.P = np.array(r).reshape(3, 3)
                self.rejections = 0
                self._pending = None
                self.resets += 1
                return True
        self.rejections = 0
        self._pending = None
        if si is None:
            si = _inv3(s)
        if si is None:  # a zero or non-finite determinant in floats: numpy's LU decides, as before
            try:
                si = np.linalg.inv(np.array(s).reshape(3, 3)).ravel().tolist()
            except np.linalg.LinAlgError:  # singular P + R (only reachable with gate=None): not fused
                return False
        x, p = _joseph(x0, x1, x2, p, r, y, si)
        self.x = np.array(x)
        self.P = np.array(p).reshape(3, 3)
        return True


def _floats3(a, name: str) -> list[float]:
    """A (3,) vector as 3 floats; the common float64 ndarray without validation, anything else
    through ``as_array`` (NaN allowed: the caller decides)."""
    if type(a) is np.ndarray and a.shape == (3,) and a.dtype == np.float64:
        return a.tolist()
    return as_array(a, name, trailing=(3,), finite=False).reshape(3).tolist()


def _floats33(a, name: str) -> list[float]:
    """A (3, 3) matrix as 9 floats, row-major (as :func:`_floats3`)."""
    if type(a) is np.ndarray and a.shape == (3, 3) and a.dtype == np.float64:
        return a.ravel().tolist()
    return as_array(a, name, trailing=(3, 3), finite=False).reshape(9).tolist()


def _add9(a, b) -> list[float]:
    """Sum of two 3x3 matrices given as 9 floats."""
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4],
            a[5] + b[5], a[6] + b[6], a[7] + b[7], a[8] + b[8]]


def _propagate(x, p, v: float, omega: float, dt: float, s00: float, s01: float, s10: float, s11: float):
    """Prediction of pose x (3 floats) with covariance p (9 floats, row-major) by odometry (v, omega)
    with covariance Sigma_u = [[s00, s01], [s10, s11]] over dt (Eq. 29).

    Returns (x', P', fq): x' = f(x, u) (3 floats), P' = F P F^T + G Sigma_u G^T (9 floats) and
    fq = (f02, f12, Q (9 floats)), from which ``F`` and ``Q`` are built when read. F has the
    structure [[1, 0, f02], [0, 1, f12], [0, 0, 1]] and G the last row (0, dt): the products skip
    only terms that are exact zeros, so they are numpy's dense ones up to summation order.
    """
    nx, ny, nth, f02, f12, g00, g01, g10, g11 = _unicycle_step(x[0], x[1], x[2], v, omega, dt)
    p00, p01, p02, p10, p11, p12, p20, p21, p22 = p
    # F P: rows 0 and 1 gain f02, f12 times row 2.
    a00, a01, a02 = p00 + f02 * p20, p01 + f02 * p21, p02 + f02 * p22
    a10, a11, a12 = p10 + f12 * p20, p11 + f12 * p21, p12 + f12 * p22
    # G Sigma_u (3, 2); then (G Sigma_u) G^T.
    b00, b01 = g00 * s00 + g01 * s10, g00 * s01 + g01 * s11
    b10, b11 = g10 * s00 + g11 * s10, g10 * s01 + g11 * s11
    b20, b21 = dt * s10, dt * s11
    q00, q01, q02 = b00 * g00 + b01 * g01, b00 * g10 + b01 * g11, b01 * dt
    q10, q11, q12 = b10 * g00 + b11 * g01, b10 * g10 + b11 * g11, b11 * dt
    q20, q21, q22 = b20 * g00 + b21 * g01, b20 * g10 + b21 * g11, b21 * dt
    # (F P) F^T + Q: columns 0 and 1 gain f02, f12 times column 2.
    new_p = (a00 + f02 * a02 + q00, a01 + f12 * a02 + q01, a02 + q02,
             a10 + f02 * a12 + q10, a11 + f12 * a12 + q11, a12 + q12,
             p20 + f02 * p22 + q20, p21 + f12 * p22 + q21, p22 + q22)
    return (nx, ny, nth), new_p, (f02, f12, q00, q01, q02, q10, q11, q12, q20, q21, q22)


def _inv3(s) -> tuple[float, ...] | None:
    """Inverse of the 3x3 matrix s (9 floats, row-major) by its adjugate, or None if its
    determinant is zero or not finite (callers then fall back on numpy's LU)."""
    s00, s01, s02, s10, s11, s12, s20, s21, s22 = s
    c00 = s11 * s22 - s12 * s21
    c01 = s12 * s20 - s10 * s22
    c02 = s10 * s21 - s11 * s20
    det = s00 * c00 + s01 * c01 + s02 * c02
    if det == 0.0 or not math.isfinite(det):
        return None
    return (c00 / det, (s02 * s21 - s01 * s22) / det, (s01 * s12 - s02 * s11) / det,
            c01 / det, (s00 * s22 - s02 * s20) / det, (s02 * s10 - s00 * s12) / det,
            c02 / det, (s01 * s20 - s00 * s21) / det, (s00 * s11 - s01 * s10) / det)


def _mahalanobis2(y, s) -> tuple[float, tuple[float, ...] | None]:
    """(y^T S^-1 y, S^-1) for y (3 floats) and S (9 floats, row-major); the distance is inf when S is
    singular or anything is not finite, S^-1 None when not computed in floats.

    A zero or non-finite determinant (singular, non-finite, or under/overflowing S) goes to
    numpy's LU solve as before, so that those edge cases keep its exact verdict.
    """
    si = _inv3(s)
    y0, y1, y2 = y
    if si is None:
        try:
            d2 = float(np.array(y) @ np.linalg.solve(np.array(s).reshape(3, 3), np.array(y)))
        except np.linalg.LinAlgError:
            return _INF, None
    else:
        i00, i01, i02, i10, i11, i12, i20, i21, i22 = si
        d2 = (y0 * (i00 * y0 + i01 * y1 + i02 * y2) + y1 * (i10 * y0 + i11 * y1 + i12 * y2)
              + y2 * (i20 * y0 + i21 * y1 + i22 * y2))
    return (d2 if math.isfinite(d2) and d2 >= 0.0 else _INF), si


def _joseph(x0: float, x1: float, x2: float, p, r, y, si) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Kalman update with H = I, as filterpy's ``ExtendedKalmanFilter.update``.

    p, r, si: P, R and S^-1 = (P + R)^-1 as 9 floats (row-major); y the residual (3 floats).
    K = P S^-1, x' = x + K y (heading wrapped), P' = (I - K) P (I - K)^T + K R K^T (Joseph's
    form, valid for any gain; not symmetrized). Returns (x' (3 floats), P' (9 floats)).
    """
    k = _mul33(p, si)
    k00, k01, k02, k10, k11, k12, k20, k21, k22 = k
    y0, y1, y2 = y
    x = (x0 + (k00 * y0 + k01 * y1 + k02 * y2), x1 + (k10 * y0 + k11 * y1 + k12 * y2),
         wrap(x2 + (k20 * y0 + k21 * y1 + k22 * y2)))
    a = (1.0 - k00, -k01, -k02, -k10, 1.0 - k11, -k12, -k20, -k21, 1.0 - k22)  # I - K
    return x, tuple(_add9(_mul33t(_mul33(a, p), a), _mul33t(_mul33(k, r), k)))


def _mul33(a, b) -> tuple[float, ...]:
    """a b for 3x3 matrices as 9 floats, row-major."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = a
    b00, b01, b02, b10, b11, b12, b20, b21, b22 = b
    return (a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21, a00 * b02 + a01 * b12 + a02 * b22,
            a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21, a10 * b02 + a11 * b12 + a12 * b22,
            a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21, a20 * b02 + a21 * b12 + a22 * b22)


def _mul33t(a, b) -> tuple[float, ...]:
    """a b^T for 3x3 matrices as 9 floats, row-major."""
    return _mul33(a, (b[0], b[3], b[6], b[1], b[4], b[7], b[2], b[5], b[8]))


def covariance_trigger(P: np.ndarray, threshold: float) -> bool:
    """Ask for an observation when the filter's own position std sqrt(P_xx + P_yy) exceeds ``threshold`` (m)."""
    return bool(np.sqrt(P[0, 0] + P[1, 1]) > threshold)


def error_trigger(estimate: np.ndarray, truth: np.ndarray, threshold: float) -> bool:
    """The thesis's rule (Sec. 6.1.3): observe when the true position error exceeds ``threshold`` (m).

    Needs the ground truth, which a robot never has: kept only as a comparison.
    """
    return bool(np.hypot(estimate[0] - truth[0], estimate[1] - truth[1]) > threshold)


def check_reset(reset_after: int | None, reset_precision: float | None) -> None:
    """The re-initialization settings of an intermittent EKF: ``reset_after`` agreeing rejected
    fixes (>= 1, or None: never), each at most ``reset_precision`` times the filter's position
    variance (> 0, or None: any). ValueError naming the bad one."""
    if reset_after is not None and reset_after < 1:
        raise ValueError(f"reset_after: must be >= 1 or None, got {reset_after}")
    if reset_precision is not None and not reset_precision > 0:
        raise ValueError(f"reset_precision: must be > 0 or None, got {reset_precision}")
