"""A growing beacon network: positions, carried covariances, hops from the anchors.

A deployed beacon localizes itself by triangulating from three existing beacons with its own
bearing sensor (range `self_range`) and keeps the resulting first-order covariance; the beacons
that later triangulate from it inherit that uncertainty (errors propagate hop by hop). Anchors
have hop 0 and the anchor variance sigma_B^2; a beacon triangulated from a triplet has hop
1 + the largest hop in that triplet. Correlations between beacons that share ancestors are
ignored (each beacon's covariance is treated as independent).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from beaconswarm.agents.deployment.quality import as_covariances, mean_variance, point_variance, triplet_covariance
from beaconswarm.agents.localization import bearings_to, total, total_covariance


@dataclass
class Network:
    """Beacons `positions (N, 2)`, `covariances (N, 2, 2)`, `hops (N,)`, `parents (N, 3)` (-1 for anchors)."""

    positions: np.ndarray
    covariances: np.ndarray
    hops: np.ndarray
    parents: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=int))

    @classmethod
    def from_anchors(cls, anchors, beacon_var) -> "Network":
        """A network of the anchors alone; raises ValueError for fewer than 3 anchors."""
        a = np.asarray(anchors, dtype=float)
        if a.ndim != 2 or a.shape[1] != 2 or len(a) < 3:
            raise ValueError(f"anchors: need at least 3 anchor positions as an (N, 2) array, got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("anchors: positions must be finite")
        n = len(a)
        return cls(a.copy(), as_covariances(beacon_var, n).copy(), np.zeros(n, dtype=int), np.full((n, 3), -1))

    def __len__(self) -> int:
        return len(self.positions)

    def localize_at(self, point, bearing_var: float, self_range: float):
        """Predicted self-localization of a beacon at `point (2,)`: (covariance (2,2), triplet (3,)).

        The triplet of existing beacons within `self_range` with the smallest predicted variance;
        (None, None) when there is none (fewer than 3 in range, or all singular).
        """
        p = np.asarray(point, dtype=float).reshape(1, 2)
        v, tri = point_variance(p, self.positions, self.covariances, bearing_var, self_range, return_triplet=True)
        if not np.isfinite(v[0]):
            return None, None
        t = tri[0]
        cov = triplet_covariance(p, self.positions[t][None], self.covariances[t][None], bearing_var)[0]
        return cov, t

    def add(self, point, covariance, triplet) -> int:
        """Append a beacon; returns its index."""
        t = np.asarray(triplet, dtype=int)
        self.positions = np.vstack([self.positions, np.asarray(point, dtype=float).reshape(1, 2)])
        self.covariances = np.concatenate([self.covariances, np.asarray(covariance, dtype=float).reshape(1, 2, 2)])
        self.hops = np.append(self.hops, 1 + int(self.hops[t].max()))
        self.parents = np.vstack([self.parents, t.reshape(1, 3)])
        return len(self.positions) - 1

    def variance(self) -> np.ndarray:
        """Each beacon's own (var_x + var_y) / 2, `(N,)`."""
        return mean_variance(self.covariances)


def self_localize(true_position, neighbours_true, neighbours_belief, neighbours_cov, bearing_var: float, rng):
    """A beacon triangulates itself from three neighbours with its own noisy bearing sensor.

    Bearings are measured to the neighbours' true positions (heading 0) with N(0, bearing_var)
    noise and solved with ToTal on the neighbours' believed positions. `true_position (..., 2)`,
    neighbours `(..., 3, 2)`, `neighbours_cov (..., 3, 2, 2)`. Returns (belief (..., 2),
    covariance (..., 2, 2)) — the covariance predicted at the belief with the measured bearings.
    """
    tp = np.asarray(true_position, dtype=float)
    pose = np.concatenate([tp, np.zeros(tp.shape[:-1] + (1,))], axis=-1)
    bearings = bearings_to(pose, np.asarray(neighbours_true, dtype=float))
    bearings = bearings + rng.normal(0.0, np.sqrt(bearing_var), bearings.shape)
    belief = total(neighbours_belief, bearings).position
    cov = total_covariance(neighbours_belief, bearings, neighbours_cov, bearing_var)[..., :2, :2]
    return belief, cov
