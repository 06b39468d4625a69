"""One coverage robot's step, shaped for the radio wiring of a later issue.

``step(state, received, context) -> (state, command, outgoing)``: the robot sees only its own
state, its sensor reading and the messages it received (neighbours' positions for Eq. 37, their
maps for merging on encounter); it returns a displacement and the messages to broadcast. Every
input is plain numpy in NamedTuples, so the shell can serialize it any way it likes, and
because maps merge as a semilattice (``maps.merge``) lost or repeated map messages are harmless.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from beaconswarm.agents.coverage.density import Density
from beaconswarm.agents.coverage.exploration import STRATEGIES, centroid_distances, choose_target, interest, visit_radii
from beaconswarm.agents.coverage.maps import CoverageMap, empty_map, merge, record_samples, record_visit, visited_mask
from beaconswarm.agents.coverage.objective import local_gradient, local_terms
from beaconswarm.agents.coverage.params import CoverageParams, MotionParams
from beaconswarm.agents.coverage.routes import Routes, clear_step, route_distances, route_step
from beaconswarm.agents.coverage.space import Grid, MissionSpace
from beaconswarm.agents.coverage.voronoi import Tessellation


class Reading(NamedTuple):
    """What the robot senses this iteration: its position (from localization) and R at the grid
    ``cells`` (K,) around it, ``values`` (K,)."""

    position: np.ndarray
    cells: np.ndarray
    values: np.ndarray


class PositionMessage(NamedTuple):
    robot: int
    t: int
    position: np.ndarray


class MapMessage(NamedTuple):
    """Robot ``robot``'s map at ``t``, for the robots ``to`` whose positions it heard (an encounter)."""

    robot: int
    t: int
    map: CoverageMap
    to: tuple[int, ...] = ()


class Received(NamedTuple):
    reading: Reading
    positions: tuple[PositionMessage, ...] = ()
    maps: tuple[MapMessage, ...] = ()


class Command(NamedTuple):
    """Displacement (2,) for this iteration, and whether the robot considers itself converged."""

    displacement: np.ndarray
    stopped: bool


class CoverageState(NamedTuple):
    robot: int
    t: int
    position: np.ndarray  # (2,) where the robot was at its last step
    map: CoverageMap
    k: int  # rho(t) = t - k; k = time the robot last visited a cell it had not visited
    cell: int  # Voronoi cell at the last step (-1 before the first)
    visiting: int  # cell whose centroid the robot was visiting at the last step, -1 if none
    target: int  # cell the robot heads for, -1 while it climbs the gradient
    travel: float  # path length so far (m)


class CoverageContext(NamedTuple):
    """What every robot shares and never changes during a run."""

    space: MissionSpace
    grid: Grid
    tessellation: Tessellation
    params: CoverageParams
    strategy: str = "F3"
    routes: Routes | None = None  # geodesic fields for a non-convex Omega (``routes.route_fields``)
    static_miss: np.ndarray | None = None  # (C,) 1 - C_static per grid cell (§5.5): cover the residual


def sensing_margin(grid: Grid) -> float:
    """Sense a little beyond D so that bilinear interpolation on the rim uses sensed cells only."""
    return float(np.sqrt(2.0) * grid.spacing)


def sense(density: Density, grid: Grid, position: np.ndarray, params: CoverageParams) -> Reading:
    """The world side: R at the free grid cells within D (+ margin) of ``position``."""
    cells = grid.cells_within(position, params.sensing.radius + sensing_margin(grid))
    return Reading(np.asarray(position, dtype=float).copy(), cells, density(grid.centres[cells]))


def initial_state(robot: int, position: np.ndarray, context: CoverageContext) -> CoverageState:
    if robot < 0:
        raise ValueError(f"robot id must be >= 0, got {robot}")
    position = np.asarray(position, dtype=float).reshape(-1)
    if position.shape != (2,) or not context.space.contains(position[None, :])[0]:
        raise ValueError(f"start position {position.tolist()} is not a point of the mission space")
    cells = len(context.tessellation.generators)
    return CoverageState(robot, 0, position, empty_map(len(context.grid.centres), cells), 0, -1, -1, -1, 0.0)


def gradient_move(gradient: np.ndarray, motion: MotionParams) -> tuple[np.ndarray, bool]:
    """Gradient ascent with a capped step: min(max_step, gain |g|) along g."""
    norm = float(np.linalg.norm(gradient))
    length = min(motion.max_step, motion.gain * norm)
    if length < motion.stop_step or norm == 0.0:
        return np.zeros(2), True
    return gradient * (length / norm), False


def move_towards(position: np.ndarray, goal: np.ndarray, motion: MotionParams) -> np.ndarray:
    delta = np.asarray(goal, dtype=float) - position
    distance = float(np.linalg.norm(delta))
    return delta if distance <= motion.max_step else delta * (motion.max_step / distance)


def step(state: CoverageState, received: Received, context: CoverageContext) -> tuple[CoverageState, Command, list]:
    """One iteration of robot ``state.robot`` (module docstring)."""
    if context.strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {context.strategy!r}")
    params, tess = context.params, context.tessellation
    t = state.t
    position = np.asarray(received.reading.position, dtype=float)

    m = state.map
    for message in sorted(received.maps, key=lambda msg: (msg.t, msg.robot)):
        if message.robot != state.robot:
            m = merge(m, message.map)
    m = record_samples(m, received.reading.cells, received.reading.values, t, state.robot)

    memory = params.exploration.memory
    cell = int(tess.cell_of(position[None, :])[0])
    k, visiting = state.k, -1
    reach = visit_radii(tess.radii[cell : cell + 1], params.sensing.radius, params.motion.max_step)[0]
    if np.linalg.norm(position - tess.centroids[cell]) <= reach:
        visiting = cell
        if not visited_mask(m, t, memory)[cell]:
            k = t  # a cell it had not visited: interest starts growing again
        m = record_visit(m, cell, t)

    heard = sorted((msg for msg in received.positions if msg.robot != state.robot), key=lambda msg: msg.robot)
    neighbours = np.array([msg.position for msg in heard], dtype=float).reshape(-1, 2)
    values = m.value if context.static_miss is None else m.value * context.static_miss
    model = lambda x: context.grid.interpolate(values, x)  # noqa: E731 - R-hat as a density
    target = -1
    if context.strategy == "gradient":
        gradient = local_gradient(position, neighbours, model, context.space, params.sensing)
    else:
        gradient, stay = local_terms(position, neighbours, model, context.space, params.sensing)
        unvisited = ~visited_mask(m, t, memory)
        if context.routes is None:
            distances = centroid_distances(position, tess.centroids, params.motion.max_step)
        else:
            distances = np.maximum(route_distances(context.routes, context.grid, position), params.motion.max_step)
            unvisited &= np.isfinite(distances)  # a cell no route reaches is never a target
        scores = interest(t, k, tess.areas, unvisited, context.strategy, distances)
        target = choose_target(stay, scores)
    if target >= 0 and context.routes is not None:
        goal = tess.centroids[target]
        displacement = route_step(context.routes, context.grid, context.space, position, target, goal, params.motion.max_step)
        stopped = False
    elif target >= 0:
        displacement, stopped = move_towards(position, tess.centroids[target], params.motion), False
    else:
        displacement, stopped = gradient_move(gradient, params.motion)
        if context.routes is not None and not stopped:
            displacement = clear_step(context.space, context.grid, position, displacement)  # slide along walls

    travel = state.travel + (float(np.linalg.norm(position - state.position)) if state.cell >= 0 else 0.0)
    new_state = CoverageState(state.robot, t + 1, position, m, k, cell, visiting, target, travel)
    outgoing: list = [PositionMessage(state.robot, t, position.copy())]
    if len(neighbours):
        outgoing.append(MapMessage(state.robot, t, m, tuple(msg.robot for msg in heard)))  # an encounter: share the map
    return new_state, Command(displacement, stopped), outgoing
