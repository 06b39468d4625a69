"""A minimal in-process world for coverage robots: sense, step, deliver, move.

It stands in for the emulator's world process (a later issue wires ``robot.step`` to the
radio): messages sent at iteration t reach every robot within ``radio_range`` at t + 1, so
a robot's gradient uses its neighbours' positions of one iteration before (as over a radio).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from beaconswarm.agents.coverage.density import Density
from beaconswarm.agents.coverage.robot import (
    CoverageContext,
    CoverageState,
    MapMessage,
    PositionMessage,
    Received,
    initial_state,
    sense,
    step,
)


class Run(NamedTuple):
    """``positions`` (T + 1, N, 2); ``cells`` (T, N) Voronoi cell at each step; ``visits`` (T, N)
    the cell visited at each step (-1 none, see ``exploration``); ``targets`` (T, N);
    ``stopped`` (T, N) bool; ``states`` final states; ``snapshots`` {t: [R-hat per robot]}."""

    positions: np.ndarray
    cells: np.ndarray
    visits: np.ndarray
    targets: np.ndarray
    stopped: np.ndarray
    states: tuple[CoverageState, ...]
    snapshots: dict


def apply_move(position: np.ndarray, displacement: np.ndarray, context: CoverageContext, dt: float | None = None) -> np.ndarray:
    """The world's kinematics: a straight move that stops where it would leave Omega or cross an
    obstacle (``MissionSpace.travel``). With ``dt``, the move is the emulator's holonomic body
    integrating the velocity ``displacement / dt`` for ``dt`` (bit for bit what its world does)."""
    new = position + (displacement / dt) * dt if dt is not None else position + displacement
    return context.space.travel(position, new)


def simulate(
    starts: Sequence[Sequence[float]],
    context: CoverageContext,
    density: Density,
    iterations: int,
    radio_range: float | None = None,
    snapshot_times: Sequence[int] = (),
    stop_when_all_stopped: bool = False,
    states: Sequence[CoverageState] | None = None,
    merge: bool = True,
    dt: float | None = None,
) -> Run:
    """Run len(starts) robots for ``iterations`` steps with the true density ``density``.

    ``states`` continues earlier robots (their maps and clocks) from positions ``starts``.
    A map message reaches the robots it is addressed to (those whose position its sender heard)
    within range; ``merge = False`` drops every map message. ``dt``: see :func:`apply_move`.
    """
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    radio = 2.0 * context.params.sensing.radius if radio_range is None else radio_range
    if states is None:
        states = [initial_state(i, s, context) for i, s in enumerate(starts)]
    else:
        if len(states) != len(starts):
            raise ValueError(f"got {len(states)} states for {len(starts)} starts")
        states = list(states)
    n = len(states)
    positions = [np.array([np.asarray(s, dtype=float) for s in starts]).reshape(n, 2)]
    cells, visits, targets, stopped = [], [], [], []
    inbox: list[list] = [[] for _ in range(n)]
    snapshots: dict = {}
    for t in range(iterations):
        current = positions[-1]
        outgoing_all, moves, row_cells, row_visits, row_targets, row_stopped = [], [], [], [], [], []
        for i, state in enumerate(states):
            received = Received(
                sense(density, context.grid, current[i], context.params),
                tuple(m for m in inbox[i] if isinstance(m, PositionMessage)),
                tuple(m for m in inbox[i] if isinstance(m, MapMessage)),
            )
            states[i], command, outgoing = step(state, received, context)
            outgoing_all.append(outgoing)
            moves.append(apply_move(current[i], command.displacement, context, dt))
            row_cells.append(states[i].cell)
            row_visits.append(states[i].visiting)
            row_targets.append(states[i].target)
            row_stopped.append(command.stopped)
        if t in snapshot_times:
            snapshots[t] = [s.map.value.copy() for s in states]
        inbox = [[] for _ in range(n)]
        for i in range(n):
            for j in range(n):
                if i != j and np.linalg.norm(current[i] - current[j]) <= radio:
                    inbox[j].extend(
                        m for m in outgoing_all[i]
                        if isinstance(m, PositionMessage) or (merge and j in m.to)
                    )
        positions.append(np.array(moves))
        cells.append(row_cells)
        visits.append(row_visits)
        targets.append(row_targets)
        stopped.append(row_stopped)
        if stop_when_all_stopped and all(row_stopped):
            break
    return Run(
        np.array(positions),
        np.array(cells, dtype=np.int64).reshape(-1, n),
        np.array(visits, dtype=np.int64).reshape(-1, n),
        np.array(targets, dtype=np.int64).reshape(-1, n),
        np.array(stopped, dtype=bool).reshape(-1, n),
        tuple(states),
        snapshots,
    )


def first_all_visited(cells: np.ndarray, count: int) -> int | None:
    """First iteration at which every one of ``count`` cells appears in ``cells`` (T, N), -1
    entries ignored (None if never)."""
    seen = np.zeros(count, dtype=bool)
    for t, row in enumerate(np.asarray(cells).reshape(len(cells), -1)):
        seen[row[row >= 0]] = True
        if seen.all():
            return t
    return None


def path_length(positions: np.ndarray, until: int | None = None) -> float:
    """Total path length of all robots in (T + 1, N, 2), up to step ``until``."""
    p = np.asarray(positions)[: None if until is None else until + 1]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=2)))
