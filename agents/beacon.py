"""The beacon process: answers position requests over the radio with its belief and variance.

A beacon's belief of its own position is its true position plus one draw of its isotropic
position noise (variance from the scenario) from its own RNG, so robots triangulate with the
imperfect positions the thesis assumes (sigma_B^2, Sec. 3.4) while the world's bearings use the
true ones. :class:`BeaconBehaviour` is the per-tick logic; :func:`main` the process.
"""

from __future__ import annotations

import math

from bus import lockstep
from bus.messages import PositionReply, PositionRequest, Radio, Sense, State
from agents import scenario as scn


class BeaconBehaviour:
    """One beacon's per-tick logic: answer each delivered request naming it, publish its belief at tick 0."""

    kind = "beacon"
    needs_sense = False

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


def main(connect: str, run: str, s: scn.Scenario, beacon_id: str) -> None:
    """Body of one beacon process."""
    beacon = next(b for b in s.beacons if b.id == beacon_id)
    lockstep.serve(connect, run, beacon_id, BeaconBehaviour(beacon, s.seed), s.seed)
