"""Beacon deployment for triangulation (thesis ch. 4, Sec. 6.2): pure functions, numpy in/out.

- `quality`: predicted variance of points given beacons, U(S, Omega) of Eq. 30, density rho.
- `grid`: the equilateral-triangle grid with border beacons (Figs. 50-51).
- `design`: a pair of beacons' candidate location, Algorithms 4 and 5 (coarse-to-fine).
- `consensus`: exact two-node agreement over a lossy link, `step(state, inbox) -> (state, outbox)`.
- `messages`, `node`: the designer protocol over the radio (announce, design, agree, claim, place),
  one beacon as a pure state machine `Designer.step(tick, received, bearings) -> Output`.
- `auction`: carried placement, robots bid for jobs (`Auctioneer` / `Bidder` state machines, radio bodies).
- `network`: a growing network whose beacons localize themselves and carry their covariance.
- `growth`: grow a network with each strategy (triangle grid, Random, Max, Grid, Alg. 4, Alg. 5).
- `refine`: distributed refinement of the beacons' positions from all their bearings (forward sweep).
- `experiment`, `bench`: `swarm experiment deployment`, `swarm bench deployment`.

Omega itself (validation, membership, sampling) is `agents.polygon`.
"""

from beaconswarm.agents.deployment.consensus import Agreement, NaiveState, Offer, naive_step, simulate, start, step
from beaconswarm.agents.deployment.design import (
    ALGORITHMS,
    Design,
    acceptable,
    circle_distance,
    design_candidate,
    line_distance,
    objective,
    singular_distance,
)
from beaconswarm.agents.deployment.grid import arrangement_points, lattice, lattice_density, triangle_grid
from beaconswarm.agents.deployment.growth import STRATEGIES, Config, Growth, Step, grow, measure
from beaconswarm.agents.deployment.network import Network, self_localize
from beaconswarm.agents.deployment.node import Designer, Settings, task_key
from beaconswarm.agents.deployment.quality import (
    RULES,
    Quality,
    add_beacon_variance,
    candidate_triplets,
    placement_quality,
    point_variance,
    triplet_covariance,
    visible_counts,
)
from beaconswarm.agents.deployment.refine import (
    Refined,
    Refinement,
    corridor,
    frame_covariance,
    refine_anchors,
    refine_network,
    refine_step,
)

__all__ = [
    "ALGORITHMS",
    "RULES",
    "STRATEGIES",
    "Agreement",
    "Config",
    "Designer",
    "Settings",
    "Design",
    "Growth",
    "NaiveState",
    "Network",
    "Offer",
    "Quality",
    "Refined",
    "Refinement",
    "Step",
    "acceptable",
    "add_beacon_variance",
    "arrangement_points",
    "candidate_triplets",
    "circle_distance",
    "corridor",
    "design_candidate",
    "frame_covariance",
    "grow",
    "lattice",
    "lattice_density",
    "line_distance",
    "measure",
    "naive_step",
    "objective",
    "placement_quality",
    "point_variance",
    "refine_anchors",
    "refine_network",
    "refine_step",
    "self_localize",
    "simulate",
    "singular_distance",
    "start",
    "step",
    "task_key",
    "triangle_grid",
    "triplet_covariance",
    "visible_counts",
]
