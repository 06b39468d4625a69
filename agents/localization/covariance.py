"""First-order uncertainty of ToTal: Jacobian, covariance and variance maps (Sec. 3.4, Figs. 42-45, 50).

The thesis's derivation (Eqs. 20-21) drops terms and mis-differentiates T31; instead the
Jacobian of the whole ToTal map over its nine inputs (three beacon positions, three bearings) is
taken exactly by implicit differentiation. ToTal returns the pose (x, y, theta) that solves the
three bearing equations

    F_i = atan2(y_i - y, x_i - x) - theta - a_i = 0,      i = 1, 2, 3,

so with A = dF/d(x, y, theta) (rows (u_i, v_i, -1), u_i = (y_i - y)/r_i^2, v_i = -(x_i - x)/r_i^2)
and dF/d(inputs) = -M, M[i] = (u_i, v_i) on beacon i's coordinates and 1 on a_i,

    J = d(x, y, theta)/d(inputs) = A^-1 M                                   (3 x 9)
    Cov = J Sigma J^T = A^-1 diag(s_i) A^-T,   s_i = g_i Sigma_Bi g_i^T + sigma_ai^2,  g_i = (u_i, v_i)

because each beacon's error enters only its own bearing equation. det(A) = 0 exactly on the
circle through the three beacons, where ToTal's D = 0: the covariance is infinite there.
A beacon's isotropic position variance sigma_B^2 acts like a bearing variance sigma_B^2 / r_i^2.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from beaconswarm.agents.localization.checks import as_array, broadcast_leading, nonnegative
from beaconswarm.agents.localization.geometry import bearings_to, wrap_angle
from beaconswarm.agents.localization.total import total, total_rows

_BLOCK = 8192


def _rows(bx: np.ndarray, by: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, r^2) of the bearing equation of beacons (bx, by) at robot position (x, y).

    A robot standing on a beacon (r = 0) has no bearing to it: u, v are NaN there, quietly.
    """
    dx = bx - x
    dy = by - y
    r2 = dx * dx + dy * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        return dy / r2, -dx / r2, r2


def _adjugate(u: np.ndarray, v: np.ndarray) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], np.ndarray]:
    """Columns of adj(A) and det(A) for A with rows (u_i, v_i, -1); u, v are (3, ...) arrays.

    Column i of A^-1 is (r_j x r_k) / det(A) for cyclic (i, j, k).
    """
    cols = []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        cols.append((v[k] - v[j], u[j] - u[k], u[j] * v[k] - v[j] * u[k]))
    det = u[0] * cols[0][0] + v[0] * cols[0][1] - cols[0][2]
    return cols, det


def _sandwich(cols, det: np.ndarray, s: np.ndarray) -> np.ndarray:
    """sum_i s_i c_i c_i^T / det^2 as (..., 3, 3); s is (3, ...)."""
    shape = det.shape
    cov = np.zeros(shape + (3, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_det2 = 1.0 / (det * det)
    for i in range(3):
        c = cols[i]
        w = s[i] * inv_det2
        for p in range(3):
            for q in range(p, 3):
                term = w * c[p] * c[q]
                cov[..., p, q] += term
    cov[..., 1, 0] = cov[..., 0, 1]
    cov[..., 2, 0] = cov[..., 0, 2]
    cov[..., 2, 1] = cov[..., 1, 2]
    return cov


def _beacon_terms(beacon_var, lead: tuple[int, ...]) -> tuple[str, np.ndarray]:
    """Classify ``beacon_var`` as scalar, (..., 3) isotropic or (..., 3, 2, 2) full."""
    var = as_array(beacon_var, "beacon_var")
    if var.ndim == 0:
        return "iso", np.broadcast_to(nonnegative(var, "beacon_var"), lead + (3,))
    if var.shape[-3:] == (3, 2, 2):
        if np.any(var[..., 0, 0] < 0) or np.any(var[..., 1, 1] < 0):
            raise ValueError("beacon_var: covariance diagonals must be >= 0")
        if not np.allclose(var[..., 0, 1], var[..., 1, 0]):
            raise ValueError("beacon_var: (..., 3, 2, 2) covariances must be symmetric")
        broadcast_leading("beacon_var", var.shape[:-3], "beacons/bearings", lead)
        return "full", np.broadcast_to(var, lead + (3, 2, 2))
    if var.shape[-1:] == (3,):
        broadcast_leading("beacon_var", var.shape[:-1], "beacons/bearings", lead)
        return "iso", np.broadcast_to(nonnegative(var, "beacon_var"), lead + (3,))
    raise ValueError(f"beacon_var: expected a scalar, (..., 3) or (..., 3, 2, 2), got shape {var.shape}")


def _bearing_terms(bearing_var, lead: tuple[int, ...]) -> np.ndarray:
    var = as_array(bearing_var, "bearing_var")
    if var.ndim and var.shape[-1:] != (3,):
        raise ValueError(f"bearing_var: expected a scalar or (..., 3), got shape {var.shape}")
    if var.ndim:
        broadcast_leading("bearing_var", var.shape[:-1], "beacons/bearings", lead)
    return np.broadcast_to(nonnegative(var, "bearing_var"), lead + (3,))


def _equation_variances(kind: str, bvar: np.ndarray, avar: np.ndarray, u, v, r2) -> np.ndarray:
    """s_i = g_i Sigma_Bi g_i^T + sigma_ai^2 as a (3, ...) array."""
    s = []
    for i in range(3):
        if kind == "iso":
            s.append(bvar[..., i] / r2[i] + avar[..., i])
        else:
            sig = bvar[..., i, :, :]
            s.append(u[i] * u[i] * sig[..., 0, 0] + 2 * u[i] * v[i] * sig[..., 0, 1] + v[i] * v[i] * sig[..., 1, 1] + avar[..., i])
    return np.stack(s)


def total_jacobian(beacons: np.ndarray, bearings: np.ndarray) -> np.ndarray:
    """Jacobian of ToTal's (x, y, theta) over its inputs (x1, y1, x2, y2, x3, y3, a1, a2, a3).

    beacons (..., 3, 2), bearings (..., 3) -> (..., 3, 9); NaN where ToTal is invalid.
    """
    beacons = as_array(beacons, "beacons", trailing=(3, 2))
    bearings = as_array(bearings, "bearings", trailing=(3,))
    tri = total(beacons, bearings)
    lead = tri.valid.shape
    b = np.broadcast_to(beacons, lead + (3, 2))
    x, y = tri.position[..., 0], tri.position[..., 1]
    u, v, _ = _rows(np.moveaxis(b[..., 0], -1, 0), np.moveaxis(b[..., 1], -1, 0), x, y)
    cols, det = _adjugate(u, v)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.stack([np.stack(c, axis=-1) for c in cols], axis=-1) / det[..., None, None]  # (..., 3, 3)
    m = np.zeros(lead + (3, 9))
    for i in range(3):
        m[..., i, 2 * i] = u[i]
        m[..., i, 2 * i + 1] = v[i]
        m[..., i, 6 + i] = 1.0
    return inv @ m


def total_covariance(beacons: np.ndarray, bearings: np.ndarray, beacon_var, bearing_var) -> np.ndarray:
    """First-order covariance of ToTal's (x, y, theta), linearized at ToTal's solution.

    Parameters
    ----------
    beacons : (..., 3, 2) believed beacon positions.
    bearings : (..., 3) measured bearings (rad).
    beacon_var : scalar, (..., 3) isotropic variance per beacon (m^2), or (..., 3, 2, 2).
    bearing_var : scalar or (..., 3), bearing variance (rad^2).

    Returns
    -------
    (..., 3, 3) covariance of (x, y, theta); NaN where ToTal is invalid, inf on the circumcircle.
    """
    beacons = as_array(beacons, "beacons", trailing=(3, 2))
    bearings = as_array(bearings, "bearings", trailing=(3,))
    lead = broadcast_leading("beacons", beacons.shape[:-2], "bearings", bearings.shape[:-1])
    kind, bvar = _beacon_terms(beacon_var, lead)
    avar = _bearing_terms(bearing_var, lead)
    tri = total(beacons, bearings)
    b = np.broadcast_to(beacons, lead + (3, 2))
    u, v, r2 = _rows(np.moveaxis(b[..., 0], -1, 0), np.moveaxis(b[..., 1], -1, 0), tri.position[..., 0], tri.position[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        s = _equation_variances(kind, bvar, avar, u, v, r2)
        cols, det = _adjugate(u, v)
        return _sandwich(cols, det, s)


#: Sigma-point spread of :func:`total_covariance_unscented`: sqrt(n + kappa) with n + kappa = 3
#: (Julier & Uhlmann's choice kappa = 3 - n, which matches the Gaussian's fourth moment per input).
UT_SPREAD = np.sqrt(3.0)


def total_covariance_unscented(beacons: np.ndarray, bearings: np.ndarray, beacon_var, bearing_var) -> np.ndarray:
    """Unscented (sigma-point) covariance of ToTal's (x, y, theta), centred on ToTal's estimate.

    The first-order covariance (:func:`total_covariance`) is evaluated at the *noisy* estimate; near
    the beacons' circumcircle, where det(A) (and ToTal's D) -> 0, the estimate's own covariance is
    far too small (median 2-D NEES ~3-7 at 0.1 R from the circle, ~1500 at 0.01 R, Table 2 beacons,
    sigma_A^2 = 0.001). Here every uncertain input z_k (bearing a_i; beacon coordinate along a
    column of the square root of Sigma_Bi) is moved by +-sqrt(3) sigma_k and the exact ToTal map
    (Eqs. 15-18) re-evaluated:

        d_k^+- = T(z +- sqrt(3) sigma_k e_k) - T(z),        Cov = sum_k (d_k^+ d_k^+T + d_k^- d_k^-T) / 6

    (the unscented transform with n + kappa = 3, Julier & Uhlmann 2004, centred on the estimate
    T(z) rather than the sigma-point mean, which is the more conservative choice). For a linear map
    this equals J Sigma J^T exactly, so far from the circle it agrees with :func:`total_covariance`
    to second order; towards the circle the sigma points feel the curvature of ToTal and the
    covariance grows with the estimate's actual spread (median 2-D NEES ~0.9 at 0.1 R, ~2.3 at
    0.01 R; see tests/agents/localization/test_consistency.py).

    Parameters and returns as :func:`total_covariance`: beacons (..., 3, 2), bearings (..., 3),
    beacon_var scalar, (..., 3) or (..., 3, 2, 2), bearing_var scalar or (..., 3)
    -> (..., 3, 3); NaN where ToTal is invalid at the estimate or at any sigma point (a sigma point
    across the circumcircle: the fix carries no usable information).
    """
    beacons = as_array(beacons, "beacons", trailing=(3, 2))
    bearings = as_array(bearings, "bearings", trailing=(3,))
    lead = broadcast_leading("beacons", beacons.shape[:-2], "bearings", bearings.shape[:-1])
    kind, bvar = _beacon_terms(beacon_var, lead)
    avar = _bearing_terms(bearing_var, lead)
    b = np.broadcast_to(beacons, lead + (3, 2))
    a = np.broadcast_to(bearings, lead + (3,))
    if kind == "iso":
        _, _, cov = unscented_rows(b.reshape(-1, 6), a.reshape(-1, 3), bvar.reshape(-1, 3), avar.reshape(-1, 3))
        return cov.reshape(lead + (3, 3))
    # Perturbations: (K, ..., 3, 2) on the beacons and (K, ..., 3) on the bearings.
    db, da = [], []
    for i in range(3):
        e = np.zeros(lead + (3,))
        e[..., i] = UT_SPREAD * np.sqrt(avar[..., i])
        db.append(np.zeros(lead + (3, 2)))
        da.append(e)
    if np.any(bvar > 0):
        if kind == "iso":
            root = np.sqrt(bvar)[..., None, None] * np.eye(2)  # (..., 3, 2, 2), columns are the square-root axes
        else:
            w, vec = np.linalg.eigh(bvar)
            root = vec * np.sqrt(np.clip(w, 0.0, None))[..., None, :]
        for i in range(3):
            for col in range(2):
                e = np.zeros(lead + (3, 2))
                e[..., i, :] = UT_SPREAD * root[..., i, :, col]
                db.append(e)
                da.append(np.zeros(lead + (3,)))
    db = np.stack(db)
    da = np.stack(da)
    k = len(db)
    # One ToTal call for the centre and every sigma point (it works row by row: the same numbers
    # as three calls, at a third of the per-call cost).
    every = total(np.concatenate([b[None], b + db, b - db]), np.concatenate([a[None], a + da, a - da]))
    x = np.concatenate([every.position, every.heading[..., None]], axis=-1)  # (1 + 2K, ..., 3)
    x0, valid0 = x[0], every.valid[0]
    cov = np.zeros(lead + (3, 3))
    for half in (slice(1, 1 + k), slice(1 + k, 1 + 2 * k)):  # the + sigma points, then the -
        d = x[half] - x0  # (K, ..., 3)
        d[..., 2] = wrap_angle(d[..., 2])
        d = np.where(every.valid[half][..., None], d, np.nan)
        cov += np.einsum("k...i,k...j->...ij", d, d) / (2.0 * UT_SPREAD ** 2)
    cov[~valid0] = np.nan
    return cov


#: The sigma points of :func:`unscented_rows` as steps along the inputs (x1 y1 x2 y2 x3 y3 a1 a2
#: a3): the centre, then +sqrt(3) sigma_k, then -sqrt(3) sigma_k, for the bearings first, then
#: each beacon's x and y (the order of :func:`total_covariance_unscented`'s general path).
_SIGMA_STEPS = np.concatenate([np.zeros((1, 9)), np.eye(9)[[6, 7, 8, 0, 1, 2, 3, 4, 5]], -np.eye(9)[[6, 7, 8, 0, 1, 2, 3, 4, 5]]]) * UT_SPREAD
_SIGMA_INPUT = [0, 0, 1, 1, 2, 2]  # the beacon of each position input


def unscented_rows(b: np.ndarray, a: np.ndarray, beacon_var: np.ndarray, bearing_var: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`total_covariance_unscented` for isotropic beacon variances, on rows and unchecked,
    with ToTal at the centre too (a fix needs both: one ToTal call for everything).

    b (K, 6) = x1 y1 x2 y2 x3 y3, a (K, 3), beacon_var (K, 3) (m^2), bearing_var (K, 3) (rad^2),
    all finite and >= 0. Returns (pose (K, 3), valid (K,), covariance (K, 3, 3)) with pose and
    valid of ToTal at the inputs and the covariance as in :func:`total_covariance_unscented`.
    """
    k = b.shape[0]
    sigma = np.sqrt(np.concatenate([beacon_var[:, _SIGMA_INPUT], bearing_var], axis=1))  # (K, 9)
    rows = np.concatenate([b, a], axis=1)[:, None, :] + _SIGMA_STEPS[None] * sigma[:, None, :]  # (K, 19, 9)
    flat = rows.reshape(-1, 9)
    out = total_rows(flat[:, :6], flat[:, 6:]).reshape(k, 19, 5)
    x = out[..., :3]
    x0, valid0 = x[:, 0], out[:, 0, 4] > 0.5
    d = x[:, 1:] - x0[:, None, :]  # (K, 18, 3)
    d[..., 2] = wrap_angle(d[..., 2])
    d = np.where(out[:, 1:, 4:5] > 0.5, d, np.nan)
    cov = np.einsum("kri,krj->kij", d, d) / (2.0 * UT_SPREAD ** 2)
    cov[~valid0] = np.nan
    return x0, valid0, cov


class VarianceMap(NamedTuple):
    """Predicted position variances on a grid, each (H, W) in m^2: ``x``, ``y`` and
    ``mean`` = (x + y) / 2 (the quantity the thesis's maps plot); inf where singular."""

    x: np.ndarray
    y: np.ndarray
    mean: np.ndarray


def variance_map(beacons: np.ndarray, xs: np.ndarray, ys: np.ndarray, beacon_var, bearing_var, heading: float = 0.0) -> VarianceMap:
    """Triangulation variance as a function of the robot's position (Figs. 42-45, 50).

    The covariance is linearized at the true position of each grid point (the thesis's maps);
    to first order it does not depend on the robot's heading, which is validated and kept for
    the thesis's set-up (orientation 0).

    Parameters
    ----------
    beacons : (3, 2) beacon positions.
    xs : (W,) grid x coordinates; ys : (H,) grid y coordinates.
    beacon_var : scalar or (3,) isotropic variance per beacon (m^2), or (3, 2, 2).
    bearing_var : scalar or (3,) bearing variance (rad^2).
    heading : robot heading (rad).
    """
    beacons = as_array(beacons, "beacons", trailing=(3, 2))
    if beacons.shape != (3, 2):
        raise ValueError(f"beacons: expected shape (3, 2), got {beacons.shape}")
    xs = as_array(xs, "xs")
    ys = as_array(ys, "ys")
    if xs.ndim != 1 or ys.ndim != 1 or xs.size == 0 or ys.size == 0:
        raise ValueError(f"xs, ys: expected non-empty 1-D arrays, got shapes {xs.shape} and {ys.shape}")
    as_array(heading, "heading")
    kind, bvar = _beacon_terms(beacon_var, ())
    avar = _bearing_terms(bearing_var, ())
    gx = np.broadcast_to(xs[None, :], (ys.size, xs.size)).ravel()
    gy = np.broadcast_to(ys[:, None], (ys.size, xs.size)).ravel()
    out_x = np.empty(gx.size)
    out_y = np.empty(gx.size)
    bx = beacons[:, 0][:, None]
    by = beacons[:, 1][:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        for start in range(0, gx.size, _BLOCK):
            sl = slice(start, start + _BLOCK)
            u, v, r2 = _rows(bx, by, gx[sl], gy[sl])
            s = _equation_variances(kind, bvar, avar, u, v, r2)
            cols, det = _adjugate(u, v)
            inv_det2 = 1.0 / (det * det)
            vx = (s[0] * cols[0][0] ** 2 + s[1] * cols[1][0] ** 2 + s[2] * cols[2][0] ** 2) * inv_det2
            vy = (s[0] * cols[0][1] ** 2 + s[1] * cols[1][1] ** 2 + s[2] * cols[2][1] ** 2) * inv_det2
            out_x[sl] = vx
            out_y[sl] = vy
    bad = ~np.isfinite(out_x) | ~np.isfinite(out_y)
    out_x[bad] = np.inf
    out_y[bad] = np.inf
    shape = (ys.size, xs.size)
    vx, vy = out_x.reshape(shape), out_y.reshape(shape)
    return VarianceMap(x=vx, y=vy, mean=0.5 * (vx + vy))


def predicted_bearings(beacons: np.ndarray, xs: np.ndarray, ys: np.ndarray, heading: float = 0.0) -> np.ndarray:
    """Noise-free bearings (H, W, 3) of ``beacons`` (3, 2) from every grid point at ``heading``."""
    gx, gy = np.meshgrid(as_array(xs, "xs"), as_array(ys, "ys"))
    pose = np.stack([gx, gy, np.full_like(gx, float(heading))], axis=-1)
    return bearings_to(pose, np.broadcast_to(as_array(beacons, "beacons", trailing=(3, 2)), gx.shape + (3, 2)))
