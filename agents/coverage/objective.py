"""The coverage objective F(s) (Eq. 33) and its distributed gradient (Eq. 37).

Gradient, derived (the printed Eq. 37 keeps only the first term). With
M_i(x) = prod_{k in B_i} [1 - p_k(x)] and p_i(x) = p0 e^{-lambda r} 1[r <= D], r = |x - s_i|:

    dF/ds_i = int_{Omega_i} R M_i lambda p_i (x - s_i)/r dx            (the interior term, Eq. 37)
            + oint_{|x - s_i| = D, x in Omega} R M_i p0 e^{-lambda D} n dl   (the moving rim)

The rim term comes from the truncation at D (Leibniz's rule for a moving domain; n is the
outward normal). With the thesis's lambda = 1e-4 the interior term is ~1e-4 of the rim term,
so without the rim a robot would barely move. Both integrals use a polar quadrature centred
on the robot, so the cost per robot depends on its disk and neighbours only, not on N.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from beaconswarm.agents.coverage.density import Density
from beaconswarm.agents.coverage.params import SensingParams
from beaconswarm.agents.coverage.sensing import detection_at_distance
from beaconswarm.agents.coverage.space import Grid, MissionSpace


class DiskQuadrature(NamedTuple):
    """Nodes relative to the sensor: disk (Q, 2) with weights (Q,), rim (K, 2) with weights (K,)."""

    offsets: np.ndarray
    weights: np.ndarray
    rim_offsets: np.ndarray
    rim_weights: np.ndarray


@lru_cache(maxsize=16)
def _quadrature(radius: float, radial: int, angular: int) -> DiskQuadrature:
    nodes, weights = np.polynomial.legendre.leggauss(radial)
    r = 0.5 * radius * (nodes + 1.0)
    wr = 0.5 * radius * weights * r  # the Jacobian r dr
    theta = (np.arange(angular) + 0.5) * (2.0 * np.pi / angular)
    unit = np.column_stack([np.cos(theta), np.sin(theta)])
    offsets = (r[:, None, None] * unit[None, :, :]).reshape(-1, 2)
    w = np.repeat(wr, angular) * (2.0 * np.pi / angular)
    rim_theta = np.arange(angular) * (2.0 * np.pi / angular)
    rim_unit = np.column_stack([np.cos(rim_theta), np.sin(rim_theta)])
    rim_w = np.full(angular, radius * 2.0 * np.pi / angular)
    for array in (offsets, w, rim_unit, rim_w):
        array.setflags(write=False)
    return DiskQuadrature(offsets, w, rim_unit * radius, rim_w)


def disk_quadrature(params: SensingParams) -> DiskQuadrature:
    """The polar quadrature of one sensing disk (Gauss-Legendre in r, midpoint in theta)."""
    return _quadrature(float(params.radius), int(params.radial_nodes), int(params.angular_nodes))


def _interior_kernel(offsets: np.ndarray, params: SensingParams) -> np.ndarray:
    """d p_i / d s_i at x = s_i + offset: lambda p0 e^{-lambda r} (x - s_i) / r. (Q, 2) -> (Q, 2)."""
    r = np.linalg.norm(offsets, axis=1)
    return (params.lam * params.p0 * np.exp(-params.lam * r) / r)[:, None] * offsets


def _rim_kernel(rim_offsets: np.ndarray, params: SensingParams) -> np.ndarray:
    """p_i just inside the rim times the outward normal: p0 e^{-lambda D} n. (K, 2) -> (K, 2)."""
    return (params.p0 * np.exp(-params.lam * params.radius) / params.radius) * rim_offsets


def _neighbours(position: np.ndarray, neighbours: np.ndarray, params: SensingParams) -> np.ndarray:
    neighbours = np.asarray(neighbours, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(neighbours)):
        raise ValueError("neighbours must be finite (K, 2) positions")
    # B_i: only sensors whose disks can overlap ours (|s_i - s_k| < 2D) matter.
    close = np.sum((neighbours - position) ** 2, axis=1) < (2.0 * params.radius) ** 2
    return neighbours[close]


def _miss(points: np.ndarray, neighbours: np.ndarray, params: SensingParams) -> np.ndarray:
    """M_i(x) = prod_k [1 - p_k(x)] over the given neighbours. (Q, 2), (K, 2) -> (Q,)."""
    if len(neighbours) == 0:
        return np.ones(len(points))
    d = np.linalg.norm(points[:, None, :] - neighbours[None, :, :], axis=2)
    return np.prod(1.0 - detection_at_distance(d, params), axis=1)


def _check_position(position: np.ndarray) -> np.ndarray:
    position = np.asarray(position, dtype=float).reshape(-1)
    if position.shape != (2,) or not np.all(np.isfinite(position)):
        raise ValueError(f"position must be a finite (2,) point, got {position!r}")
    return position


def local_gradient(
    position: np.ndarray,
    neighbours: np.ndarray,
    density: Density,
    space: MissionSpace,
    params: SensingParams,
) -> np.ndarray:
    """Eq. 37 with the rim term (module docstring): dF/ds_i from robot i's disk only. -> (2,).

    ``density`` is what robot i knows of R on its disk (its sensor or its model R-hat);
    ``neighbours`` (K, 2) are the other robots' positions it heard of (filtered to B_i here).
    """
    position = _check_position(position)
    near = _neighbours(position, neighbours, params)
    q = disk_quadrature(params)
    x = position + q.offsets
    g = q.weights * density(x) * _miss(x, near, params) * space.contains(x)
    y = position + q.rim_offsets
    rim_g = q.rim_weights * density(y) * _miss(y, near, params) * space.contains(y)
    return g @ _interior_kernel(q.offsets, params) + rim_g @ _rim_kernel(q.rim_offsets, params)


def local_terms(
    position: np.ndarray,
    neighbours: np.ndarray,
    density: Density,
    space: MissionSpace,
    params: SensingParams,
) -> tuple[np.ndarray, float]:
    """``(local_gradient(...), local_coverage(...))`` with the disk's density, miss product and
    membership evaluated once for both (bit for bit the two functions' results)."""
    position = _check_position(position)
    near = _neighbours(position, neighbours, params)
    q = disk_quadrature(params)
    x = position + q.offsets
    dx, mx, cx = density(x), _miss(x, near, params), space.contains(x)
    g = q.weights * dx * mx * cx
    y = position + q.rim_offsets
    rim_g = q.rim_weights * density(y) * _miss(y, near, params) * space.contains(y)
    gradient = g @ _interior_kernel(q.offsets, params) + rim_g @ _rim_kernel(q.rim_offsets, params)
    p = detection_at_distance(np.linalg.norm(q.offsets, axis=1), params)
    return gradient, float(np.sum(q.weights * dx * p * mx * cx))


def local_coverage(
    position: np.ndarray,
    neighbours: np.ndarray,
    density: Density,
    space: MissionSpace,
    params: SensingParams,
) -> float:
    """Robot i's own share of F: int_{Omega_i} R p_i prod_{k in B_i}[1 - p_k] dx = F(s) - F(s without i)."""
    position = _check_position(position)
    near = _neighbours(position, neighbours, params)
    q = disk_quadrature(params)
    x = position + q.offsets
    p = detection_at_distance(np.linalg.norm(q.offsets, axis=1), params)
    return float(np.sum(q.weights * density(x) * p * _miss(x, near, params) * space.contains(x)))


def coverage_objective(sensors: np.ndarray, density_values: np.ndarray, grid: Grid, params: SensingParams) -> float:
    """Eq. 33 on the grid: F(s) = sum over free cells of R(x) P(x, s) h^2.

    ``sensors`` (N, 2); ``density_values`` (ny * nx,) R at the cell centres. Each sensor touches
    only the cells of its disk.
    """
    return float(np.sum(density_values * joint_detection_map(sensors, grid, params)) * grid.cell_area)


def joint_detection_map(sensors: np.ndarray, grid: Grid, params: SensingParams) -> np.ndarray:
    """Eq. 32 at every cell centre, 0 on blocked cells. (N, 2) -> (ny * nx,)."""
    sensors = np.asarray(sensors, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(sensors)):
        raise ValueError("sensors must be finite (N, 2) positions")
    miss = np.ones(len(grid.centres))
    for s in sensors:
        idx = grid.cells_within(s, params.radius)
        miss[idx] *= 1.0 - detection_at_distance(np.linalg.norm(grid.centres[idx] - s, axis=1), params)
    return np.where(grid.free, 1.0 - miss, 0.0)


def neighbour_lists(positions: np.ndarray, params: SensingParams) -> list[np.ndarray]:
    """B_i for every robot: indices within 2D, via a KD-tree (never an N x N array)."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    tree = cKDTree(positions)
    lists = tree.query_ball_point(positions, r=2.0 * params.radius * (1 - 1e-12))
    return [np.asarray([j for j in sorted(js) if j != i], dtype=np.int64) for i, js in enumerate(lists)]


def gradient_step(positions: np.ndarray, density: Density, space: MissionSpace, params: SensingParams) -> np.ndarray:
    """dF/ds_i for every robot, each from its own disk and B_i (Eq. 37). (N, 2) -> (N, 2).

    Cost: one KD-tree build plus a fixed amount per robot at fixed density, so linear in N.
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    lists = neighbour_lists(positions, params)
    return np.array([local_gradient(p, positions[b], density, space, params) for p, b in zip(positions, lists)]).reshape(-1, 2)


def dense_gradient(positions: np.ndarray, density: Density, space: MissionSpace, params: SensingParams) -> np.ndarray:
    """Reference for the benchmark: Eq. 35 with every robot against every quadrature node of every other.

    Builds (N*Q, N) arrays: what a centralized controller without the 2D cut-off computes.
    Same quadrature as ``local_gradient``, so the two agree to rounding. (N, 2) -> (N, 2).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = len(positions)
    q = disk_quadrature(params)
    out = np.zeros((n, 2))
    kernels = (_interior_kernel(q.offsets, params), _rim_kernel(q.rim_offsets, params))
    for nodes, weights, kernel in zip((q.offsets, q.rim_offsets), (q.weights, q.rim_weights), kernels):
        x = (positions[:, None, :] + nodes[None, :, :]).reshape(-1, 2)  # (N*Q, 2)
        d = np.linalg.norm(x[:, None, :] - positions[None, :, :], axis=2)  # (N*Q, N)
        p = detection_at_distance(d, params)
        owner = np.repeat(np.arange(n), len(nodes))
        p[np.arange(len(x)), owner] = 0.0  # exclude robot i itself from M_i
        miss = np.prod(1.0 - p, axis=1)
        g = (np.tile(weights, n) * density(x) * miss * space.contains(x)).reshape(n, len(nodes))
        out += g @ kernel
    return out
