"""Distributed cooperative refinement of beacon positions from all their bearings.

A beacon deployed hop by hop knows its position only through the triplet it triangulated from
(`network.self_localize`), so its error compounds with its hops from the anchors. Once deployed,
it sees every beacon within `self_range`; a static beacon stands at heading 0, so a bearing is a
WORLD-frame direction (Eq. 18 with theta = 0):

    a_ij = atan2(y_j - y_i, x_j - x_i) + N(0, sigma_A^2)

The local step (`refine_step`). Beacon i holds its neighbours at Gaussian beliefs N(m_j, Sigma_j)
and solves its own two coordinates. The bearing it measured to j, a_ij, and the one j measured
to it, a_ji, observe the same direction, so they merge into one measurement
z_j = a_ij + wrap(a_ji - pi - a_ij) / 2 of variance sigma_z^2 = sigma_A^2 / 2 (sigma_A^2 when only
one of them is known). With d_j = m_j - x,

    h_j(x) = atan2(d_j,y, d_j,x),      g_j = (-d_j,y, d_j,x) / |d_j|^2 = dh_j/dm_j = -dh_j/dx
    r_j = wrap(z_j - h_j(x))                                                    residual (rad)
    s_j = sigma_z^2 + g_j^T Sigma_j g_j              effective noise: m_j marginalized, linearized

(the neighbour's uncertainty enters like the thesis's s_i of Eq. 21, i.e. `total_covariance`
done right). Gauss-Newton on J(x) = sum_j r_j^2 / s_j + (x - mu_p)^T P^-1 (x - mu_p), the prior
term for anchors only, iterates

    A = sum_j g_j g_j^T / s_j + P^-1                                               (2 x 2)
    b = -sum_j g_j r_j / s_j + P^-1 (mu_p - x)
    x <- x + A^-1 b                                   (step halved while J does not decrease)

with the weights 1/s_j held fixed within a pass and refreshed between passes (iteratively
reweighted), from the current estimate or, when it fits clearly better, the weighted crossing of
the bearing lines. It returns x with covariance A^-1, re-linearized at the result. For
neighbours with independent errors that covariance is the Monte Carlo one (the module's test:
trace within 10%).

The schedule (`refine_network`) is a forward sweep, not an iteration to a fixed point:

1. The anchors, all within range of one another, solve their cluster jointly from their priors
   and the bearings among them (`refine_anchors`). The bearings fix the triangle's shape and
   orientation far better than sigma_B; its translation and scale stay with the priors. Each
   anchor then publishes its covariance with that frame held fixed (a few mm), which is what a
   bearing to it is sensitive to.
2. Every other beacon uses only its UPSTREAM neighbours, those deployed before it, with their
   current estimates and covariances. Each pairwise bearing factor is then used exactly once (by
   the later beacon of the pair, with both bearings), so no information echoes back, and the
   estimates flow outwards from the anchors in one wave: a beacon re-steps whenever an upstream
   neighbour re-broadcasts, and the run settles after about as many rounds as the longest
   upstream chain.

Why not a symmetric sweep (every neighbour, both ways, to a fixed point)? Measured on the
corridor below (seed 3, anchors believed at the truth, hop-by-hop RMS error 0.49 m, centralized
MAP 0.009 m):

- block-Jacobi / Gauss-Seidel: the bearings leave the network's translation and scale free, so
  only the anchors' priors hold those modes: the network's information matrix has smallest
  eigenvalue 0.22 m^-2 and largest 5.8e5, and a Jacobi sweep shrinks the slow mode by a factor
  1 - 1.5e-6 per round. 400 rounds left the error at 0.50 m (anchors clamped: still ~2600
  rounds per e-fold).
- Gaussian belief propagation (neighbours send cavity beliefs): on this dense loopy graph its
  variances came out ~25x (anchors) to ~80x (far end) too small in standard deviation, and
  400 rounds brought the error to 0.10 m only.
- Jacobi with the neighbours' full beliefs in s_j: information echoes back each round; the
  covariances collapse to a few mm and the error stalls at 0.12 m.

What the bearings cannot do: they fix the network's shape and orientation, but not its
translation or scale (a shifted or uniformly scaled network has the same bearings). Those come
only from the anchors' priors, and no estimator with this sensing does better
(`frame_covariance`): the anchors' centroid fixes the translation to sigma_B / sqrt(3) and their
spread fixes the scale to sigma_B / sqrt(sum_a |a - c|^2) = 40% for the default triangle (side
d_max = 0.25 m, sigma_B^2 = 0.01 m^2), i.e. ~0.7 m at the far end of a 2 m corridor. So
`refine_network`'s covariances are relative to the anchors' frame; add `frame_covariance` for
the world frame.

Measured by `corridor` (Algorithm 5 on the 2 m x 0.3 m corridor: 30 beacons, up to 20 hops, 336
bearings within 0.5 m, sigma_A^2 = 0.001 rad^2), median over seeds 0-9:

    anchors' beliefs          RMS error         farthest 3 hops    fraction < 0.1 m^2     rounds
    drawn from their prior    0.88 -> 0.28 m    1.63 -> 0.51 m     0.28 -> 0.68 (world)   17-21
    at the truth              0.22 -> 0.030 m   0.51 -> 0.049 m    0.27 -> 0.69 (world)   16-20

- Per-seed ratio refined / unrefined RMS: median 0.40 with the anchors drawn from their prior
  (7 of 10 seeds halve; in the other three the anchors' own frame error dominates), 0.11 with
  the anchors at the truth (9 of 10; the tenth was 0.033 m before and is 0.042 m after). The
  centralized MAP of the same measurements: median 0.26 m and 0.019 m.
- With 30% of the deliveries lost and a 5-round heartbeat: the same RMS errors (to 1e-4 m) in
  50-110 rounds.
- Covariances: the world-frame ones are honest with the anchors drawn from their prior (over 60
  seeds the empirical mean squared error is 0.8-1.1x the predicted one at every beacon; the
  median of e^T Sigma^-1 e / 2 is 0.62, ln 2 = 0.69 when honest). The frame-relative ones are
  honest for the anchors and hops 1-3 (0.88-1.14x), then increasingly overconfident: the
  local step treats the upstream neighbours' errors as independent, but they share their
  ancestors' drift, so at hops 17-20 the empirical mean squared error is 19-28x the predicted
  one (anchors at the truth, 60 seeds). The fraction of sample points below 0.1 m^2 is 0.998 with
  the frame-relative covariances and 0.68-0.69 with the world-frame ones; unrefined 0.27-0.28,
  from carried covariances that are far too pessimistic (median e^T Sigma^-1 e / 2 of 0.17 and
  0.002).
- One `refine_step` with 10 neighbours: ~0.4 ms (converged start) to ~0.8 ms (1 cm off).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment import params as P
from beaconswarm.agents.deployment.growth import Config, grow
from beaconswarm.agents.deployment.network import Network, self_localize
from beaconswarm.agents.deployment.quality import point_variance

RANK_TOL = 1e-3
"""Smallest / largest eigenvalue below which bearings count as parallel: for two directions
tan^2(angle / 2), i.e. lines crossing at less than ~3.6 degrees (about 2 sigma_A for
sigma_A^2 = 0.001 rad^2), where the crossing point is mostly noise."""
_MIN_DISTANCE = 1e-9  # m: a neighbour believed on top of me has no direction
_REWEIGHTS = 4  # outer reweighting passes of one step
_CONVERGED = 1e-9  # m: a Gauss-Newton or reweighting pass that moves less has converged


class Refined(NamedTuple):
    """Result of :func:`refine_step`.

    position : (2,) refined estimate x (m).
    covariance : (2, 2) A^-1 at x (m^2).
    residual : mean of r_j^2 / s_j over the directions used (about 1 when the model holds).
    directions : number of neighbours whose bearings were used.
    """

    position: np.ndarray
    covariance: np.ndarray
    residual: float
    directions: int


class Refinement(NamedTuple):
    """Result of :func:`refine_network`: `beliefs (N, 2)`, `covariances (N, 2, 2)`, and `rounds`,
    the last round in which a beacon moved by more than the tolerance."""

    beliefs: np.ndarray
    covariances: np.ndarray
    rounds: int


def _wrap(a):
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def _directions(neighbours, bearings_out, bearings_in, bearing_var):
    """Merged direction measurements: means (k, 2), covariances (k, 2, 2), z (k,), variances (k,)."""
    means, covs, z, var = [], [], [], []
    for j, value in neighbours.items():
        m = np.asarray(value[0], dtype=float).reshape(-1)
        c = np.asarray(value[1], dtype=float)
        if m.shape != (2,) or c.shape != (2, 2) or not (np.isfinite(m).all() and np.isfinite(c).all()):
            continue  # one bad packet must not stop the beacon
        angles = []
        if bearings_out.get(j) is not None:
            angles.append(float(bearings_out[j]))
        if bearings_in.get(j) is not None:
            angles.append(float(bearings_in[j]) - math.pi)  # j looked at me: the reverse direction
        angles = [a for a in angles if math.isfinite(a)]
        if not angles:
            continue
        means.append(m)
        covs.append(0.5 * (c + c.T))
        z.append(angles[0] if len(angles) == 1 else angles[0] + float(_wrap(angles[1] - angles[0])) / 2.0)
        var.append(bearing_var / len(angles))
    return np.array(means).reshape(-1, 2), np.array(covs).reshape(-1, 2, 2), np.array(z), np.array(var)


def _linearize(x, means, covs, z, zvar, p_inv, mu_p, s=None):
    """(A, b, J, r, s) of the local problem at x (module docstring); `s` given: J with those weights."""
    dx = means[:, 0] - x[0]
    dy = means[:, 1] - x[1]
    q = dx * dx + dy * dy
    with np.errstate(divide="ignore", invalid="ignore"):
        gx, gy = -dy / q, dx / q
    if s is None:
        s = zvar + gx * gx * covs[:, 0, 0] + 2.0 * gx * gy * covs[:, 0, 1] + gy * gy * covs[:, 1, 1]
    r = _wrap(z - np.arctan2(dy, dx))
    w = 1.0 / s
    wx, wy, wr = gx * w, gy * w, r * w
    axy = float(np.dot(gx, wy))
    a = np.array([[float(np.dot(gx, wx)), axy], [axy, float(np.dot(gy, wy))]]) + p_inv
    e = mu_p - x
    b = np.array([-float(np.dot(gx, wr)), -float(np.dot(gy, wr))]) + p_inv @ e
    return a, b, float(np.dot(r, wr) + e @ p_inv @ e), r, s


def _parallel(m: np.ndarray) -> bool:
    """Whether a `(2, 2)` information matrix fixes fewer than two directions."""
    if not np.isfinite(m).all():
        return True
    lam = np.linalg.eigvalsh(0.5 * (m + m.T))
    return not (lam[1] > 0) or lam[0] <= RANK_TOL * lam[1]


def _lines_start(x, means, covs, z, zvar, p_inv, mu_p):
    """Weighted intersection of the lines through m_j along z_j: a start that cannot be behind a neighbour."""
    n = np.stack([-np.sin(z), np.cos(z)], axis=1)  # n_j^T (x - m_j) = 0 on line j
    q = np.maximum(np.einsum("ki,ki->k", means - x, means - x), _MIN_DISTANCE**2)
    w = 1.0 / (q * zvar + np.einsum("ki,kij,kj->k", n, covs, n))  # perpendicular variance, m^2
    a = np.einsum("ki,kj,k->ij", n, n, w) + p_inv
    b = np.einsum("ki,kj,k,kj->i", n, n, w, means) + p_inv @ mu_p
    try:
        return np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        return None


def refine_step(
    me_estimate,
    prior: tuple | None,
    neighbours: Mapping,
    bearings_out: Mapping,
    bearings_in: Mapping,
    bearing_var: float,
    iterations: int = 5,
) -> Refined | None:
    """One local refinement of my own position (Gauss-Newton; equations in the module docstring).

    Parameters
    ----------
    me_estimate : (2,) my current estimate: the start and the linearization point.
    prior : None, or (mean (2,), covariance (2, 2)): an anchor's prior (non-anchors: None).
    neighbours : id -> (estimate (2,), covariance (2, 2)) of the neighbours to use.
    bearings_out : id -> bearing (rad, world frame) I measured to that neighbour.
    bearings_in : id -> bearing (rad, world frame) that neighbour measured to me.
    bearing_var : sigma_A^2 of one bearing (rad^2).
    iterations : Gauss-Newton iterations per reweighting pass (at most 4 passes), the neighbours
        held fixed.

    Neighbours without a bearing either way, with non-finite data, or believed on top of me are
    ignored. Returns None (the caller counts it and keeps its state) when the information is
    singular — without a prior that means fewer than two non-parallel bearings (`RANK_TOL`),
    also at the result — or anything is non-finite.
    """
    x = np.asarray(me_estimate, dtype=float).reshape(-1)
    if x.shape != (2,) or not np.isfinite(x).all() or not (bearing_var > 0):
        return None
    if prior is None:
        mu_p, p_inv = np.zeros(2), np.zeros((2, 2))
    else:
        mu_p = np.asarray(prior[0], dtype=float).reshape(2)
        pc = np.asarray(prior[1], dtype=float).reshape(2, 2)
        pc = 0.5 * (pc + pc.T)
        if not (np.isfinite(mu_p).all() and np.isfinite(pc).all()) or np.linalg.eigvalsh(pc)[0] <= 0:
            return None
        p_inv = np.linalg.inv(pc)
    means, covs, z, zvar = _directions(neighbours, bearings_out, bearings_in, bearing_var)
    keep = np.linalg.norm(means - x, axis=1) > _MIN_DISTANCE
    means, covs, z, zvar = means[keep], covs[keep], z[keep], zvar[keep]
    a, b, cost, r, s = _linearize(x, means, covs, z, zvar, p_inv, mu_p)
    if len(z):
        # Also start from where the bearing lines cross: from a start far off (a transient while
        # upstream beacons still move), or with a neighbour believed behind me, Gauss-Newton on
        # angles is ill-conditioned or slides the wrong way. Switch only for a clearly better fit,
        # so that a converged beacon re-stepping stays where it is.
        start = _lines_start(x, means, covs, z, zvar, p_inv, mu_p)
        if start is not None and np.isfinite(start).all():
            trial = _linearize(start, means, covs, z, zvar, p_inv, mu_p)
            if trial[2] < 0.5 * cost:
                x, (a, b, cost, r, s) = start, trial
    normals = np.stack([-np.sin(z), np.cos(z)], axis=1)
    if prior is None and (_parallel(normals.T @ normals) or _parallel(a)):
        return None
    # The weights 1/s_j are held fixed within an inner Gauss-Newton loop: s_j depends on x through
    # g_j, which the Gauss-Newton direction ignores, so with weights moving at every iteration the
    # line search can stall at start-dependent points or run away. With fixed weights J is an
    # honest objective and the loop converges; the outer loop then refreshes the weights at the
    # result (iteratively reweighted least squares), so the answer hardly depends on the start.
    for _ in range(_REWEIGHTS):
        weights = s
        x_outer = x
        for _ in range(iterations):
            try:
                dx = np.linalg.solve(a, b)
            except np.linalg.LinAlgError:
                return None
            if not np.isfinite(dx).all():
                return None
            step = 1.0
            while step > 1.0 / 64:
                trial = _linearize(x + step * dx, means, covs, z, zvar, p_inv, mu_p, weights)
                if np.isfinite(trial[2]) and trial[2] <= cost * (1 + 1e-12):
                    x = x + step * dx
                    a, b, cost, r, _ = trial
                    break
                step /= 2
            else:
                break  # no descent along the Gauss-Newton direction: at the (numerical) minimum
            if np.linalg.norm(step * dx) < _CONVERGED:
                break
        a, b, cost, r, s = _linearize(x, means, covs, z, zvar, p_inv, mu_p)
        if np.linalg.norm(x - x_outer) < _CONVERGED:
            break
    a, b, cost, r, s = _linearize(x, means, covs, z, zvar, p_inv, mu_p)  # the covariance at the result
    if prior is None and _parallel(a):
        return None  # walked off along nearly parallel lines
    if not (np.isfinite(a).all() and np.isfinite(x).all()):
        return None
    try:
        cov = np.linalg.inv(a)
    except np.linalg.LinAlgError:
        return None
    cov = 0.5 * (cov + cov.T)
    if not np.isfinite(cov).all() or np.linalg.eigvalsh(cov)[0] <= 0:
        return None
    return Refined(x, cov, float(np.mean(r * r / s)) if len(z) else 0.0, len(z))


def refine_network(
    true_positions,
    beliefs,
    covariances,
    anchors,
    bearings: Mapping,
    bearing_var: float,
    rounds: int = 200,
    tol: float = 1e-4,
    *,
    order=None,
    iterations: int = 5,
    loss: float = 0.0,
    heartbeat: int = 0,
    rng=None,
    trace: list | None = None,
) -> Refinement:
    """Emulate the distributed refinement over a radio, in synchronous rounds.

    First the anchors solve their cluster jointly (`refine_anchors`; they then hold their
    positions with their frame-relative covariances). Round 1 delivers every beacon's broadcast
    (estimate, covariance, its measured bearings). In each round a non-anchor that heard anything
    new from an upstream neighbour (deployed before it, by `order`) runs ONE `refine_step` with
    what it last heard from its upstream neighbours, and broadcasts again when its estimate or
    its sqrt(tr Sigma) moved by more than `tol` (m). Each
    delivery is lost with probability `loss`; with `heartbeat` > 0 every beacon also repeats its
    latest broadcast every `heartbeat` rounds, so that a lost last update is eventually heard. The
    run ends when nothing is left to deliver (with a heartbeat: when nobody moved and every
    beacon holds its upstream neighbours' current estimates), at most `rounds`. A step that
    returns None is counted in `trace` and skipped.

    Parameters
    ----------
    true_positions : (N, 2) or None: only for the per-round RMS error in `trace`.
    beliefs : (N, 2) initial estimates (the hop-by-hop self-localization).
    covariances : (N, 2, 2) their covariances; the anchors' rows (with `beliefs`) are their priors.
    anchors : (N,) bool mask.
    bearings : (i, j) -> bearing (rad, world frame) beacon i measured to beacon j; i and j are
        neighbours when either measured the other.
    order : (N,) deployment rank (smaller = earlier); default the index (beacons are appended in
        the order they were deployed).
    trace : if a list, gets one dict per round: round, broadcasts, steps, skipped, rms_m.

    Returns `Refinement(beliefs (N, 2), covariances (N, 2, 2), rounds)`; the covariances are
    relative to the anchors' frame (add `frame_covariance` for the world frame).
    """
    est = np.array(beliefs, dtype=float, copy=True)
    cov = np.array(covariances, dtype=float, copy=True)
    anchors = np.asarray(anchors, dtype=bool)
    n = len(est)
    rank = np.arange(n) if order is None else np.asarray(order)
    truth = None if true_positions is None else np.asarray(true_positions, dtype=float)
    rng = np.random.default_rng(0) if rng is None else rng
    measured: list[dict] = [dict() for _ in range(n)]  # i -> {j: a_ij}
    downstream: list[set] = [set() for _ in range(n)]  # who listens to i's broadcasts
    ids = np.flatnonzero(anchors)
    local = {int(a): k for k, a in enumerate(ids)}
    among = {}
    for (i, j), angle in bearings.items():
        measured[i][j] = float(angle)
        if anchors[i] and anchors[j]:
            among[(local[i], local[j])] = float(angle)
            continue
        later, earlier = (i, j) if rank[i] > rank[j] else (j, i)
        if not anchors[later]:  # an anchor's own position comes from the anchors' joint solve
            downstream[earlier].add(later)
    if len(ids):
        est[ids], cov[ids] = refine_anchors(est[ids], cov[ids], among, bearing_var)
    heard: list[dict] = [dict() for _ in range(n)]  # i -> {j: (estimate, covariance, a_ji)}
    sending, used = set(range(n)), 0
    for rnd in range(1, rounds + 1):
        if heartbeat and rnd % heartbeat == 0:
            sending = set(range(n))
        fresh = set()
        for j in sending:
            for i in downstream[j]:
                if loss > 0 and rng.random() < loss:
                    continue
                heard[i][j] = (est[j].copy(), cov[j].copy(), measured[j].get(i))
                fresh.add(i)
        if not fresh and not heartbeat:
            break
        sending, skipped = set(), 0
        for i in sorted(fresh):
            neighbours = {j: (p[0], p[1]) for j, p in heard[i].items()}
            bearings_in = {j: p[2] for j, p in heard[i].items() if p[2] is not None}
            res = refine_step(est[i], None, neighbours, measured[i], bearings_in, bearing_var, iterations)
            if res is None:
                skipped += 1
                continue
            moved = float(np.linalg.norm(res.position - est[i]))
            spread = abs(math.sqrt(np.trace(res.covariance)) - math.sqrt(max(np.trace(cov[i]), 0.0)))
            est[i], cov[i] = res.position, res.covariance
            if max(moved, spread) > tol:
                sending.add(i)
        if sending:
            used = rnd
        if trace is not None:
            row = {"round": rnd, "broadcasts": len(sending), "steps": len(fresh), "skipped": skipped}
            if truth is not None:
                row["rms_m"] = float(np.sqrt(np.mean(np.sum((est - truth) ** 2, axis=1))))
            trace.append(row)
        if heartbeat and not sending and _settled(heard, est, downstream, tol):
            break  # the emulator's stop (a beacon cannot know it): everyone holds current data
    return Refinement(est, cov, used)


def _settled(heard, est, downstream, tol) -> bool:
    """Every beacon has heard each upstream neighbour's current estimate (to `tol`)."""
    for j, listeners in enumerate(downstream):
        for i in listeners:
            p = heard[i].get(j)
            if p is None or np.linalg.norm(p[0] - est[j]) > tol:
                return False
    return True


def _frame_modes(x: np.ndarray) -> np.ndarray:
    """Columns (2A, 3): how `x (A, 2)` moves under translation in x, in y, and scaling about its centroid."""
    m = np.zeros((x.size, 3))
    m[0::2, 0] = 1.0
    m[1::2, 1] = 1.0
    m[:, 2] = (x - x.mean(axis=0)).ravel()
    return m


def refine_anchors(means, covariances, bearings: Mapping, bearing_var: float, iterations: int = 20):
    """Joint refinement of the anchors from their priors and the bearings among them.

    The anchors are within range of one another, so they solve their small problem together
    (each can, from the same broadcasts): Gauss-Newton over all 2A coordinates on

        J(X) = sum_(i,j) wrap(a_ij - atan2(x_j - x_i))^2 / sigma_A^2 + sum_a |x_a - mu_a|^2_(P_a^-1)

    The bearings fix the triangle's shape and orientation far better than sigma_B; its translation
    and scale stay with the priors (`frame_covariance`). Returns (positions (A, 2), relative
    covariances (A, 2, 2)): each anchor's covariance with the frame held fixed,
    Q (Q^T H Q)^-1 Q^T for H the information and Q spanning the complement of the frame modes,
    which is what a neighbour's bearing to it is sensitive to. `means (A, 2)`, `covariances
    (A, 2, 2)`, `bearings` (i, j) -> a_ij with i, j indices into the anchors.
    """
    mu = np.asarray(means, dtype=float).reshape(-1, 2)
    k = len(mu)
    p_inv = np.linalg.inv(np.asarray(covariances, dtype=float).reshape(k, 2, 2))
    pairs = [(i, j, float(a)) for (i, j), a in bearings.items() if i != j]
    ii = np.array([p[0] for p in pairs], dtype=int)
    jj = np.array([p[1] for p in pairs], dtype=int)
    aa = np.array([p[2] for p in pairs])

    def linearize(x):
        h = np.zeros((2 * k, 2 * k))
        grad = np.zeros(2 * k)
        cost = 0.0
        for a in range(k):
            e = mu[a] - x[a]
            h[2 * a:2 * a + 2, 2 * a:2 * a + 2] += p_inv[a]
            grad[2 * a:2 * a + 2] += p_inv[a] @ e
            cost += e @ p_inv[a] @ e
        if len(pairs):
            d = x[jj] - x[ii]
            q = np.einsum("ki,ki->k", d, d)
            g = np.stack([-d[:, 1], d[:, 0]], axis=1) / q[:, None]
            r = _wrap(aa - np.arctan2(d[:, 1], d[:, 0]))
            jac = np.zeros((len(pairs), 2 * k))
            rows = np.arange(len(pairs))
            for c in range(2):
                jac[rows, 2 * jj + c] += g[:, c]
                jac[rows, 2 * ii + c] -= g[:, c]
            h += jac.T @ jac / bearing_var
            grad += jac.T @ r / bearing_var
            cost += float(r @ r) / bearing_var
        return h, grad, cost

    x = mu.copy()
    h, grad, cost = linearize(x)
    for _ in range(iterations):
        dx = np.linalg.solve(h, grad).reshape(k, 2)
        step = 1.0
        while step > 1.0 / 64:
            trial = linearize(x + step * dx)
            if trial[2] <= cost * (1 + 1e-12):
                x = x + step * dx
                h, grad, cost = trial
                break
            step /= 2
        else:
            break
        if np.abs(step * dx).max() < 1e-12:
            break
    if k < 3:  # no shape left to separate from the frame: the plain marginals
        full = np.linalg.inv(h)
        return x, np.stack([full[2 * a:2 * a + 2, 2 * a:2 * a + 2] for a in range(k)])
    f, _ = np.linalg.qr(_frame_modes(x))
    u, _, _ = np.linalg.svd(np.eye(2 * k) - f @ f.T)
    q = u[:, : 2 * k - 3]  # orthonormal complement of the frame modes
    rel = q @ np.linalg.inv(q.T @ h @ q) @ q.T
    return x, np.stack([rel[2 * a:2 * a + 2, 2 * a:2 * a + 2] for a in range(k)])


def frame_covariance(positions, anchor_means, anchor_covariances) -> np.ndarray:
    """World-frame covariance `(N, 2, 2)` that bearings cannot remove: the anchors' translation and scale.

    Bearings fix a network up to x -> x + t + s (x - c), c the centroid of the anchors
    `anchor_means (A, 2)`. Their priors N(mu_a, P_a) (`anchor_covariances`: a scalar variance,
    (A,) or (A, 2, 2)) observe theta = (t, s) through T_a = [I_2, a - c], so at `positions (N, 2)`

        Sigma_frame(x) = T(x) Phi^-1 T(x)^T,   Phi = sum_a T_a^T P_a^-1 T_a,   T(x) = [I_2, x - c]

    For isotropic P_a = sigma_B^2 I this is sigma_B^2 / A I + sigma_B^2 / sum_a |a - c|^2 (x - c)(x - c)^T.
    Pass the anchors' REFINED positions and the same network's `positions`: (x - c) and the
    spread then scale together, so the ratio is right whatever the network's scale error. (The raw
    prior means would overstate the spread by (A - 1) 2 sigma_B^2 on average: 60% here.)
    """
    am = np.asarray(anchor_means, dtype=float).reshape(-1, 2)
    pc = np.asarray(anchor_covariances, dtype=float)
    if pc.ndim < 3:
        pc = np.broadcast_to(pc.reshape(-1), (len(am),))[:, None, None] * np.eye(2)
    c = am.mean(axis=0)

    def t(y):
        return np.concatenate([np.broadcast_to(np.eye(2), y.shape[:-1] + (2, 2)), y[..., :, None]], axis=-1)

    ta = t(am - c)
    phi = np.einsum("aki,akl,alj->ij", ta, np.linalg.inv(pc), ta)
    tx = t(np.asarray(positions, dtype=float).reshape(-1, 2) - c)
    return tx @ np.linalg.inv(phi) @ np.swapaxes(tx, -1, -2)


CORRIDOR = ((0.0, 0.0), (2.0, 0.0), (2.0, 0.3), (0.0, 0.3))
"""The corridor experiment's Omega, m."""


def corridor_anchors(d_max: float = P.D_MAX, height: float = 0.3, x0: float = 0.05) -> np.ndarray:
    """Three anchors `(3, 2)`: an equilateral triangle of side d_max from x0, centred in the height."""
    h = d_max * math.sqrt(3.0) / 2.0
    y0 = (height - h) / 2.0
    return np.array([[x0, y0], [x0 + d_max, y0], [x0 + d_max / 2.0, y0 + h]])


def corridor_network(seed: int = 0) -> Network:
    """Algorithm 5's network on `CORRIDOR` from `corridor_anchors()`, loss-free design."""
    cfg = Config(polygon=CORRIDOR, anchors=tuple(map(tuple, corridor_anchors())), loss=0.0)
    return grow("algorithm5", cfg, seed).network


def corridor(
    seed: int,
    *,
    anchor_error: bool = True,
    per_side: int = P.GRID_POINTS,
    rounds: int = 200,
    tol: float = 1e-4,
    loss: float = 0.0,
    heartbeat: int = 0,
    far_hops: int = 3,
    network: Network | None = None,
) -> dict:
    """The corridor experiment: hop-by-hop self-localization, then refinement, on `CORRIDOR`.

    `network` defaults to `corridor_network(seed)`. With `seed`: the anchors' beliefs are drawn
    from their prior N(truth, sigma_B^2 I) when `anchor_error` (else believed at the truth, with
    variance sigma_B^2 all the same); each later beacon, in the order it was added, self-localizes
    from its parents' beliefs (`self_localize`) and carries that covariance; then every beacon
    measures each other beacon within `self_range` once (independent N(0, sigma_A^2) noise) and
    `refine_network` runs (delivery loss `loss`).

    Returns a dict with "unrefined", "refined" (covariances relative to the anchors' frame) and
    "refined_world" (+ `frame_covariance`), each: "rms_m" (believed vs true, all beacons),
    "far_m" (mean error of the beacons in the `far_hops` largest hop counts), "fraction_below"
    (the share of the `per_side` sample points of Omega whose predicted variance, with the TRUE
    positions and these covariances, is below `GOOD_VARIANCE`) and "nees" (the median over the
    beacons of e^T Sigma^-1 e / 2: ln 2 = 0.69 when the covariances are honest, less when
    pessimistic, more when overconfident);
    and "rounds", "beacons", "max_hop", "bearings".
    """
    net = corridor_network(seed) if network is None else network
    bv, sb = P.BEARING_VAR, P.BEACON_VAR
    truth = net.positions
    n = len(truth)
    anchors = net.hops == 0
    rng = np.random.default_rng(seed)
    belief = truth.copy()
    carried = net.covariances.copy()
    carried[anchors] = sb * np.eye(2)
    if anchor_error:
        belief[anchors] += rng.normal(0.0, math.sqrt(sb), (int(anchors.sum()), 2))
    for k in np.flatnonzero(~anchors):  # beacons were appended in the order they were deployed
        par = net.parents[k]
        b, c = self_localize(truth[k], truth[par], belief[par], carried[par], bv, rng)
        belief[k] = b
        if np.isfinite(c).all():
            carried[k] = c
    dist = np.linalg.norm(truth[:, None] - truth[None], axis=-1)
    pairs = np.argwhere((dist <= P.SELF_RANGE) & ~np.eye(n, dtype=bool))
    d = truth[pairs[:, 1]] - truth[pairs[:, 0]]
    angles = np.arctan2(d[:, 1], d[:, 0]) + rng.normal(0.0, math.sqrt(bv), len(pairs))
    bearings = {(int(i), int(j)): float(a) for (i, j), a in zip(pairs, angles)}
    ref = refine_network(
        truth, belief, carried, anchors, bearings, bv, rounds, tol, loss=loss, heartbeat=heartbeat, rng=rng
    )
    points = poly_.sample(poly_.validate_polygon(CORRIDOR), per_side)
    far = np.isin(net.hops, np.unique(net.hops)[-far_hops:])

    def summary(b, c):
        e = b - truth
        err = np.linalg.norm(e, axis=1)
        v = point_variance(points, truth, c, bv, P.D_MAX)
        return {
            "rms_m": float(np.sqrt(np.mean(err**2))),
            "far_m": float(np.mean(err[far])),
            "fraction_below": float(np.mean(v < P.GOOD_VARIANCE)),
            "nees": float(np.median(np.einsum("ki,kij,kj->k", e, np.linalg.inv(c), e) / 2.0)),
        }

    world = ref.covariances + frame_covariance(ref.beliefs, ref.beliefs[anchors], carried[anchors])
    return {
        "unrefined": summary(belief, carried),
        "refined": summary(ref.beliefs, ref.covariances),
        "refined_world": summary(ref.beliefs, world),
        "rounds": ref.rounds,
        "beacons": n,
        "max_hop": int(net.hops.max()),
        "bearings": len(bearings),
    }
