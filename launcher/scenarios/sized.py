"""The bench's swarm, of any size: beacons on a jittered grid, robots on the thesis's trajectory.

What ``swarm bench swarm`` runs, and what ``swarm new`` takes its densities from (``CELL_M``,
``RANGE_M``); tests use it wherever a run of N agents is wanted.
"""

from __future__ import annotations

import math

import numpy as np

from beaconswarm.agents import scenario as scn

#: Beacons per unit area of the bench's mission (one per 0.25 m^2 cell) and the radio/sensor range.
CELL_M = 0.5
RANGE_M = 1.0


def swarm_scenario(agents: int, duration: float, seed: int = 0) -> scn.Scenario:
    """A scenario of ``agents`` agents (>= 4): 2/3 beacons, 1/3 robots (at least 1 and 3 beacons)."""
    robots = max(1, agents // 3)
    beacons = max(3, agents - robots)
    side = math.ceil(math.sqrt(beacons)) * CELL_M
    rng = np.random.default_rng(seed)
    cols = math.ceil(math.sqrt(beacons))
    beacon_list = []
    for i in range(beacons):
        cx, cy = (i % cols + 0.5) * CELL_M, (i // cols + 0.5) * CELL_M
        jx, jy = rng.uniform(-0.3, 0.3, 2) * CELL_M
        beacon_list.append(scn.Beacon(id=f"b{i}", position=(float(cx + jx), float(cy + jy)), variance=1e-4))
    robot_list = []
    rcols = math.ceil(math.sqrt(robots))
    pitch = side / rcols
    for i in range(robots):
        x, y = (i % rcols + 0.5) * pitch, (i // rcols + 0.5) * pitch
        robot_list.append(scn.Robot(id=f"r{i}", pose=(x - 0.2, y - 0.4, 0.0), path=scn.ThesisPath(after="turn")))
    return scn.validate(
        scn.Scenario(
            name=f"bench{agents}",
            seed=seed,
            dt=0.1,
            duration=duration,
            mission=((-1.0, -1.0), (side + 1.0, -1.0), (side + 1.0, side + 1.0), (-1.0, side + 1.0)),
            beacons=tuple(beacon_list),
            robots=tuple(robot_list),
            sensors=scn.Sensors(bearing_var=0.001, range=RANGE_M),
            radio=scn.Radio(range=RANGE_M, loss=scn.Bernoulli(p=0.1)),
        ),
        "bench",
    )
