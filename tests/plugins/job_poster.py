"""A test-only beacon plug-in: ``job_poster`` auctions ONE fixed placement job.

It stands in for the designer beacon (which finds the job's position itself): from tick
``start`` it runs one :class:`agents.deployment.auction.Auctioneer` for a beacon at
``position`` (the new beacon's scenario table is ``spec``), and records the auction's events on
``event/<me>``. It also answers position requests like a ``position_server`` (its belief is its
true position plus its seeded noise), so it counts as one of the robots' landmarks.
"""

from __future__ import annotations

from typing import Any

import msgspec

from beaconswarm.agents import behaviours
from beaconswarm.agents.behaviours.position_server import BeaconBehaviour
from beaconswarm.agents.deployment import auction
from beaconswarm.bus import lockstep
from beaconswarm.bus.messages import PositionReply, PositionRequest


def _default_spec() -> dict[str, Any]:
    return {"behaviour": {"kind": "position_server"}, "variance": 1e-4}


class JobPoster(behaviours.NoParams, tag_field="kind", tag="job_poster"):
    """``position`` (m): where the beacon is wanted; ``key``: the job's name; ``start``: the
    tick the auction opens; ``give_up`` (ticks): a round with no bid fails after it."""

    position: tuple[float, float]
    key: str = "job"
    start: int = 0
    give_up: int = auction.GIVE_UP
    spec: dict[str, Any] = msgspec.field(default_factory=_default_spec)


class JobPosterBeacon:
    """A ``position_server`` that also runs one auction."""

    def __init__(self, agent: Any, s: Any) -> None:
        self.params: JobPoster = agent.behaviour
        self.server = BeaconBehaviour(agent, s.seed)
        self.auction: auction.Auctioneer | None = None

    def step(self, tick, sim_ns, sense, received):
        answers = self.server.step(tick, sim_ns, sense, received)
        p = self.params
        if tick < p.start:
            return lockstep.StepResult(transmit=answers.transmit, state=answers.state, wake=p.start)
        if self.auction is None:
            self.auction = auction.Auctioneer(p.key, p.position, p.spec, tick, give_up=p.give_up)
        transmit, wake = self.auction.step(tick, [(m.src, m.body) for m in received])
        return lockstep.StepResult(transmit=answers.transmit + transmit, state=answers.state, wake=wake,
                                   events=list(self.auction.events))


behaviours.register(behaviours.BehaviourSpec(
    name="job_poster", params=JobPoster, factory=JobPosterBeacon, kinds=("beacon",),
    bodies=(PositionRequest, PositionReply, *auction.BODIES), body="static",
))
