"""The one place for coverage defaults: the thesis's values (design.md, "Parameters").

Distances are metres, the mission space is the unit square (thesis §6.3), time is iterations.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Eqs. 55-56: R(x) is the mean of three isotropic Gaussians (centre, variance per axis).
THESIS_PEAKS: tuple[tuple[tuple[float, float], float], ...] = (
    ((0.8, 0.8), 0.02),
    ((0.4, 0.5), 0.025),
    ((0.8, 0.2), 0.03),
)
GLOBAL_MAXIMUM = (0.8, 0.8)
#: Seconds of one thesis iteration on the runtime: one tick of the default dt (0.1 s), so the
#: thesis's 0.02 m per iteration is 0.2 m/s and its 600-iteration visit memory is 60 s.
ITERATION_S = 0.1


@dataclass(frozen=True)
class SensingParams:
    """Eqs. 36/57: p_i(x) = p0 exp(-lambda |x - s_i|) for |x - s_i| <= D, else 0."""

    p0: float = 1.0
    lam: float = 1e-4
    radius: float = 0.2  # D
    # polar quadrature of the sensing disk (Gauss-Legendre radii x uniform angles) and of its rim
    radial_nodes: int = 12
    angular_nodes: int = 48

    def __post_init__(self) -> None:
        if not 0.0 < self.p0 <= 1.0:
            raise ValueError(f"p0 must be in (0, 1], got {self.p0}")
        if not self.lam >= 0.0 or not np.isfinite(self.lam):
            raise ValueError(f"lam must be finite and >= 0, got {self.lam}")
        if not self.radius > 0.0 or not np.isfinite(self.radius):
            raise ValueError(f"radius (D) must be finite and > 0, got {self.radius}")
        if self.radial_nodes < 1 or self.angular_nodes < 3:
            raise ValueError(
                f"quadrature needs radial_nodes >= 1 and angular_nodes >= 3, got "
                f"{self.radial_nodes}, {self.angular_nodes}"
            )


@dataclass(frozen=True)
class RangeSensorParams:
    """Eq. 50, the probabilistic range model of a static sensor.

    The thesis quotes r = 10, r_l = 5, beta = 0.5, lambda = 0.5 for a field tens of metres wide;
    on the unit square we keep beta and lambda and scale the ranges by 1/100.
    """

    r: float = 0.10
    r_l: float = 0.05
    lam: float = 0.5
    beta: float = 0.5

    def __post_init__(self) -> None:
        if not (0.0 <= self.r_l < self.r):
            raise ValueError(f"need 0 <= r_l < r, got r={self.r}, r_l={self.r_l}")
        if self.lam < 0.0 or self.beta <= 0.0:
            raise ValueError(f"need lam >= 0 and beta > 0, got lam={self.lam}, beta={self.beta}")


@dataclass(frozen=True)
class MotionParams:
    """How a robot turns a gradient or a target into a displacement per iteration."""

    max_step: float = 0.02  # m per iteration
    gain: float = 0.05  # m per iteration per unit of |dF/ds|
    stop_step: float = 1e-4  # a gradient step shorter than this counts as converged

    def __post_init__(self) -> None:
        if not (self.max_step > 0 and self.gain > 0 and self.stop_step >= 0):
            raise ValueError(f"motion parameters must be positive, got {self}")


@dataclass(frozen=True)
class ExplorationParams:
    """Eqs. 58-59: rho(t) = t - k, k reset when the robot enters a cell it has not visited.

    ``memory`` is how many iterations a visit counts (P_v = 1 inside that window); ``None``
    remembers for ever.
    """

    cells: int = 25
    iterations: int = 1000
    memory: int | None = 600  # longer than a first sweep (F2 ~550): shorter starves small cells under F2
    lloyd_iterations: int = 200

    def __post_init__(self) -> None:
        if self.cells < 1 or self.iterations < 0 or self.lloyd_iterations < 0:
            raise ValueError(f"cells >= 1 and iterations >= 0 required, got {self}")
        if self.memory is not None and self.memory < 1:
            raise ValueError(f"memory must be >= 1 or None, got {self.memory}")


@dataclass(frozen=True)
class RadioEnergyParams:
    """Appendix A: E_tx = gamma + beta d^n per bit, E_rx = eta per bit (joules)."""

    gamma: float = 180e-9
    beta: float = 10e-12
    n: float = 2.0
    eta: float = 180e-9  # the thesis gives no value; we take the transmitter electronics' cost

    def __post_init__(self) -> None:
        if min(self.gamma, self.beta, self.eta) < 0 or self.n <= 0:
            raise ValueError(f"energy parameters must be >= 0 (n > 0), got {self}")


@dataclass(frozen=True)
class CoverageParams:
    """Everything a coverage robot and the §6.3 experiment need."""

    sensing: SensingParams = field(default_factory=SensingParams)
    motion: MotionParams = field(default_factory=MotionParams)
    exploration: ExplorationParams = field(default_factory=ExplorationParams)
    range_sensor: RangeSensorParams = field(default_factory=RangeSensorParams)
    energy: RadioEnergyParams = field(default_factory=RadioEnergyParams)
    grid_spacing: float = 0.01  # the map and the objective's quadrature grid
    r_min: float = 1.5  # §5.5: R above R_MIN is "highly informative" (no value in the thesis; ~0.56 R-bar)
    coverage_threshold: float = 0.9  # C_th, Eq. 51 (no value in the thesis)

    def __post_init__(self) -> None:
        if not self.grid_spacing > 0:
            raise ValueError(f"grid_spacing must be > 0, got {self.grid_spacing}")
        if not 0.0 <= self.coverage_threshold <= 1.0:
            raise ValueError(f"coverage_threshold must be in [0, 1], got {self.coverage_threshold}")


DEFAULT = CoverageParams()

# §6.3 experiment: two starts per configuration for the local-gradient runs (Fig. 57a, 57b).
GRADIENT_STARTS = (
    ((0.15, 0.35), (0.35, 0.10)),
    ((0.55, 0.95), (0.95, 0.45)),
)
GRADIENT_ITERATIONS = 400
EXPLORATION_START = (0.1, 0.1)
TEAM_STARTS = ((0.1, 0.1), (0.9, 0.9))
MIXED_ROBOTS = 3
LLOYD_SIZES = (4, 16, 64)
LLOYD_GRID = 200  # points per side of the unit square for the N*H anchors
