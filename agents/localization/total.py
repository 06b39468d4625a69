"""ToTal: three-object triangulation from bearings (Sec. 3.3; Pierlot & Van Droogenbroeck 2014).

The thesis's Algorithm 1 is misprinted (``y'3 = y2 - y2`` and the signs of the (2,3) circle
centre); this module implements the published algorithm, checked against the forward bearing
model to 1e-9 m (see the design notes' errata):

    x'1 = x1 - x2, y'1 = y1 - y2, x'3 = x3 - x2, y'3 = y3 - y2                   (Eq. 15)
    T12 = cot(a2 - a1), T23 = cot(a3 - a2), T31 = (1 - T12 T23) / (T12 + T23)     (Eq. 8)
    x'12 = x'1 + T12 y'1,  y'12 = y'1 - T12 x'1
    x'23 = x'3 - T23 y'3,  y'23 = y'3 + T23 x'3
    x'31 = (x'3 + x'1) + T31 (y'3 - y'1),  y'31 = (y'3 + y'1) - T31 (x'3 - x'1)
    k'31 = x'1 x'3 + y'1 y'3 + T31 (x'1 y'3 - x'3 y'1)
    D = (x'12 - x'23)(y'23 - y'31) - (y'12 - y'23)(x'23 - x'31)
    xR = x2 + k'31 (y'12 - y'23) / D,  yR = y2 + k'31 (x'23 - x'12) / D             (Eqs. 16-17)
    theta = atan2(y1 - yR, x1 - xR) - a1                                          (Eq. 18)

Special cases (Observation 1): when the robot stands on the line through two beacons, the
bearing difference of that pair is 0 or pi and its cotangent is infinite. Instead of clamping the
cotangent, the pair is rotated to the front, (1, 2), and the position is computed from the
equations multiplied through by sin(a2 - a1), which are finite and exact in the limit. On the
beacons' circumcircle D = 0 and the position is undetermined: flagged invalid, position NaN.
|D| is 8 times the area of the triangle of the circle centres; 1/|D| is the published
reliability measure.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from beaconswarm.agents.localization.checks import as_array, broadcast_leading
from beaconswarm.agents.localization.geometry import wrap_angle

#: |sin| of a bearing difference below which the pair is treated with the exact-limit branch.
COLLINEAR_TOL = 1e-6
#: |D| relative to the squared beacon spread below which the robot is on the circumcircle.
SINGULAR_TOL = 1e-10
#: Elements per block: temporaries stay in cache, which is what makes batched numpy fast here.
_BLOCK = 4096


class Triangulation(NamedTuple):
    """Result of :func:`total`.

    position : (..., 2) robot position; NaN where not ``valid``.
    heading : (...,) robot heading in (-pi, pi]; NaN where not ``valid``.
    reliability : (...,) 1/|D|, the published measure (Pierlot & Van Droogenbroeck): the position
        error scales with it, so it grows without bound towards the circumcircle; 0 where not
        ``valid`` (and 0 on the lines through two beacons, where D is infinite).
    valid : (...,) False on the circumcircle or for degenerate geometry.
    """

    position: np.ndarray
    heading: np.ndarray
    reliability: np.ndarray
    valid: np.ndarray


def total(beacons: np.ndarray, bearings: np.ndarray) -> Triangulation:
    """Triangulate a robot's pose from the bearings of three beacons (ToTal, Eqs. 15-18).

    Parameters
    ----------
    beacons : (..., 3, 2) beacon positions (any ordering, anywhere in the plane).
    bearings : (..., 3) bearings in radians, counter-clockwise in the robot frame.

    Leading shapes broadcast against each other.
    """
    beacons = as_array(beacons, "beacons", trailing=(3, 2))
    bearings = as_array(bearings, "bearings", trailing=(3,))
    lead = broadcast_leading("beacons", beacons.shape[:-2], "bearings", bearings.shape[:-1])
    out = total_rows(np.broadcast_to(beacons, lead + (3, 2)).reshape(-1, 6), np.broadcast_to(bearings, lead + (3,)).reshape(-1, 3))
    valid = out[:, 4] > 0.5
    return Triangulation(
        position=out[:, 0:2].reshape(lead + (2,)),
        heading=out[:, 2].reshape(lead),
        reliability=out[:, 3].reshape(lead),
        valid=valid.reshape(lead),
    )


def total_rows(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """:func:`total` on rows, unchecked (the callers' inputs are checked already): b (n, 6) =
    x1 y1 x2 y2 x3 y3, a (n, 3) -> (n, 5) = xR, yR, theta, reliability, valid (1.0 or 0.0)."""
    n = b.shape[0]
    out = np.empty((n, 5))
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        _total_block(b[start:stop], a[start:stop], out[start:stop])
    return out


def _total_block(b: np.ndarray, a: np.ndarray, out: np.ndarray) -> None:
    """ToTal on one block: b (n, 6) = x1 y1 x2 y2 x3 y3, a (n, 3); writes out (n, 5)."""
    x1, y1, x2, y2, x3, y3 = np.ascontiguousarray(b.T)
    a1, a2, a3 = np.ascontiguousarray(a.T)
    x1p = x1 - x2
    y1p = y1 - y2
    x3p = x3 - x2
    y3p = y3 - y2
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # cot as 1/tan: one transcendental call per pair instead of sin and cos.
        t12 = 1.0 / np.tan(a2 - a1)
        t23 = 1.0 / np.tan(a3 - a2)
        t31 = (1.0 - t12 * t23) / (t12 + t23)
        x12 = x1p + t12 * y1p
        y12 = y1p - t12 * x1p
        x23 = x3p - t23 * y3p
        y23 = y3p + t23 * x3p
        x31 = (x3p + x1p) + t31 * (y3p - y1p)
        y31 = (y3p + y1p) - t31 * (x3p - x1p)
        k31 = x1p * x3p + y1p * y3p + t31 * (x1p * y3p - x3p * y1p)
        dx12 = y12 - y23
        dy12 = x23 - x12
        det = (x12 - x23) * (y23 - y31) - dx12 * (x23 - x31)
        scale = k31 / det
        out[:, 0] = x2 + scale * dx12
        out[:, 1] = y2 + scale * dy12
        absdet = np.abs(det)
        out[:, 3] = 1.0 / absdet
    spread = x1p * x1p + y1p * y1p + x3p * x3p + y3p * y3p
    # |cot| > 1/tol  <=>  |sin| < tol (to first order): the pair is (nearly) collinear with the robot.
    big = 1.0 / COLLINEAR_TOL
    near_line = ~((np.abs(t12) < big) & (np.abs(t23) < big) & (np.abs(t31) < big))
    singular = ~(absdet > SINGULAR_TOL * spread)
    out[:, 4] = 1.0
    if near_line.any():
        idx = np.flatnonzero(near_line)
        _total_collinear(b[idx], a[idx], out, idx)
        singular[idx] = out[idx, 4] < 0.5
    # Heading from beacon 1 (Eq. 18); a robot standing on beacon 1 uses beacon 2 instead.
    hx = x1 - out[:, 0]
    hy = y1 - out[:, 1]
    ha = a1
    close = hx * hx + hy * hy < 1e-12 * spread
    if close.any():
        hx = np.where(close, x2 - out[:, 0], hx)
        hy = np.where(close, y2 - out[:, 1], hy)
        ha = np.where(close, a2, a1)
    out[:, 2] = wrap_angle(np.arctan2(hy, hx) - ha)
    if singular.any():
        out[singular, 0:3] = np.nan
        out[singular, 3] = 0.0
        out[singular, 4] = 0.0


def _total_collinear(b: np.ndarray, a: np.ndarray, out: np.ndarray, idx: np.ndarray) -> None:
    """Exact-limit branch: the most nearly collinear pair is rotated to (1, 2) and the (1, 2)
    circle's equations are multiplied through by s12 = sin(a2 - a1), finite as s12 -> 0.

    A cyclic rotation of the beacons keeps the triangulation unchanged; with T12 infinite,
    T31 = cot(a1 - a3) stays finite. Two collinear pairs at once (robot on a beacon, or all
    beacons on one line) have no unique solution and are flagged invalid.
    """
    sines = np.abs(np.sin(np.stack([a[:, 1] - a[:, 0], a[:, 2] - a[:, 1], a[:, 0] - a[:, 2]], axis=1)))
    shift = np.argmin(sines, axis=1)  # 0: pair (1,2); 1: pair (2,3); 2: pair (3,1)
    order = (np.arange(3)[None, :] + shift[:, None]) % 3
    bb = np.take_along_axis(b.reshape(-1, 3, 2), order[:, :, None], axis=1)
    aa = np.take_along_axis(a, order, axis=1)
    x1, y1 = bb[:, 0, 0], bb[:, 0, 1]
    x2, y2 = bb[:, 1, 0], bb[:, 1, 1]
    x3, y3 = bb[:, 2, 0], bb[:, 2, 1]
    a1, a2, a3 = aa[:, 0], aa[:, 1], aa[:, 2]
    x1p, y1p, x3p, y3p = x1 - x2, y1 - y2, x3 - x2, y3 - y2
    s12, c12 = np.sin(a2 - a1), np.cos(a2 - a1)
    s23, c23 = np.sin(a3 - a2), np.cos(a3 - a2)
    s31, c31 = np.sin(a1 - a3), np.cos(a1 - a3)
    spread = x1p * x1p + y1p * y1p + x3p * x3p + y3p * y3p
    two_lines = np.sort(np.abs(np.stack([s12, s23, s31], axis=1)), axis=1)[:, 1] < COLLINEAR_TOL
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t23 = c23 / s23
        t31 = c31 / s31
        # s12-scaled centre of the (1, 2) circle: finite for s12 = 0.
        x12s = s12 * x1p + c12 * y1p
        y12s = s12 * y1p - c12 * x1p
        x23 = x3p - t23 * y3p
        y23 = y3p + t23 * x3p
        x31 = (x3p + x1p) + t31 * (y3p - y1p)
        y31 = (y3p + y1p) - t31 * (x3p - x1p)
        k31 = x1p * x3p + y1p * y3p + t31 * (x1p * y3p - x3p * y1p)
        dxs = y12s - s12 * y23
        dys = s12 * x23 - x12s
        dets = (x12s - s12 * x23) * (y23 - y31) - dxs * (x23 - x31)
        xr = x2 + k31 * dxs / dets
        yr = y2 + k31 * dys / dets
        rel = np.abs(s12) / np.abs(dets)
    bad = two_lines | ~(np.abs(dets) > SINGULAR_TOL * spread) | ~np.isfinite(xr) | ~np.isfinite(yr)
    out[idx, 0] = xr
    out[idx, 1] = yr
    out[idx, 3] = rel
    out[idx, 4] = np.where(bad, 0.0, 1.0)
