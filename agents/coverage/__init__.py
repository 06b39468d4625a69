"""Coverage control and exploration (thesis chapter 5, §6.3, Appendix A) as pure functions.

Sensing (Eqs. 32, 36, 50, 52), the objective F and its distributed gradient (Eqs. 33, 37),
Voronoi / CVT (Eqs. 38-40), exploration with F2 / F3 (Eqs. 58-59, Prop. 5.4.1), the robot's
model R-hat and map merging, mixed coverage (§5.5), the iterative update (Fig. 37) and the
communication cost (Appendix A). ``robot.step`` is the per-robot entry point for the radio wiring.
"""

from beaconswarm.agents.coverage.communication import (
    combined_gradient,
    combined_objective,
    communication_cost,
    data_rates,
    delivery_costs,
    direct_cost_gradient,
    receive_energy,
    relay_energy,
    transmit_energy,
)
from beaconswarm.agents.coverage.density import drifting_density, gaussian_mixture, peak_value, thesis_density
from beaconswarm.agents.coverage.exploration import (
    centroid_distances,
    choose_target,
    interest,
    visit_bound,
    visit_bound_with_travel,
    visit_radii,
)
from beaconswarm.agents.coverage.iterative import greedy_placement, iterative_update
from beaconswarm.agents.coverage.maps import CoverageMap, empty_map, merge, record_samples, record_visit, visited_mask
from beaconswarm.agents.coverage.mixed import informative_region, peak_sites, place_static_sensors, region_coverage, residual_density
from beaconswarm.agents.coverage.objective import (
    coverage_objective,
    dense_gradient,
    gradient_step,
    joint_detection_map,
    local_coverage,
    local_gradient,
    neighbour_lists,
)
from beaconswarm.agents.coverage.params import DEFAULT, CoverageParams, RangeSensorParams, SensingParams
from beaconswarm.agents.coverage.robot import (
    Command,
    CoverageContext,
    CoverageState,
    MapMessage,
    PositionMessage,
    Reading,
    Received,
    initial_state,
    sense,
    step,
)
from beaconswarm.agents.coverage.routes import Routes, route_distances, route_fields, route_step
from beaconswarm.agents.coverage.sensing import detection_probability, joint_detection, joint_range_coverage, range_coverage, sensor_mass
from beaconswarm.agents.coverage.simulate import simulate
from beaconswarm.agents.coverage.space import Grid, MissionSpace, grid
from beaconswarm.agents.coverage.voronoi import Tessellation, hexagonal_bound, lloyd, lloyd_step, quantization_cost, tessellate

__all__ = [
    "combined_gradient", "direct_cost_gradient", "Routes", "route_distances", "route_fields", "route_step", "centroid_distances", "visit_bound_with_travel", "visit_radii",
    "Command", "CoverageContext", "CoverageMap", "CoverageParams", "CoverageState", "DEFAULT", "Grid",
    "MapMessage", "MissionSpace", "PositionMessage", "RangeSensorParams", "Reading", "Received",
    "SensingParams", "Tessellation", "choose_target", "combined_objective", "communication_cost",
    "coverage_objective", "data_rates", "delivery_costs", "dense_gradient", "detection_probability",
    "drifting_density", "empty_map", "gaussian_mixture", "gradient_step", "greedy_placement", "grid",
    "hexagonal_bound", "informative_region", "initial_state", "interest", "iterative_update",
    "joint_detection", "joint_detection_map", "joint_range_coverage", "lloyd", "lloyd_step",
    "local_coverage", "local_gradient", "merge", "neighbour_lists", "peak_sites", "peak_value",
    "place_static_sensors", "quantization_cost", "range_coverage", "receive_energy", "record_samples",
    "record_visit", "region_coverage", "relay_energy", "residual_density", "sense", "sensor_mass",
    "simulate", "step", "tessellate", "thesis_density", "transmit_energy", "visit_bound", "visited_mask",
]
