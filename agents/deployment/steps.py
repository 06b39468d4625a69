"""What a growth run is given (:class:`Config`) and what it adds at each step (:class:`Step`):
shared by every strategy, the ones of :mod:`agents.deployment.growth` and the pair-designed
equilateral growth (:mod:`agents.deployment.equilateral`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beaconswarm.agents import polygon as poly_
from beaconswarm.agents.deployment import params as P


@dataclass
class Config:
    """Parameters of one growth run (defaults from `params`)."""

    polygon: tuple = poly_.UNIT_SQUARE
    anchors: tuple = P.ANCHORS
    d_max: float = P.D_MAX
    beacon_var: float = P.BEACON_VAR
    bearing_var: float = P.BEARING_VAR
    self_range: float = P.SELF_RANGE
    separation: float = P.SEPARATION
    per_side: int = P.GRID_POINTS
    budget: int = P.BUDGET
    threshold: float = P.GOOD_VARIANCE
    cap: float = P.VARIANCE_CAP
    loss: float = P.GROWTH_LOSS

    def validated(self):
        if self.d_max <= 0:
            raise ValueError(f"d_max: must be > 0, got {self.d_max}")
        if self.budget < 3:
            raise ValueError(f"budget: must be >= 3, got {self.budget}")
        return poly_.validate_polygon(self.polygon)


@dataclass
class Step:
    """One added beacon: where, the candidates behind it, and the map after it."""

    position: np.ndarray
    candidates: np.ndarray  # (k, 2): the designers' own candidates (algorithms 4/5) or the point
    designers: tuple = ()
    triplet: tuple = ()  # designing triplet (algorithms 4/5)
    consensus_ticks: int = 0
