"""``position_server``: a beacon that answers position requests over the radio (the default beacon).

A beacon's belief of its own position is its true position plus one draw of its isotropic
position noise (variance from the scenario) from its own RNG, so robots triangulate with the
imperfect positions the thesis assumes (sigma_B^2, Sec. 3.4) while the world's bearings use the
true ones. Woken only by the radio: it costs nothing in a tick nobody asks it anything.
"""

from __future__ import annotations

import math

from beaconswarm.agents import behaviours
from beaconswarm.agents import scenario as scn
from beaconswarm.bus import lockstep
from beaconswarm.bus.messages import PositionReply, PositionRequest, Radio, Sense, State


class PositionServer(behaviours.NoParams, tag_field="kind", tag="position_server"):
    """No parameters: the beacon's variance is its scenario ``variance``."""


class BeaconBehaviour:
    """One beacon's per-tick logic: answer each delivered request naming it, publish its belief at tick 0."""

    def __init__(self, beacon: scn.Beacon, run_seed: int) -> None:
        self.beacon = beacon
        noise = lockstep.rng(run_seed, beacon.id).standard_normal(2) * math.sqrt(beacon.variance)
        self.belief = (float(beacon.position[0] + noise[0]), float(beacon.position[1] + noise[1]))

    def step(self, tick: int, sim_ns: int, sense: Sense | None, received: list[Radio]) -> lockstep.StepResult:
        askers: list[str] = []
        for message in received:
            body = message.body
            if isinstance(body, PositionRequest) and self.beacon.id in body.wanted and message.src not in askers:
                askers.append(message.src)
        reply = PositionReply(position=self.belief, variance=self.beacon.variance)
        state = None
        if tick == 0:
            var = self.beacon.variance
            state = State(
                sim_ns=sim_ns,
                tick=tick,
                id=self.beacon.id,
                kind="beacon",
                pose=list(self.belief),
                covariance=[[var, 0.0], [0.0, var]],
            )
        return lockstep.StepResult(transmit=[(src, reply) for src in askers], state=state)


behaviours.register(behaviours.BehaviourSpec(
    name="position_server",
    params=PositionServer,
    factory=lambda agent, s: BeaconBehaviour(agent, s.seed),
    kinds=("beacon",),
    bodies=(PositionRequest, PositionReply),
    body="static",
))
