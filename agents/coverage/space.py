"""The mission space Omega (a polygon, optionally with polygonal obstacles) and its grid.

Non-convex spaces are discretized as in Durham et al. (thesis §5.3.4): a uniform grid whose
cells are free or blocked; integrals over Omega become sums over free cells.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from beaconswarm.agents import polygon as poly_


@dataclass(frozen=True)
class MissionSpace:
    """Omega: an outer polygon minus obstacle polygons."""

    boundary: np.ndarray  # (K, 2)
    obstacles: tuple[np.ndarray, ...] = ()

    @classmethod
    def polygon(cls, boundary: Sequence[Sequence[float]], obstacles: Sequence[Sequence[Sequence[float]]] = ()) -> "MissionSpace":
        return cls(
            poly_.as_vertices(boundary, "boundary"),
            tuple(poly_.as_vertices(o, f"obstacles[{i}]") for i, o in enumerate(obstacles)),
        )

    @classmethod
    def unit_square(cls) -> "MissionSpace":
        return cls.polygon(poly_.UNIT_SQUARE)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        (x0, y0), (x1, y1) = self.boundary.min(axis=0), self.boundary.max(axis=0)
        return float(x0), float(y0), float(x1), float(y1)

    @property
    def diameter(self) -> float:
        x0, y0, x1, y1 = self.bounds
        return float(np.hypot(x1 - x0, y1 - y0))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(M, 2) -> (M,) bool: inside the boundary and outside every obstacle."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        inside = poly_.inside(self.boundary, points)
        for obstacle in self.obstacles:
            inside &= ~poly_.inside(obstacle, points)
        return inside

    def travel(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Where a straight move from ``start`` (2,) toward ``end`` (2,) stops, (2,).

        The move stops where it would first cross the outer boundary or an obstacle edge: the
        whole path is checked, so a thin obstacle between two free points stops it too. Returns
        ``end`` itself (same values) when the segment never leaves Omega; otherwise the point of
        the segment 1e-9 m before the first crossing (never behind ``start``), a point of Omega
        (:meth:`contains`). A ``start`` outside Omega is returned unchanged; one on an edge (where
        ray casting may say outside, e.g. the top and right sides) moves if the move goes inward.

        The segment is cut at every point where it meets an edge (boundary and obstacles
        together, one vectorized (E,) intersection test; collinear overlaps included); between
        two cuts membership of Omega cannot change, so the move stops at the start of the first
        piece whose midpoint is not in Omega (or at ``end`` if only ``end`` is out, e.g. on an
        edge). Touching a vertex or an edge without entering the far side does not stop it.
        """
        start = np.asarray(start, dtype=float).reshape(2)
        end = np.asarray(end, dtype=float).reshape(2)
        if not self.contains(start[None, :])[0] and not self._on_edge(start):
            return start.copy()
        d = end - start
        length = float(np.hypot(d[0], d[1]))
        if length == 0.0:
            return end.copy()
        a, b = self._edges
        e = b - a  # (E, 2)
        w = a - start  # (E, 2)
        denom = d[0] * e[:, 1] - d[1] * e[:, 0]  # cross(d, e), (E,)
        cross_we = w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]
        cross_wd = w[:, 0] * d[1] - w[:, 1] * d[0]
        scale = length * np.hypot(e[:, 0], e[:, 1])
        tol = 1e-12
        parallel = np.abs(denom) <= tol * scale
        with np.errstate(divide="ignore", invalid="ignore"):
            t = cross_we / denom  # along the move, (E,)
            u = cross_wd / denom  # along the edge, (E,)
        hit = ~parallel & (t >= -tol) & (t <= 1.0 + tol) & (u >= -tol) & (u <= 1.0 + tol)
        # Edges on the move's line: the move meets them where its parameter covers their ends.
        dd = length * length
        collinear = parallel & (np.abs(cross_wd) <= tol * scale)
        ta = (w[:, 0] * d[0] + w[:, 1] * d[1]) / dd
        tb = ((b[:, 0] - start[0]) * d[0] + (b[:, 1] - start[1]) * d[1]) / dd
        lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
        overlap = collinear & (hi >= -tol) & (lo <= 1.0 + tol)
        if not hit.any() and not overlap.any():
            return end.copy()  # meets no edge: all of it is on the side of start, in Omega
        cuts = np.concatenate([[0.0, 1.0], t[hit], lo[overlap], hi[overlap]])
        cuts = np.unique(np.clip(cuts, 0.0, 1.0))
        mids = 0.5 * (cuts[:-1] + cuts[1:])
        probes = np.concatenate([start + mids[:, None] * d, end[None, :]])
        inside = self.contains(probes)
        if inside.all():
            return end.copy()
        first = int(np.argmin(inside))
        stop = cuts[first] if first < len(mids) else 1.0
        before = max(stop - 1e-9 / length, 0.0)
        # The backed-off point lies on a piece whose midpoint is in Omega, or at start; check it
        # anyway (ray casting near an edge) and fall back to the last free midpoint, then start.
        candidates = [before] + ([float(mids[first - 1])] if first > 0 else [])
        for c in candidates:
            point = start + c * d
            if self.contains(point[None, :])[0]:
                return point
        return start.copy()

    def _on_edge(self, point: np.ndarray, tolerance: float = 1e-9) -> bool:
        """Whether ``point`` (2,) lies within ``tolerance`` (m) of an edge of the boundary or an obstacle."""
        a, b = self._edges
        e = b - a
        t = np.clip(np.einsum("ij,ij->i", point - a, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-300), 0.0, 1.0)
        nearest = a + t[:, None] * e
        return bool(np.min(np.hypot(*(nearest - point).T)) <= tolerance)

    @functools.cached_property
    def _edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Every edge of the boundary and the obstacles: start points (E, 2), end points (E, 2)."""
        polygons = (self.boundary, *self.obstacles)
        a = np.concatenate(polygons)
        b = np.concatenate([np.roll(p, -1, axis=0) for p in polygons])
        return a, b


class Grid(NamedTuple):
    """A uniform grid of square cells over the bounding box of Omega.

    ``centres`` is (ny * nx, 2) in row-major order (row = y index); ``free`` (ny * nx,) marks the
    cells of Omega. Flat index = iy * nx + ix.
    """

    origin: tuple[float, float]
    spacing: float
    shape: tuple[int, int]  # (ny, nx)
    centres: np.ndarray
    free: np.ndarray

    @property
    def cell_area(self) -> float:
        return self.spacing**2

    @property
    def area(self) -> float:
        """|Omega| as the grid sees it."""
        return float(np.count_nonzero(self.free)) * self.cell_area

    def cells_within(self, position: np.ndarray, radius: float) -> np.ndarray:
        """Flat indices of the free cells whose centre is within ``radius`` of ``position``.

        Works on an index window, so the cost is that of the disk, not of the grid.
        """
        (x0, y0), h, (ny, nx) = self.origin, self.spacing, self.shape
        px, py = float(position[0]), float(position[1])
        ix0 = max(int(np.floor((px - radius - x0) / h)), 0)
        ix1 = min(int(np.ceil((px + radius - x0) / h)), nx - 1)
        iy0 = max(int(np.floor((py - radius - y0) / h)), 0)
        iy1 = min(int(np.ceil((py + radius - y0) / h)), ny - 1)
        if ix1 < ix0 or iy1 < iy0:
            return np.zeros(0, dtype=np.int64)
        iy, ix = np.mgrid[iy0 : iy1 + 1, ix0 : ix1 + 1]
        flat = (iy * nx + ix).ravel()
        d2 = ((x0 + (ix.ravel() + 0.5) * h - px) ** 2) + ((y0 + (iy.ravel() + 0.5) * h - py) ** 2)
        keep = (d2 <= radius * radius) & self.free[flat]
        return flat[keep]

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """(M, 2) -> (M,) flat index of the cell holding each point (clamped to the grid)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        (x0, y0), h, (ny, nx) = self.origin, self.spacing, self.shape
        ix = np.clip(np.floor((points[:, 0] - x0) / h).astype(np.int64), 0, nx - 1)
        iy = np.clip(np.floor((points[:, 1] - y0) / h).astype(np.int64), 0, ny - 1)
        return iy * nx + ix

    def interpolate(self, values: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Bilinear interpolation of per-cell ``values`` (ny * nx,) at (M, 2) points.

        Unknown cells (NaN) count as 0, so a map only ever under-estimates where it is blind.
        """
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        (x0, y0), h, (ny, nx) = self.origin, self.spacing, self.shape
        field = np.asarray(values, dtype=float)
        u = np.clip((points[:, 0] - x0) / h - 0.5, 0.0, nx - 1.0)
        v = np.clip((points[:, 1] - y0) / h - 0.5, 0.0, ny - 1.0)
        i0 = np.minimum(np.floor(u).astype(np.int64), max(nx - 2, 0))
        j0 = np.minimum(np.floor(v).astype(np.int64), max(ny - 2, 0))
        i1, j1 = np.minimum(i0 + 1, nx - 1), np.minimum(j0 + 1, ny - 1)
        fu, fv = u - i0, v - j0
        # NaN -> 0 on the gathered corners only (the same numbers as cleaning the whole field)
        c00, c01, c10, c11 = np.nan_to_num(
            field.ravel()[np.stack([j0 * nx + i0, j0 * nx + i1, j1 * nx + i0, j1 * nx + i1])], nan=0.0)
        return c00 * (1 - fu) * (1 - fv) + c01 * fu * (1 - fv) + c10 * (1 - fu) * fv + c11 * fu * fv


def grid(space: MissionSpace, spacing: float) -> Grid:
    """Discretize ``space`` into square cells of side ``spacing``; a cell is free if its centre is in Omega."""
    if not spacing > 0 or not np.isfinite(spacing):
        raise ValueError(f"spacing must be finite and > 0, got {spacing}")
    x0, y0, x1, y1 = space.bounds
    nx, ny = max(int(round((x1 - x0) / spacing)), 1), max(int(round((y1 - y0) / spacing)), 1)
    if nx * ny > 50_000_000:
        raise ValueError(f"spacing {spacing} gives {nx * ny} cells; use a coarser grid")
    xs = x0 + (np.arange(nx) + 0.5) * spacing
    ys = y0 + (np.arange(ny) + 0.5) * spacing
    gx, gy = np.meshgrid(xs, ys)
    centres = np.column_stack([gx.ravel(), gy.ravel()])
    return Grid((x0, y0), float(spacing), (ny, nx), centres, space.contains(centres))
