"""A robot's model of the mission space and map merging on encounter (§5.4.3, Fig. 38).

The map is a join-semilattice, so merging is commutative, associative and idempotent and a
lost, repeated or reordered merge message cannot corrupt it:

* R-hat samples, one slot per grid cell, last-writer-wins on the key (time, robot, value):
  the lexicographically largest key wins (the value breaks ties that two honest robots never
  produce, which keeps the merge a true join even on adversarial input);
* last-visit time per Voronoi cell: elementwise max (-1 = never).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

NEVER = -1


class CoverageMap(NamedTuple):
    """``value`` (C,) R-hat per grid cell, NaN if unknown; ``stamp`` (C,) time it was sensed (-1
    unknown); ``writer`` (C,) robot that sensed it (-1 unknown); ``visited`` (V,) last time each
    Voronoi cell was visited (-1 never)."""

    value: np.ndarray
    stamp: np.ndarray
    writer: np.ndarray
    visited: np.ndarray

    @property
    def known(self) -> np.ndarray:
        return self.stamp >= 0


def empty_map(grid_cells: int, voronoi_cells: int) -> CoverageMap:
    if grid_cells < 1 or voronoi_cells < 1:
        raise ValueError(f"need grid_cells >= 1 and voronoi_cells >= 1, got {grid_cells}, {voronoi_cells}")
    return CoverageMap(
        np.full(grid_cells, np.nan),
        np.full(grid_cells, NEVER, dtype=np.int64),
        np.full(grid_cells, NEVER, dtype=np.int64),
        np.full(voronoi_cells, NEVER, dtype=np.int64),
    )


def _check_same_shape(a: CoverageMap, b: CoverageMap) -> None:
    if a.value.shape != b.value.shape or a.visited.shape != b.visited.shape:
        raise ValueError(
            f"maps differ in shape: {a.value.shape}/{a.visited.shape} vs {b.value.shape}/{b.visited.shape}"
        )


def record_samples(m: CoverageMap, cells: np.ndarray, values: np.ndarray, t: int, robot: int) -> CoverageMap:
    """Write sensed R at grid ``cells`` (K,) as robot ``robot`` at time ``t`` (a merge with a map
    holding only those samples that are news — unknown cells or changed values — so it obeys the
    same laws)."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1)
    values = np.asarray(values, dtype=float).reshape(-1)
    if cells.shape != values.shape:
        raise ValueError(f"cells and values must have the same length, got {cells.shape} and {values.shape}")
    if t < 0 or robot < 0:
        raise ValueError(f"t and robot must be >= 0, got t={t}, robot={robot}")
    if len(cells) and (cells.min() < 0 or cells.max() >= len(m.value)):
        raise ValueError(f"cells must index the map's {len(m.value)} grid cells")
    # A cell re-sensed with the value the map holds keeps its entry: the map changes only with
    # news, so deltas carry news only and robots that stop learning end with identical maps.
    unique, last = np.unique(cells[::-1], return_index=True)
    if len(unique) != len(cells):  # a cell named twice: its last value counts
        keep = np.sort(len(cells) - 1 - last)
        cells, values = cells[keep], values[keep]
    news = ~(m.known[cells] & (m.value[cells] == values))
    cells, values = cells[news], values[news]
    n = len(cells)
    e = Entries(cells, values, np.full(n, t, dtype=np.int64), np.full(n, robot, dtype=np.int64),
                np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    return merge_entries(m, e)[0]


def record_visit(m: CoverageMap, cell: int, t: int) -> CoverageMap:
    if not 0 <= cell < len(m.visited):
        raise ValueError(f"cell {cell} is not one of the {len(m.visited)} Voronoi cells")
    visited = m.visited.copy()
    visited[cell] = max(visited[cell], t)
    return m._replace(visited=visited)


def merge(a: CoverageMap, b: CoverageMap) -> CoverageMap:
    """The join of two maps (module docstring). Pure: neither input is modified."""
    _check_same_shape(a, b)
    # unknown slots compare lowest: stamp -1 < any real time
    va, vb = np.nan_to_num(a.value, nan=-np.inf), np.nan_to_num(b.value, nan=-np.inf)
    take_b = (b.stamp > a.stamp) | (
        (b.stamp == a.stamp) & ((b.writer > a.writer) | ((b.writer == a.writer) & (vb > va)))
    )
    return CoverageMap(
        np.where(take_b, b.value, a.value),
        np.where(take_b, b.stamp, a.stamp),
        np.where(take_b, b.writer, a.writer),
        np.maximum(a.visited, b.visited),
    )


class Entries(NamedTuple):
    """Some entries of a map: grid ``cells`` (K,) (distinct) with their ``values``, ``stamps``,
    ``writers`` (K,), and Voronoi ``visits`` (L,) (distinct) with their ``visited`` times (L,)."""

    cells: np.ndarray
    values: np.ndarray
    stamps: np.ndarray
    writers: np.ndarray
    visits: np.ndarray
    visited: np.ndarray


def merge_entries(m: CoverageMap, e: Entries, inplace: bool = False) -> tuple[CoverageMap, np.ndarray, np.ndarray]:
    """The join of ``m`` and a map holding only the entries ``e`` (exactly :func:`merge`'s
    result), computed on those entries alone: O(K + L), not O(C). ``inplace`` writes into ``m``'s
    arrays (the caller owns them). -> (map, grid cells taken from ``e``, visits taken)."""
    cells = np.asarray(e.cells, dtype=np.int64)
    va = np.nan_to_num(m.value[cells], nan=-np.inf)
    vb = np.nan_to_num(np.asarray(e.values, dtype=float), nan=-np.inf)
    sa, sb, wa, wb = m.stamp[cells], e.stamps, m.writer[cells], e.writers
    take = (sb > sa) | ((sb == sa) & ((wb > wa) | ((wb == wa) & (vb > va))))
    visits = np.asarray(e.visits, dtype=np.int64)
    later = e.visited > m.visited[visits]
    out = m if inplace else CoverageMap(m.value.copy(), m.stamp.copy(), m.writer.copy(), m.visited.copy())
    taken = cells[take]
    out.value[taken], out.stamp[taken], out.writer[taken] = e.values[take], sb[take], wb[take]
    out.visited[visits[later]] = e.visited[later]
    return out, taken, visits[later]


def maps_equal(a: CoverageMap, b: CoverageMap) -> bool:
    return (
        np.array_equal(a.value, b.value, equal_nan=True)
        and np.array_equal(a.stamp, b.stamp)
        and np.array_equal(a.writer, b.writer)
        and np.array_equal(a.visited, b.visited)
    )


def visited_mask(m: CoverageMap, t: int, memory: int | None) -> np.ndarray:
    """P_v per Voronoi cell at time t: visited within the last ``memory`` iterations (ever if None)."""
    seen = m.visited >= 0
    return seen if memory is None else seen & (t - m.visited < memory)
