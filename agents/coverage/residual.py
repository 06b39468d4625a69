"""Mixed coverage (§5.5.2): the robots climb F on the residual density instead of being placed.

§5.5.2 puts fixed sensors on the peaks of R-hat (``mixed.place_static_sensors``, Eqs. 50-52)
and leaves "the remaining areas" to the robots, without writing the robots' objective. Derived
here. The static sensors' joint coverage C_s(x) (Eq. 52) and the robots' joint detection
P(x, s) (Eq. 32) are independent detectors, as Eqs. 32 and 52 already assume within each kind,
so an event at x is missed by everyone with probability (1 - C_s(x)) (1 - P(x, s)). Eq. 33 over
the whole mixed network is then

    F_mixed(s) = int R-hat [1 - (1 - C_s)(1 - P(x, s))] dx
               = int R-hat C_s dx  +  int R-hat (1 - C_s) P(x, s) dx.

The first term does not depend on the robots (fixed sensors do not move), so maximizing
F_mixed over s is maximizing Eq. 33 with R replaced by the residual density

    R_res(x) = R-hat(x) (1 - C_s(x))        (``mixed.residual_density``),

and its gradient is Eq. 37 with R_res in place of R:

    dF/ds_i = int_{Omega_i} R-hat (1 - C_s) prod_{k in B_i} [1 - p_k] dp_i/ds_i dx  (+ the rim term,
              see ``objective``).

That is why the static sensors' detection *multiplies* R-hat: their miss probability 1 - C_s
enters exactly like a neighbour's 1 - p_k, a neighbour that never moves. A robot therefore needs
(a) R_res on its own disk Omega_i, which it holds as part of its map (the static sites are known
to the robots that deployed them, §5.5.2 assumption 1; ``robot.CoverageContext.static_miss``
is the same product), and (b) the positions of the robots in B_i = {k : |s_i - s_k| < 2D},
because p_k vanishes on Omega_i for every other robot (Eq. 36). A radio range of 2D suffices;
no robot needs the others' positions or R anywhere else. R_res does not integrate to 1 (the
thesis asks that of R); gradient ascent only needs R_res >= 0.

Controller (``residual_controller``): synchronous iterations of Eq. 37 on R_res; every robot
uses its neighbours' positions of the same iteration (``objective.gradient_step``). The step is
the robots' own law (``robot.gradient_move``): min(max_step, gain_i |g_i|) along g_i, clipped at
the boundary of Omega (``MissionSpace.travel``). Step size: gain_i starts at ``motion.gain`` and
halves each time robot i's gradient turns by more than 90 degrees between two iterations (it
stepped over a ridge of F), a rule each robot applies from its own history. It never grows
back, so a robot that oscillates settles. Why it is needed: the rim term is a sum over
``angular_nodes`` rim points, and R_res has steps (Eq. 50 drops from e^{-lambda (2 r_l)^beta} to 0
at r + r_l) sharper than the rim spacing, so the discretized gradient can jump as a node
crosses one and a fixed gain then cycles for ever. Stop rule: robot i holds when its step would
be shorter than ``motion.stop_step``; the run ends when every robot holds in the same iteration
(``converged``) or after ``iterations`` moves.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from beaconswarm.agents.coverage.density import Density
from beaconswarm.agents.coverage.iterative import greedy_placement
from beaconswarm.agents.coverage.objective import coverage_objective, disk_quadrature, gradient_step
from beaconswarm.agents.coverage.params import MotionParams, RangeSensorParams, SensingParams
from beaconswarm.agents.coverage.robot import gradient_move
from beaconswarm.agents.coverage.sensing import joint_range_coverage
from beaconswarm.agents.coverage.space import Grid, MissionSpace

#: Gain factor applied when a robot's gradient reverses (turns by more than 90 degrees).
SHRINK = 0.5
#: Move budget of ``residual_controller`` (the thesis's gradient runs use 400, §6.3).
ITERATIONS = 500


class ResidualRun(NamedTuple):
    """The controller's iterations, T = ``iterations`` moves.

    ``positions`` (T + 1, N, 2), positions[0] the starts; ``F`` (T + 1,) Eq. 33 on R_res on the
    grid (``coverage_objective``, the number greedy placement is scored with); ``gradients``
    (T + 1, N, 2) dF/ds_i at positions[t] (Eq. 37 on R_res); ``gains`` (N,) the final gains;
    ``stopped`` (N,) whether each robot held in the last iteration; ``converged`` every robot held.
    """

    positions: np.ndarray
    F: np.ndarray
    gradients: np.ndarray
    gains: np.ndarray
    stopped: np.ndarray
    iterations: int
    converged: bool


def residual_function(model: Density, sensors: np.ndarray, params: RangeSensorParams) -> Density:
    """R_res(x) = R-hat(x) (1 - C_s(x)) as a density (the pointwise ``mixed.residual_density``).

    ``model`` (M, 2) -> (M,) R-hat; ``sensors`` (K, 2) static sites; Eq. 52 for C_s.
    """
    sites = np.asarray(sensors, dtype=float).reshape(-1, 2)
    if not np.all(np.isfinite(sites)):
        raise ValueError("sensors must be finite (K, 2) positions")

    def residual(points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        return model(points) * (1.0 - joint_range_coverage(points, sites, params))

    return residual


def residual_gradient(positions: np.ndarray, residual: Density, space: MissionSpace, sensing: SensingParams) -> np.ndarray:
    """dF/ds_i on R_res for every robot: Eq. 37 (with the rim term) with R_res as the density,
    each robot from its own disk and B_i (module docstring). (N, 2) -> (N, 2)."""
    return gradient_step(positions, residual, space, sensing)


def ascent_step(
    positions: np.ndarray,
    gradients: np.ndarray,
    previous: np.ndarray,
    gains: np.ndarray,
    space: MissionSpace,
    motion: MotionParams,
    shrink: float = SHRINK,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One move of every robot from its own gradient (the step rule of the module docstring).

    ``positions``, ``gradients``, ``previous`` (the gradients of the iteration before, zeros at
    the first) (N, 2); ``gains`` (N,). -> (new positions (N, 2), new gains (N,), held (N,) bool).
    """
    gains = np.where(np.sum(gradients * previous, axis=1) < 0.0, gains * shrink, gains)
    new, held = positions.copy(), np.zeros(len(positions), dtype=bool)
    for i, (p, g) in enumerate(zip(positions, gradients)):
        # the robots' own law with this robot's gain (gradient_move: capped step, stop_step)
        displacement, held[i] = gradient_move(g, dataclasses.replace(motion, gain=float(gains[i])))
        if not held[i]:
            new[i] = space.travel(p, p + displacement)
    return new, gains, held


def _check_starts(starts: np.ndarray, space: MissionSpace) -> np.ndarray:
    array = np.asarray(starts, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2 or len(array) < 1 or not np.all(np.isfinite(array)):
        raise ValueError(f"starts must be finite (N, 2) positions with N >= 1, got shape {np.shape(starts)}")
    if not np.all(space.contains(array)):
        raise ValueError(f"starts must lie in the mission space, got {array[~space.contains(array)].tolist()}")
    return array.copy()


def _check_residual(residual_values: np.ndarray, grid: Grid) -> np.ndarray:
    values = np.asarray(residual_values, dtype=float).reshape(-1)
    if values.shape != (len(grid.centres),):
        raise ValueError(f"residual_values must have one value per grid cell ({len(grid.centres)}), got {values.shape}")
    if not np.all(np.isfinite(values)) or np.any(values < 0.0):
        raise ValueError("residual_values must be finite and >= 0 (R-hat (1 - C_static))")
    return values


def residual_controller(
    starts: np.ndarray,
    residual_values: np.ndarray,
    grid: Grid,
    space: MissionSpace,
    sensing: SensingParams,
    motion: MotionParams = MotionParams(),
    iterations: int = ITERATIONS,
    density: Density | None = None,
    shrink: float = SHRINK,
) -> ResidualRun:
    """Distributed gradient ascent of Eq. 33 on R_res from ``starts`` (module docstring).

    ``starts`` (N, 2) in Omega; ``residual_values`` (ny * nx,) R_res at the cell centres
    (``mixed.residual_density``), scored with ``coverage_objective``. ``density`` is R_res as the
    robots evaluate it on their disks; by default the bilinear interpolation of
    ``residual_values``, what a robot's map gives (``robot.step``).
    """
    positions = _check_starts(starts, space)
    values = _check_residual(residual_values, grid)
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    if not 0.0 < shrink < 1.0:
        raise ValueError(f"shrink must be in (0, 1), got {shrink}")
    if density is None:
        density = lambda x: grid.interpolate(values, x)  # noqa: E731 - R_res as a density

    n = len(positions)
    gains, held = np.full(n, motion.gain), np.zeros(n, dtype=bool)
    gradient = residual_gradient(positions, density, space, sensing)
    previous = np.zeros_like(gradient)
    trajectory, F, gradients = [positions], [coverage_objective(positions, values, grid, sensing)], [gradient]
    converged = False
    for _ in range(iterations):
        new, gains, held = ascent_step(positions, gradient, previous, gains, space, motion, shrink)
        if held.all():
            converged = True
            break
        previous, positions = gradient, new
        gradient = residual_gradient(positions, density, space, sensing)
        trajectory.append(positions)
        F.append(coverage_objective(positions, values, grid, sensing))
        gradients.append(gradient)
    else:
        # the budget ran out: say whether the last positions would have held
        held = ascent_step(positions, gradient, previous, gains, space, motion, shrink)[2]
        converged = bool(held.all())
    return ResidualRun(np.array(trajectory), np.array(F), np.array(gradients), gains, held, len(trajectory) - 1, converged)


def deployment_starts(sites: np.ndarray, count: int) -> np.ndarray:
    """Where ``count`` robots start after deploying the fixed sensors (§5.5.2 assumption 1: the
    robots carry them): at the first ``count`` sites, the peaks of R-hat (``mixed.peak_sites``
    comes first in ``place_static_sensors``). (K, 2) -> (count, 2)."""
    sites = np.asarray(sites, dtype=float).reshape(-1, 2)
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    if len(sites) < count:
        raise ValueError(f"sites: need at least {count} static sites to start {count} robots on, got {len(sites)}")
    return sites[:count].copy()


def gradient_resolution(residual_values: np.ndarray, sensing: SensingParams) -> float:
    """One rim node's share of the rim term at the residual's maximum: w_rim p0 e^{-lambda D}
    max R_res. The discretized gradient can jump by this when a rim node crosses a step of R_res
    or the boundary of Omega, so it is the smallest |dF/ds_i| the controller can be asked for."""
    q = disk_quadrature(sensing)
    peak = float(np.max(np.nan_to_num(np.asarray(residual_values, dtype=float), nan=0.0), initial=0.0))
    return float(q.rim_weights[0] * sensing.p0 * np.exp(-sensing.lam * sensing.radius) * peak)


def compare_with_greedy(
    run: ResidualRun,
    residual_values: np.ndarray,
    grid: Grid,
    sensing: SensingParams,
    greedy: np.ndarray | None = None,
    stride: int = 4,
) -> dict:
    """The controller's final F on R_res against greedy placement's (``iterative.greedy_placement``
    with as many robots, over every ``stride``-th cell, or the given ``greedy`` (N, 2)).

    -> {"F_greedy", "F_controller", "ratio" (controller / greedy), "greedy_robots" (N, 2) list}.
    """
    values = _check_residual(residual_values, grid)
    final = run.positions[-1]
    if greedy is None:
        greedy = greedy_placement(values, grid, len(final), sensing, stride)
    greedy = np.asarray(greedy, dtype=float).reshape(-1, 2)
    F_greedy = coverage_objective(greedy, values, grid, sensing)
    F_controller = coverage_objective(final, values, grid, sensing)
    return {
        "F_greedy": F_greedy,
        "F_controller": F_controller,
        "ratio": F_controller / F_greedy if F_greedy > 0 else float("inf"),
        "greedy_robots": greedy.tolist(),
    }
