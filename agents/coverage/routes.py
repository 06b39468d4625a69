"""Geodesic routes on the grid for non-convex mission spaces (Durham et al., thesis §5.3.4).

In a convex Omega a robot heads straight for a centroid and F3 divides by the straight-line
distance. Behind a wall neither works: a straight move is blocked and the straight distance
lies. ``route_fields`` computes, once per run, the shortest 8-connected path length over free
cells from every cell to every Voronoi centroid; robots then descend the field of their target.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from beaconswarm.agents.coverage.space import Grid, MissionSpace


class Routes(NamedTuple):
    """``distance`` (V, ny * nx): path length from each grid cell to centroid j (inf if cut off)."""

    distance: np.ndarray


def grid_graph(grid: Grid):
    """Sparse 8-connected graph over the free cells, edge weight = centre distance."""
    ny, nx = grid.shape
    free = grid.free.reshape(ny, nx)
    iy0, ix0 = np.nonzero(free)
    rows, cols, weights = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        jy, jx = iy0 + dy, ix0 + dx
        inside = (jy >= 0) & (jy < ny) & (jx >= 0) & (jx < nx)
        iy, ix, jy, jx = iy0[inside], ix0[inside], jy[inside], jx[inside]
        ok = free[jy, jx]
        if dy and dx:  # no corner cutting past a blocked cell
            ok &= free[iy, jx] & free[jy, ix]
        src, dst = (iy * nx + ix)[ok], (jy * nx + jx)[ok]
        rows.append(src)
        cols.append(dst)
        weights.append(np.full(len(src), np.hypot(dx, dy) * grid.spacing))
    m = ny * nx
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(m, m))
    return graph.tocsr()


def route_fields(grid: Grid, centroids: np.ndarray) -> Routes:
    """Shortest free-cell path length from every cell to each centroid (Dijkstra). -> Routes."""
    sources = grid.cell_of(np.asarray(centroids, dtype=float).reshape(-1, 2))
    if not np.all(grid.free[sources]):
        raise ValueError("every centroid must lie on a free grid cell")
    return Routes(dijkstra(grid_graph(grid), directed=False, indices=sources))


def route_distances(routes: Routes, grid: Grid, position: np.ndarray) -> np.ndarray:
    """Geodesic distance from ``position`` to every centroid. (2,) -> (V,)."""
    return routes.distance[:, grid.cell_of(np.asarray(position, dtype=float)[None, :])[0]]


def _clear(space: MissionSpace, a: np.ndarray, b: np.ndarray, spacing: float) -> bool:
    """Whether the world would carry a straight move a -> b to its end (the world's own test)."""
    return bool(np.array_equal(space.travel(a, b), b))


def clear_step(space: MissionSpace, grid: Grid, position: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """``displacement`` if the world lets it through; else the clear move of the same length on
    the step circle closest in direction to it (sliding along a wall), zero if none points forward."""
    position, displacement = np.asarray(position, dtype=float), np.asarray(displacement, dtype=float)
    length = float(np.linalg.norm(displacement))
    if length == 0.0 or _clear(space, position, position + displacement, grid.spacing):
        return displacement
    angles = np.arange(32) * (2.0 * np.pi / 32)
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    order = np.argsort(-(directions @ (displacement / length)), kind="stable")
    for k in order:
        if directions[k] @ displacement <= 0.0:
            break
        candidate = position + length * directions[k]
        if _clear(space, position, candidate, grid.spacing):
            return candidate - position
    return np.zeros(2)


def route_step(
    routes: Routes, grid: Grid, space: MissionSpace, position: np.ndarray, target: int, goal: np.ndarray, max_step: float
) -> np.ndarray:
    """Displacement of at most ``max_step`` towards centroid ``target``: straight if the way is
    clear, otherwise to the reachable point on the step circle lowest on the target's field."""
    position, goal = np.asarray(position, dtype=float), np.asarray(goal, dtype=float)
    delta = goal - position
    distance = float(np.linalg.norm(delta))
    if _clear(space, position, goal, grid.spacing):
        return delta if distance <= max_step else delta * (max_step / distance)
    angles = np.arange(32) * (2.0 * np.pi / 32)
    candidates = position + max_step * np.column_stack([np.cos(angles), np.sin(angles)])
    ok = np.array([_clear(space, position, c, grid.spacing) for c in candidates])
    if not ok.any():
        return np.zeros(2)
    field = routes.distance[target][grid.cell_of(candidates)]
    field = np.where(ok, field, np.inf)
    return candidates[int(np.argmin(field))] - position
