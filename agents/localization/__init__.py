"""Localization: ToTal triangulation, its covariance, odometry and the intermittent EKF (thesis ch. 3).

Pure numpy; no I/O. Every function is vectorized over leading shapes where it makes sense.
"""

from beaconswarm.agents.localization.covariance import (
    VarianceMap,
    predicted_bearings,
    total_covariance,
    total_covariance_unscented,
    total_jacobian,
    variance_map,
)
from beaconswarm.agents.localization.ekf import GATE_99, IntermittentEKF, covariance_trigger, error_trigger
from beaconswarm.agents.localization.fusion import METHODS, Estimate, localize, triplets
from beaconswarm.agents.localization.geometry import bearings_to, wrap_angle
from beaconswarm.agents.localization.motion import (
    dead_reckoning,
    unicycle,
    unicycle_jacobian,
    unicycle_to_wheel_speeds,
    wheel_speeds_to_unicycle,
)
from beaconswarm.agents.localization.total import Triangulation, total

__all__ = [
    "GATE_99",
    "METHODS",
    "Estimate",
    "IntermittentEKF",
    "Triangulation",
    "VarianceMap",
    "bearings_to",
    "covariance_trigger",
    "dead_reckoning",
    "error_trigger",
    "localize",
    "predicted_bearings",
    "total",
    "total_covariance",
    "total_covariance_unscented",
    "total_jacobian",
    "triplets",
    "unicycle",
    "unicycle_jacobian",
    "unicycle_to_wheel_speeds",
    "variance_map",
    "wheel_speeds_to_unicycle",
    "wrap_angle",
]
