"""Quadrotor body model (Sec. 3.5.3) in the plane, and the intermittent EKF on it (Secs. 3.5.4-3.5.5).

The thesis's model (Sec. 3.5.3) is the 12-state rigid body x = (x, y, z, v_x, v_y, v_z, phi,
theta, psi, p, q, r) driven by u = (T, tau_phi, tau_theta, tau_psi), z axis down (gravity +m g
on z, thrust -T along the body z axis), Euler angles Z-Y-X. Its translational rows, corrected
(derived from the rotation R = Rz(psi) Ry(theta) Rx(phi): the thrust acts along -T R e_z), read

    v_x' = F_A,x - (cos psi sin theta cos phi + sin psi sin phi) T / m
    v_y' = F_A,y - (sin psi sin theta cos phi - cos psi sin phi) T / m
    v_z' = F_A,z + g - cos theta cos phi T / m

and its Euler-rate rows (correct as printed)

    phi'   = p + sin phi tan theta q + cos phi tan theta r
    theta' = cos phi q - sin phi r
    psi'   = sin phi sec theta q + cos phi sec theta r.

Errata (the thrust rows and the Euler-rate reduction are checked against the rotation matrix in
tests/agents/localization/test_quadrotor.py): the printed v_y row has ``+ sin phi cos psi`` (it
is ``-``: the second entry of R e_z); the rows are written ``v_x = ...``
for ``v_x' = ...``; the v_z row has F_A,x for F_A,z; the q' row has ``I_z I_x / I_y`` for
``(I_z - I_x) / I_y``; and the two gyroscopic terms, both printed with ``+``, have opposite signs
for any sign convention of Omega_r (the torque is -omega x (0, 0, I_r Omega_r) = I_r Omega_r (-q, p, 0)).
The rotational rows do not enter the reduction below.

**Planar reduction** (what 2-D bearing localization needs: ToTal observes (x, y, psi) only).
The quadrotor holds its altitude (z' = v_z = v_z' = 0, so with F_A,z = 0 the thrust is
T / m = g / (cos phi cos theta)), and its inner attitude loop holds roll and pitch over a step
(phi' = theta' = 0). Then the Euler-rate rows give q = r tan phi and psi' = r / (cos phi cos theta),
and the translational rows become, in the world frame,

    p'   = v,                                   p = (x, y), v = (v_x, v_y)
    v'   = R(psi) b(phi, theta) - k v,          b = g (-tan theta, tan phi / cos theta)
    psi' = omega = r / (cos phi cos theta)

with R(psi) the plane rotation and F_A = -k v a linear drag per unit mass (the thesis leaves F_A
unspecified; ``drag`` = k, 0 by default). State (x, y, psi, v_x, v_y) (5,); inputs
u = (phi, theta, r) (3,): roll and pitch from the attitude estimator, yaw rate r from the gyro,
the quadrotor's "odometry" (Eq. 28's u(k)). The pose (x, y, psi) plays the unicycle's
(x, y, theta): bearings are taken in the horizontal plane from the yaw frame's x axis (a
levelled sensor, or the tilt's effect on bearings neglected).

**Discretization** (:func:`step`): the inputs are held over dt; the heading advances exactly,
psi(k+1) = psi + omega dt, and the acceleration a = R(psi_m) b is taken at the midpoint heading
psi_m = psi + omega dt / 2 (as the unicycle's, Eq. 29 in ``motion.py``); with a constant the drag
ODE is integrated exactly:

    v(k+1) = e^(-k dt) v + alpha a,     p(k+1) = p + alpha v + beta a,
    alpha = (1 - e^(-k dt)) / k,        beta = (dt - alpha) / k       (dt and dt^2 / 2 at k = 0).

The EKF (:class:`QuadrotorEKF`) predicts with this step and Q = G Sigma_u G^T (G = d step / d u),
fuses intermittent ToTal fixes (pose z (3,) with covariance R (3, 3), H = [I_3 0]) and gates them
as :class:`~agents.localization.ekf.IntermittentEKF` does. :func:`monte_carlo` compares it with
dead reckoning and ToTal alone on a figure-eight among the Table 2 beacons.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from beaconswarm.agents.localization import params
from beaconswarm.agents.localization.checks import as_array
from beaconswarm.agents.localization.covariance import total_covariance_unscented
from beaconswarm.agents.localization.ekf import GATE_99, check_reset
from beaconswarm.agents.localization.geometry import bearings_to, wrap, wrap_angle
from beaconswarm.agents.localization.total import total

#: Gravity (m/s^2).
GRAVITY = 9.81
#: Variance of the measured roll and of the measured pitch (rad^2): sigma = 0.005 rad (0.29 deg).
TILT_VAR = 0.005 ** 2
#: Variance of the measured yaw rate ((rad/s)^2): sigma = 0.02 rad/s.
YAW_RATE_VAR = 0.02 ** 2
#: Covariance of the measured inputs (phi, theta, r), (3, 3).
INPUT_VAR = np.diag([TILT_VAR, TILT_VAR, YAW_RATE_VAR])
#: Initial covariance of (x, y, psi, v_x, v_y) (m^2, m^2, rad^2, (m/s)^2, (m/s)^2).
P0 = np.diag([1e-4, 1e-4, 1e-4, 1e-4, 1e-4])
#: Observation matrix: ToTal observes the pose (x, y, psi), (3, 5).
H = np.hstack([np.eye(3), np.zeros((3, 2))])

_H = H.copy()  # private copy handed to filterpy (never mutated by callers)


def _drag_factors(drag: float, dt: float) -> tuple[float, float, float]:
    """(e^(-k dt), alpha, beta) of the exact drag integration (module docstring), k = ``drag`` >= 0.

    alpha = (1 - e^(-k dt)) / k and beta = (dt - alpha) / k, by series for small k dt (they are
    dt and dt^2 / 2 at k = 0; the series' first dropped terms are ~(k dt)^4 relative).
    """
    kd = drag * dt
    if kd < 1e-3:
        alpha = dt * (1.0 - kd / 2.0 + kd * kd / 6.0 - kd ** 3 / 24.0)
        beta = dt * dt * (0.5 - kd / 6.0 + kd * kd / 24.0 - kd ** 3 / 120.0)
        return math.exp(-kd), alpha, beta
    decay = math.exp(-kd)
    alpha = -math.expm1(-kd) / drag
    return decay, alpha, (dt - alpha) / drag


def _check_drag(drag: float) -> float:
    drag = float(drag)
    if not (drag >= 0.0 and math.isfinite(drag)):
        raise ValueError(f"drag: must be finite and >= 0, got {drag}")
    return drag


def body_acceleration(phi, theta, g: float = GRAVITY) -> np.ndarray:
    """Horizontal thrust acceleration in the yaw frame, b = g (-tan theta, tan phi / cos theta) (...,) -> (..., 2).

    Altitude hold: T / m = g / (cos phi cos theta) in the corrected v_x', v_y' rows of Sec. 3.5.3
    at psi = 0 (module docstring). Pitching nose down (theta < 0, z axis down) accelerates along +x.
    """
    phi = as_array(phi, "phi")
    theta = as_array(theta, "theta")
    return np.stack(np.broadcast_arrays(-g * np.tan(theta), g * np.tan(phi) / np.cos(theta)), axis=-1)


def thrust_direction(phi, theta, psi) -> np.ndarray:
    """World-frame direction of the thrust per unit T, -R e_z with R = Rz(psi) Ry(theta) Rx(phi) (...,) -> (..., 3).

    The corrected coefficients of T / m in the v_x', v_y', v_z' rows of Sec. 3.5.3:
    -(cos psi sin theta cos phi + sin psi sin phi), -(sin psi sin theta cos phi - cos psi sin phi),
    -cos theta cos phi.
    """
    phi, theta, psi = np.broadcast_arrays(as_array(phi, "phi"), as_array(theta, "theta"), as_array(psi, "psi"))
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return -np.stack([cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf], axis=-1)


def attitude_for(acceleration, psi_mid: float, velocity, drag: float = 0.0, g: float = GRAVITY) -> tuple[float, float]:
    """The roll and pitch (phi, theta) (rad) that give the world-frame ``acceleration`` (2,)
    (m/s^2) at the heading ``psi_mid`` and ``velocity`` (2,): :func:`body_acceleration`
    inverted, b = R(-psi_mid) (a + k v) = g (-tan theta, tan phi / cos theta) (a tracking
    controller's last step, as :func:`figure_eight` and ``quadrotor_follower`` apply it)."""
    ax, ay = np.asarray(acceleration, dtype=float) + drag * np.asarray(velocity, dtype=float)
    c, sn = math.cos(psi_mid), math.sin(psi_mid)
    bx, by = c * ax + sn * ay, -sn * ax + c * ay
    theta = -math.atan(bx / g)
    phi = math.atan(by * math.cos(theta) / g)
    return phi, theta


def step(state: np.ndarray, u: np.ndarray, dt: float, drag: float = 0.0, g: float = GRAVITY) -> np.ndarray:
    """One step of the planar quadrotor (module docstring): state (..., 5), u (..., 3) -> (..., 5).

    state = (x, y, psi, v_x, v_y) (m, m, rad, m/s, m/s); u = (phi, theta, r) (rad, rad, rad/s),
    held over ``dt`` (s); ``drag`` k (1/s), ``g`` (m/s^2). Leading shapes broadcast; psi is wrapped.
    """
    state = as_array(state, "state", trailing=(5,))
    u = as_array(u, "u", trailing=(3,))
    decay, alpha, beta = _drag_factors(_check_drag(drag), float(dt))
    phi, theta, r = u[..., 0], u[..., 1], u[..., 2]
    ct = np.cos(theta)
    omega = r / (np.cos(phi) * ct)
    bx, by = -g * np.tan(theta), g * np.tan(phi) / ct
    mid = state[..., 2] + 0.5 * omega * dt
    c, s = np.cos(mid), np.sin(mid)
    ax, ay = c * bx - s * by, s * bx + c * by
    out = np.empty(np.broadcast_shapes(state.shape, u.shape[:-1] + (5,)))
    out[..., 0] = state[..., 0] + alpha * state[..., 3] + beta * ax
    out[..., 1] = state[..., 1] + alpha * state[..., 4] + beta * ay
    out[..., 2] = wrap_angle(state[..., 2] + omega * dt)
    out[..., 3] = decay * state[..., 3] + alpha * ax
    out[..., 4] = decay * state[..., 4] + alpha * ay
    return out


def step_jacobian(state: np.ndarray, u: np.ndarray, dt: float, drag: float = 0.0,
                  g: float = GRAVITY) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`step` at one state (5,) and input (3,): F = d state' / d state (5, 5), G = d state' / d u (5, 3).

    With a = R(psi_m) b, da/dpsi = (-a_y, a_x) =: a_perp; omega = r / (cos phi cos theta) has
    d omega / d(phi, theta, r) = (omega tan phi, omega tan theta, 1 / (cos phi cos theta)); and
    db/dphi = g (0, sec^2 phi / cos theta), db/dtheta = g (-sec^2 theta, tan phi tan theta / cos theta).
    Then da/du = R(psi_m) db/du + a_perp (dt / 2) d omega / du, and the rows of (p, v) are
    (beta, alpha) times those of a.
    """
    state = as_array(state, "state", trailing=(5,))
    u = as_array(u, "u", trailing=(3,))
    if state.shape != (5,) or u.shape != (3,):
        raise ValueError(f"state, u: expected shapes (5,) and (3,), got {state.shape} and {u.shape}")
    _, F, G = _step_and_jacobian(state.tolist(), u.tolist(), float(dt), _check_drag(drag), float(g))
    return F, G


def _step_and_jacobian(s: list[float], u: list[float], dt: float, drag: float,
                       g: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`step` and :func:`step_jacobian` of one state, in Python floats (the filter's hot path:
    numpy's per-call overhead on (5,) arrays is most of the cost). s: 5 floats, u: 3 floats.

    Returns (state' (5,), F (5, 5), G (5, 3)); state' is :func:`step`'s to rounding (the same
    operations; asserted in the tests).
    """
    decay, alpha, beta = _drag_factors(drag, dt)
    phi, theta, r = u
    cf, ct = math.cos(phi), math.cos(theta)
    tf, tt = math.tan(phi), math.tan(theta)
    inv = 1.0 / (cf * ct)
    omega = r / (cf * ct)
    bx, by = -g * tt, g * tf / ct
    mid = s[2] + 0.5 * omega * dt
    c, sn = math.cos(mid), math.sin(mid)
    ax, ay = c * bx - sn * by, sn * bx + c * by
    new = np.array([s[0] + alpha * s[3] + beta * ax, s[1] + alpha * s[4] + beta * ay, wrap(s[2] + omega * dt),
                    decay * s[3] + alpha * ax, decay * s[4] + alpha * ay])
    # d b / d u (rows b_x, b_y; columns phi, theta, r) and d omega / d u.
    dbx_t = -g / (ct * ct)
    dby_f, dby_t = g / (cf * cf * ct), g * tf * tt / ct
    dw = (omega * tf, omega * tt, inv)
    half = 0.5 * dt
    # d a / d u = R(psi_m) d b / d u + (-a_y, a_x) (dt / 2) d omega / d u.
    dax = (-sn * dby_f - ay * half * dw[0], c * dbx_t - sn * dby_t - ay * half * dw[1], -ay * half * dw[2])
    day = (c * dby_f + ax * half * dw[0], sn * dbx_t + c * dby_t + ax * half * dw[1], ax * half * dw[2])
    F = np.array([[1.0, 0.0, -beta * ay, alpha, 0.0],
                  [0.0, 1.0, beta * ax, 0.0, alpha],
                  [0.0, 0.0, 1.0, 0.0, 0.0],
                  [0.0, 0.0, -alpha * ay, decay, 0.0],
                  [0.0, 0.0, alpha * ax, 0.0, decay]])
    G = np.array([[beta * dax[0], beta * dax[1], beta * dax[2]],
                  [beta * day[0], beta * day[1], beta * day[2]],
                  [dt * dw[0], dt * dw[1], dt * dw[2]],
                  [alpha * dax[0], alpha * dax[1], alpha * dax[2]],
                  [alpha * day[0], alpha * day[1], alpha * day[2]]])
    return new, F, G


def integrate(state0: np.ndarray, u: np.ndarray, dt: float, drag: float = 0.0, g: float = GRAVITY) -> np.ndarray:
    """Dead reckoning: :func:`step` from ``state0`` (..., 5) over inputs u (..., T, 3) -> states (..., T + 1, 5)."""
    state0 = as_array(state0, "state0", trailing=(5,))
    u = as_array(u, "u", trailing=(3,))
    if u.ndim < 2:
        raise ValueError(f"u: expected shape (..., T, 3), got {u.shape}")
    steps = u.shape[-2]
    out = np.empty(np.broadcast_shapes(state0.shape[:-1], u.shape[:-2]) + (steps + 1, 5))
    out[..., 0, :] = state0
    for k in range(steps):
        out[..., k + 1, :] = step(out[..., k, :], u[..., k, :], dt, drag, g)
    return out


def _pose_residual(z: np.ndarray, hx: np.ndarray) -> np.ndarray:
    """z - h(x) for poses (3,), heading wrapped (filterpy's ``residual``)."""
    y = z - hx
    y[2] = wrap(float(y[2]))
    return y


def _pose_of(x: np.ndarray) -> np.ndarray:
    """h(x) = H x: the pose (x, y, psi) of a state (5,)."""
    return x[:3]


def _observation_jacobian(x: np.ndarray) -> np.ndarray:
    """dh/dx = H (3, 5), constant."""
    return _H


class _Filter(ExtendedKalmanFilter):
    """filterpy's EKF whose prediction of x is the nonlinear :func:`step` (filterpy's documented
    override of ``predict_x``), computed with F and G by :meth:`QuadrotorEKF.predict` and held in
    ``x_next``."""

    x_next: np.ndarray

    def predict_x(self, u=0):
        self.x = self.x_next


class QuadrotorEKF:
    """EKF with intermittent ToTal observations on the planar quadrotor (Secs. 3.5.3-3.5.5).

    Built on filterpy's ``ExtendedKalmanFilter`` (dim_x = 5, dim_z = 3): ``predict`` sets F and
    Q = G Sigma_u G^T from :func:`step_jacobian` and runs filterpy's predict with x = f(x, u)
    (:func:`step`); ``update`` runs filterpy's update with H = [I_3 0] (Joseph form) and wraps the
    heading. The public methods and attributes are those of
    :class:`~agents.localization.ekf.IntermittentEKF` (``predict``, ``update``, ``mahalanobis2``,
    ``x``, ``P``, ``F``, ``Q``, ``rejections``, ``resets``), with the same gate and the same reset
    rule, so a robot behaviour can swap one for the other; only the input differs: ``predict(u,
    dt)`` takes the quadrotor's (phi, theta, r) instead of (v, omega, dt). ``pose`` and
    ``pose_covariance`` give the (3,) and (3, 3) blocks that the unicycle filter's x and P are.

    Gate and reset (as ``IntermittentEKF``): an observation whose innovation's squared
    Mahalanobis distance exceeds ``gate`` is rejected; ``reset_after`` consecutive sharp
    rejections (tr R_xy <= ``reset_precision`` tr P_xy) that agree with each other (each within
    the gate of the previous one carried forward by the model) re-initialize the filter on the
    latest: pose = z, pose covariance = R, the velocity and its covariance kept (a fix says
    nothing about the velocity), cross-covariances zeroed. A rejected fix is carried forward as
    the state (z, v) with covariance blockdiag(R, P_vv) at its rejection.

    Parameters
    ----------
    state0 : (5,) initial state (x, y, psi, v_x, v_y).
    P0 : (5, 5) initial covariance.
    input_var : (3, 3) covariance of the measured (phi, theta, r), or (3,) its diagonal.
    gate, reset_after, reset_precision : as ``IntermittentEKF`` (``None`` disables each).
    drag : linear drag k (1/s) of the model; g : gravity (m/s^2).
    """

    def __init__(self, state0: np.ndarray, P0: np.ndarray, input_var=INPUT_VAR, gate: float | None = GATE_99,
                 reset_after: int | None = 3, reset_precision: float | None = 4.0, drag: float = 0.0,
                 g: float = GRAVITY) -> None:
        state0 = as_array(state0, "state0", trailing=(5,))
        if state0.shape != (5,):
            raise ValueError(f"state0: expected shape (5,), got {state0.shape}")
        P0 = as_array(P0, "P0", trailing=(5, 5))
        if P0.shape != (5, 5):
            raise ValueError(f"P0: expected shape (5, 5), got {P0.shape}")
        q = as_array(input_var, "input_var")
        if q.shape == (3,):
            q = np.diag(q)
        if q.shape != (3, 3):
            raise ValueError(f"input_var: expected shape (3,) or (3, 3), got {q.shape}")
        if np.any(np.diag(q) < 0):
            raise ValueError("input_var: variances must be >= 0")
        check_reset(reset_after, reset_precision)
        self.input_var = q
        self.gate = gate
        self.reset_after = reset_after
        self.reset_precision = reset_precision
        self.drag = _check_drag(drag)
        self.g = float(g)
        self.rejections = 0
        self.resets = 0
        kf = _Filter(dim_x=5, dim_z=3)
        kf.x = state0.copy()
        kf.x[2] = wrap(float(kf.x[2]))
        kf.P = P0.copy()
        kf.F = np.eye(5)
        kf.Q = np.eye(5)
        self.kf = kf
        # Last rejected fix carried forward: (state (5,), covariance (5, 5)), or None.
        self._pending: tuple[np.ndarray, np.ndarray] | None = None

    # State, as IntermittentEKF's attributes (replaced, not mutated, by each step).
    @property
    def x(self) -> np.ndarray:
        """(5,) state estimate (x, y, psi, v_x, v_y)."""
        return self.kf.x

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self.kf.x = value

    @property
    def P(self) -> np.ndarray:
        """(5, 5) state covariance."""
        return self.kf.P

    @P.setter
    def P(self, value: np.ndarray) -> None:
        self.kf.P = value

    @property
    def F(self) -> np.ndarray:
        """(5, 5) state Jacobian of the last prediction (identity before any)."""
        return self.kf.F

    @property
    def Q(self) -> np.ndarray:
        """(5, 5) process noise G Sigma_u G^T of the last prediction (identity before any)."""
        return self.kf.Q

    @property
    def pose(self) -> np.ndarray:
        """(3,) pose estimate (x, y, psi): what ``IntermittentEKF.x`` is."""
        return self.kf.x[:3]

    @property
    def pose_covariance(self) -> np.ndarray:
        """(3, 3) covariance of ``pose``: what ``IntermittentEKF.P`` is."""
        return self.kf.P[:3, :3]

    def _process(self, x: np.ndarray, u: list[float], dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f(x, u), F, Q = G Sigma_u G^T) at state x (5,)."""
        new, F, G = _step_and_jacobian(x.tolist(), u, dt, self.drag, self.g)
        return new, F, G @ self.input_var @ G.T

    def predict(self, u: np.ndarray, dt: float) -> None:
        """Propagate with the measured inputs u = (phi, theta, r) (3,) over dt:
        x = f(x, u) (:func:`step`), P = F P F^T + G Sigma_u G^T (filterpy's predict)."""
        u = as_array(u, "u", trailing=(3,)).reshape(3).tolist()
        dt = float(dt)
        kf = self.kf
        kf.x_next, kf.F, kf.Q = self._process(kf.x, u, dt)
        kf.predict(u)
        if self._pending is not None:
            z, r = self._pending
            new, f, q = self._process(z, u, dt)
            self._pending = (new, f @ r @ f.T + q)

    def mahalanobis2(self, z: np.ndarray, R: np.ndarray) -> float:
        """Squared Mahalanobis distance y^T (H P H^T + R)^-1 y of observed pose z (3,) with
        covariance R (3, 3) (y = z - H x, heading wrapped); inf if singular or not finite."""
        z = as_array(z, "z", trailing=(3,), finite=False).reshape(3)
        R = as_array(R, "R", trailing=(3, 3), finite=False).reshape(3, 3)
        return _mahalanobis2(_pose_residual(z, self.kf.x[:3]), self.kf.P[:3, :3] + R)

    def update(self, z: np.ndarray, R: np.ndarray) -> bool:
        """Fuse an observed pose z (3,) = (x, y, psi) with covariance R (3, 3) (a ToTal fix).

        Returns False if the gate rejected it or it is not finite (state unchanged), True if it
        was fused or, on the ``reset_after``-th consecutive sharp rejection, taken as the new pose.
        """
        z = as_array(z, "z", trailing=(3,), finite=False).reshape(3).copy()
        R = as_array(R, "R", trailing=(3, 3), finite=False).reshape(3, 3)
        if not (np.isfinite(z).all() and np.isfinite(R).all()):
            return False  # an unusable fix: neither fused nor evidence
        kf = self.kf
        if self.gate is not None:
            d2 = _mahalanobis2(_pose_residual(z, kf.x[:3]), kf.P[:3, :3] + R)
            if not d2 <= self.gate:
                P = kf.P
                if self.reset_precision is not None and not R[0, 0] + R[1, 1] <= self.reset_precision * (P[0, 0] + P[1, 1]):
                    return False  # too vague to prove the filter lost: no count, chain kept
                agrees = False
                if self._pending is not None:
                    q, pq = self._pending
                    agrees = _mahalanobis2(_pose_residual(z, q[:3]), pq[:3, :3] + R) <= self.gate
                self.rejections = self.rejections + 1 if agrees else 1
                held = np.zeros((5, 5))
                held[:3, :3] = R
                held[3:, 3:] = P[3:, 3:]
                pose = np.array([z[0], z[1], wrap(float(z[2]))])
                self._pending = (np.concatenate([pose, kf.x[3:]]), held)
                if self.reset_after is None or self.rejections < self.reset_after:
                    return False
                kf.x = np.concatenate([pose, kf.x[3:]])
                kf.P = held
                self.rejections = 0
                self._pending = None
                self.resets += 1
                return True
        try:
            kf.update(z, _observation_jacobian, _pose_of, R=R, residual=_pose_residual)
        except np.linalg.LinAlgError:  # singular H P H^T + R (only reachable with gate=None)
            return False
        x = kf.x.copy()
        x[2] = wrap(float(x[2]))
        kf.x = x
        self.rejections = 0
        self._pending = None
        return True


def _mahalanobis2(y: np.ndarray, S: np.ndarray) -> float:
    """y^T S^-1 y for y (3,), S (3, 3); inf if S is singular or the result is not a finite number >= 0."""
    try:
        d2 = float(y @ np.linalg.solve(S, y))
    except np.linalg.LinAlgError:
        return math.inf
    return d2 if math.isfinite(d2) and d2 >= 0.0 else math.inf


# --- the Monte Carlo experiment ------------------------------------------------------------------

#: Figure-eight (a Lissajous 1:2 curve): centre (m), half-width and half-height (m), period (s),
#: constant yaw rate (rad/s), tracking gains (1/s^2, 1/s). Peak speed ~0.57 m/s, peak horizontal
#: acceleration ~0.75 m/s^2 (tilt up to ~4.4 deg): the velocity is a state of its own, the body
#: moves sideways and backwards in its frame and the heading turns independently of the path.
EIGHT_CENTRE = (0.5, 0.5)
EIGHT_HALF_WIDTH = 0.3
EIGHT_HALF_HEIGHT = 0.4
EIGHT_PERIOD = 8.0
EIGHT_YAW_RATE = 0.3
_KP, _KD = 4.0, 4.0
#: Probability that a ToTal fix arrives in a step (Sinopoli et al.'s lambda, Sec. 3.5.5).
ARRIVAL = 0.5


def figure_eight(dt: float = params.DT, period: float = EIGHT_PERIOD, loops: float = 1.0,
                 yaw_rate: float = EIGHT_YAW_RATE, drag: float = 0.0, g: float = GRAVITY) -> tuple[np.ndarray, np.ndarray]:
    """A quadrotor flying the figure-eight (x, y) = c + (w_x sin(2 w t), w_y sin(w t)), w = 2 pi / ``period``,
    yawing at ``yaw_rate``, for ``loops`` periods.

    The inputs are those a tracking controller applies: at step k the desired acceleration at
    t_k + dt / 2 plus a PD term on the tracking error, inverted for (phi, theta) through
    b = R(-psi_m) (a + k v) = g (-tan theta, tan phi / cos theta), and r = yaw_rate cos phi cos theta.
    The truth is :func:`integrate` of those inputs from the path's start, so it obeys the model.

    Returns (states (T + 1, 5), inputs u (T, 3)), T = round(loops period / dt).
    """
    drag = _check_drag(drag)
    steps = int(round(loops * period / dt))
    w = 2.0 * np.pi / period
    (cx, cy), hw, hh = EIGHT_CENTRE, EIGHT_HALF_WIDTH, EIGHT_HALF_HEIGHT

    def desired(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = np.array([cx + hw * np.sin(2 * w * t), cy + hh * np.sin(w * t)])
        v = np.array([2 * w * hw * np.cos(2 * w * t), w * hh * np.cos(w * t)])
        a = np.array([-4 * w * w * hw * np.sin(2 * w * t), -w * w * hh * np.sin(w * t)])
        return p, v, a

    p0, v0, _ = desired(0.0)
    states = np.empty((steps + 1, 5))
    states[0] = [p0[0], p0[1], 0.0, v0[0], v0[1]]
    u = np.empty((steps, 3))
    for k in range(steps):
        s = states[k]
        p, v, _ = desired(k * dt)
        a = desired((k + 0.5) * dt)[2] + _KP * (p - s[:2]) + _KD * (v - s[3:])
        phi, theta = attitude_for(a, s[2] + 0.5 * yaw_rate * dt, s[3:], drag, g)
        u[k] = [phi, theta, yaw_rate * np.cos(phi) * np.cos(theta)]
        states[k + 1] = step(s, u[k], dt, drag, g)
    return states, u


class MonteCarloResult(NamedTuple):
    """Result of :func:`monte_carlo`.

    rmse : position RMSE (m) over runs and steps 1..T of "dead_reckoning", "total" (ToTal alone:
        the last fix held, the start pose before the first), "ekf".
    errors : position error (m) per estimator, each (runs, T).
    ekf_nees : (T,) mean over runs of the EKF's NEES of the full state (5 dof).
    fused : mean number of fixes the EKF fused per run; arrived : mean number of usable fixes
        (arrived, valid, finite covariance) per run.
    truth : (T + 1, 5) the true states; runs, seed.
    """

    rmse: dict[str, float]
    errors: dict[str, np.ndarray]
    ekf_nees: np.ndarray
    fused: float
    arrived: float
    truth: np.ndarray
    runs: int
    seed: int


def monte_carlo(runs: int = 300, seed: int = 0, beacons: np.ndarray | None = None,
                bearing_var: float = params.BEARING_VAR, input_var=INPUT_VAR, arrival: float = ARRIVAL,
                dt: float = params.DT, loops: float = 1.0, drag: float = 0.0,
                p0: np.ndarray = P0) -> MonteCarloResult:
    """Dead reckoning vs ToTal alone vs the quadrotor EKF on the figure-eight (:func:`figure_eight`).

    Each run, as ``experiment.simulate_run`` for the unicycle: the initial estimate is the true
    start + N(0, p0) (5,); the measured inputs are the true ones + N(0, input_var) each step
    (dead reckoning integrates them from the initial estimate); each step the bearings of the
    three ``beacons`` (default Table 2) from the true pose get N(0, bearing_var) noise, ToTal
    (:func:`~agents.localization.total.total`) triangulates them and
    :func:`~agents.localization.covariance.total_covariance_unscented` gives R; the fix arrives
    with probability ``arrival`` (Sec. 3.5.5) and is usable when ToTal is valid and R finite.
    ToTal alone holds the last usable fix; the EKF (:class:`QuadrotorEKF`, default gate and
    reset) predicts with the measured inputs and updates on each usable fix.
    """
    if runs < 1:
        raise ValueError(f"runs: must be >= 1, got {runs}")
    if not 0.0 <= arrival <= 1.0:
        raise ValueError(f"arrival: must be in [0, 1], got {arrival}")
    beacons = params.beacons_table2() if beacons is None else as_array(beacons, "beacons", trailing=(3, 2)).reshape(3, 2)
    q = as_array(input_var, "input_var")
    q = np.diag(q) if q.shape == (3,) else q
    p0 = as_array(p0, "p0", trailing=(5, 5)).reshape(5, 5)
    truth, u = figure_eight(dt, loops=loops, drag=drag)
    steps = u.shape[0]
    rng = np.random.default_rng(seed)
    # Every run's random draws, in this order: initial estimates, measured inputs, bearings, arrivals.
    x0 = rng.multivariate_normal(truth[0], p0, runs)  # (runs, 5)
    u_meas = u + rng.multivariate_normal(np.zeros(3), q, (runs, steps))  # (runs, T, 3)
    bearings = bearings_to(truth[1:, :3], beacons) + rng.normal(0.0, np.sqrt(bearing_var), (runs, steps, 3))
    comes = rng.random((runs, steps)) < arrival
    b = np.broadcast_to(beacons, (runs, steps, 3, 2))
    tri = total(b, bearings)
    z = np.concatenate([tri.position, tri.heading[..., None]], axis=-1)  # (runs, T, 3)
    R = total_covariance_unscented(b, bearings, 0.0, bearing_var)  # (runs, T, 3, 3)
    usable = comes & tri.valid & np.isfinite(R).all(axis=(-2, -1))

    errors = {}
    dr = integrate(x0, u_meas, dt, drag)  # (runs, T + 1, 5)
    errors["dead_reckoning"] = np.hypot(*np.moveaxis(dr[:, 1:, :2] - truth[1:, :2], -1, 0))
    held = np.empty((runs, steps, 2))
    last = x0[:, :2]
    for k in range(steps):
        last = np.where(usable[:, k, None], z[:, k, :2], last)
        held[:, k] = last
    errors["total"] = np.hypot(*np.moveaxis(held - truth[1:, :2], -1, 0))

    xs = np.empty((runs, steps, 5))
    ps = np.empty((runs, steps, 5, 5))
    fused = 0
    for r in range(runs):
        ekf = QuadrotorEKF(x0[r], p0, q, drag=drag)
        for k in range(steps):
            ekf.predict(u_meas[r, k], dt)
            if usable[r, k]:
                fused += ekf.update(z[r, k], R[r, k])
            xs[r, k], ps[r, k] = ekf.x, ekf.P
    e = truth[1:] - xs
    e[..., 2] = wrap_angle(e[..., 2])
    errors["ekf"] = np.hypot(e[..., 0], e[..., 1])
    nees = np.einsum("rki,rki->rk", e, np.linalg.solve(ps, e[..., None])[..., 0])
    arrived = int(usable.sum())
    rmse = {name: float(np.sqrt(np.mean(err ** 2))) for name, err in errors.items()}
    return MonteCarloResult(rmse, errors, nees.mean(axis=0), fused / runs, arrived / runs, truth, runs, seed)
