"""Default parameters of the deployment experiments (design.md, "Parameters"): the ONE place.

Units: metres, m^2, rad^2.
"""

from __future__ import annotations

import math

D_MAX = 0.25
"""Maximum beacon-to-robot sensing distance d_MAX (Sec. 4.3.2); triangle-grid side (Fig. 50)."""

BEACON_VAR = 0.01
"""sigma_B^2 of the anchor beacons' positions, m^2 (isotropic)."""

BEARING_VAR = 0.001
"""sigma_A^2 of every bearing measurement, rad^2 (Fig. 45)."""

GOOD_VARIANCE = 0.1
"""A point is well localized when its predicted variance is below this, m^2 (Sec. 6.2.1)."""

VARIANCE_CAP = 1.0
"""Variances are saturated here for metrics and display (uncovered points count as the cap)."""

SELF_RANGE = 2.0 * D_MAX
"""How far a static beacon's bearing sensor sees other beacons when it localizes itself.

A new vertex of the triangle grid is sqrt(3) d_MAX from the third beacon of its designing
triplet (Fig. 29): with d_MAX alone no new beacon could triangulate, so beacons (static, free to
integrate) get a longer range; robots keep d_MAX.
"""

SEPARATION = 0.5 * D_MAX
"""Omega-bar excludes points closer than this to an existing beacon ("taken locations")."""

GRID_POINTS = 100
"""Sample points per side of the unit square for maps and metrics (cell centres)."""

BUDGET = 60
"""Beacon budget of one growth run (anchors included)."""

UNIT_SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))

ANCHORS = (
    (0.5 - D_MAX / 2, 0.5 - D_MAX * math.sqrt(3) / 6),
    (0.5 + D_MAX / 2, 0.5 - D_MAX * math.sqrt(3) / 6),
    (0.5, 0.5 + D_MAX * math.sqrt(3) / 3),
)
"""Three anchors: an equilateral triangle of side d_MAX with its centroid at the square's centre."""

CONSENSUS_LOSS = (0.0, 0.2, 0.5)
"""Message-loss probabilities of the consensus demonstration."""

CONSENSUS_TICKS = 200
"""Tick limit of one consensus run (the acknowledged exchange needs a handful)."""

SEARCH_COARSE = 17
"""Coarse-to-fine candidate search: points per side of each level's lattice."""

SEARCH_LEVELS = 4
"""Coarse-to-fine candidate search: refinement levels after the coarse one."""

SEARCH_KEEP = 4
"""Coarse-to-fine candidate search: best points refined at each level."""
