"""Voronoi and centroidal Voronoi tessellations of a gridded mission space (§5.3, Eqs. 38-40).

Assignment of grid cells to generators uses a KD-tree (O(M log N)) and centroids a bincount
(O(M)); a non-convex Omega is handled by the grid (blocked cells carry no mass, §5.3.4).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from beaconswarm.agents.coverage.space import Grid


class Tessellation(NamedTuple):
    """``generators`` (N, 2); ``labels`` (ny * nx,) cell of each grid cell, -1 if blocked;
    ``areas`` (N,) |V_i|; ``centroids`` (N, 2) mass centroids (Eq. 39, uniform density; moved
    onto the cell's nearest free point if they fall on an obstacle);
    ``radii`` (N,) the largest distance from a centroid to a grid cell centre of its cell."""

    generators: np.ndarray
    labels: np.ndarray
    areas: np.ndarray
    centroids: np.ndarray
    radii: np.ndarray

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """(M, 2) -> (M,): the Voronoi cell (Eq. 38, nearest generator) of each point."""
        return cKDTree(self.generators).query(np.asarray(points, dtype=float).reshape(-1, 2))[1]


def _generators(generators: np.ndarray) -> np.ndarray:
    z = np.asarray(generators, dtype=float)
    if z.ndim != 2 or z.shape[1] != 2 or len(z) < 1:
        raise ValueError(f"generators must be (N >= 1, 2), got shape {z.shape}")
    if not np.all(np.isfinite(z)):
        raise ValueError("generators must be finite")
    return z


def _weights(grid: Grid, density_values: np.ndarray | None) -> np.ndarray:
    if density_values is None:
        return grid.free.astype(float)
    w = np.asarray(density_values, dtype=float).reshape(-1)
    if w.shape != (len(grid.centres),):
        raise ValueError(f"density_values must have one value per grid cell ({len(grid.centres)}), got {w.shape}")
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError("density_values must be finite and >= 0")
    return np.where(grid.free, w, 0.0)


def assign(generators: np.ndarray, grid: Grid) -> np.ndarray:
    """Eq. 38 on the grid: index of the nearest generator for every free cell, -1 elsewhere."""
    z = _generators(generators)
    labels = np.full(len(grid.centres), -1, dtype=np.int64)
    labels[grid.free] = cKDTree(z).query(grid.centres[grid.free])[1]
    return labels


def assign_dense(generators: np.ndarray, grid: Grid) -> np.ndarray:
    """The same assignment through an (M, N) distance array: the benchmark's reference."""
    z = _generators(generators)
    labels = np.full(len(grid.centres), -1, dtype=np.int64)
    pts = grid.centres[grid.free]
    d2 = np.sum((pts[:, None, :] - z[None, :, :]) ** 2, axis=2)
    labels[grid.free] = np.argmin(d2, axis=1)
    return labels


def centroids(labels: np.ndarray, grid: Grid, n: int, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 39 per cell: (N, 2) mass centroids and (N,) masses (0 for an empty cell)."""
    ok = labels >= 0
    lab, w, pts = labels[ok], weights[ok], grid.centres[ok]
    mass = np.bincount(lab, weights=w, minlength=n)
    sx = np.bincount(lab, weights=w * pts[:, 0], minlength=n)
    sy = np.bincount(lab, weights=w * pts[:, 1], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.column_stack([sx / mass, sy / mass])
    return c, mass * grid.cell_area


def lloyd_step(
    generators: np.ndarray, grid: Grid, density_values: np.ndarray | None = None, dense: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """One Lloyd iteration: move each generator to its cell's centroid. -> (new (N, 2), labels).

    A cell with no mass keeps its generator; a centroid that falls on a blocked cell (non-convex
    Omega) is replaced by the cell's free point nearest to it.
    """
    z = _generators(generators)
    w = _weights(grid, density_values)
    labels = assign_dense(z, grid) if dense else assign(z, grid)
    c, mass = centroids(labels, grid, len(z), w)
    return _onto_free_cells(np.where(mass[:, None] > 0, c, z), labels, grid, mass), labels


def _onto_free_cells(points: np.ndarray, labels: np.ndarray, grid: Grid, mass: np.ndarray) -> np.ndarray:
    """A centroid on a blocked cell (non-convex Omega) moves to its cell's nearest free point."""
    points = points.copy()
    blocked = ~grid.free[grid.cell_of(points)]
    for i in np.nonzero(blocked & (mass > 0))[0]:
        members = grid.centres[labels == i]
        points[i] = members[np.argmin(np.sum((members - points[i]) ** 2, axis=1))]
    return points


def lloyd(
    generators: np.ndarray,
    grid: Grid,
    density_values: np.ndarray | None = None,
    iterations: int = 200,
    tolerance: float = 1e-7,
) -> Tessellation:
    """Lloyd's algorithm towards a centroidal Voronoi tessellation (§5.3.3).

    Stops after ``iterations`` or when no generator moves more than ``tolerance``.
    """
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    z = _generators(generators).copy()
    for _ in range(iterations):
        new, _ = lloyd_step(z, grid, density_values)
        shift = float(np.max(np.linalg.norm(new - z, axis=1)))
        z = new
        if shift < tolerance:
            break
    labels = assign(z, grid)
    c, areas = centroids(labels, grid, len(z), grid.free.astype(float))
    c = _onto_free_cells(np.where(areas[:, None] > 0, c, z), labels, grid, areas)
    ok = labels >= 0
    radii = np.zeros(len(z))
    np.maximum.at(radii, labels[ok], np.linalg.norm(grid.centres[ok] - c[labels[ok]], axis=1))
    return Tessellation(z, labels, areas, c, radii)


def quantization_cost(generators: np.ndarray, grid: Grid, density_values: np.ndarray | None = None) -> float:
    """Normalized quantization cost N*H (Eq. 40 with f = |.|^2), dimensionless.

    N*H = N / (|Omega| * int phi) * int_Omega min_i |x - z_i|^2 phi(x) dx, with phi = 1 by default.
    Anchors on the unit square: N = 1 at the centre gives 1/6; a k x k square lattice gives 1/6
    for every N = k^2; no configuration goes below the hexagonal bound 5/(18 sqrt 3) ~ 0.1604
    (Fejes Toth). Each grid cell contributes its exact second moment about z,
    h^2 |c - z|^2 + h^4/6, so the grid adds no bias when cells are not split by a Voronoi edge.
    """
    z = _generators(generators)
    w = _weights(grid, density_values)
    ok = w > 0
    d2 = cKDTree(z).query(grid.centres[ok])[0] ** 2
    h2 = grid.cell_area
    mass = float(np.sum(w[ok])) * h2
    if mass <= 0:
        raise ValueError("density_values has no mass on the free cells")
    second = float(np.sum(w[ok] * (d2 + h2 / 6.0))) * h2
    return len(z) * second / (grid.area * mass)


def hexagonal_bound() -> float:
    """5 / (18 sqrt 3): the large-N limit of N*H for the optimal (hexagonal) quantizer in 2-D."""
    return 5.0 / (18.0 * np.sqrt(3.0))


def tessellate(grid: Grid, cells: int, rng: np.random.Generator, iterations: int = 200, density_values: np.ndarray | None = None) -> Tessellation:
    """A CVT of the free cells with ``cells`` generators started at random free grid cells."""
    if cells < 1:
        raise ValueError(f"cells must be >= 1, got {cells}")
    free = np.nonzero(grid.free)[0]
    if len(free) < cells:
        raise ValueError(f"the grid has {len(free)} free cells, fewer than cells={cells}")
    start = grid.centres[rng.choice(free, size=cells, replace=False)]
    return lloyd(start, grid, density_values, iterations)
