"""A test plug-in for the radio models: ``chirp`` robots drive at a constant velocity and send a
message every tick, ``listen`` beacons only hear (they answer nothing).

A chirp carries ``pad`` characters, so its size (8 bits a byte of its JSON) is known to the test;
``to`` is ``"*"`` (broadcast) or an agent id; ``per_tick`` messages a tick; ``until`` the last tick
it sends at (-1: every tick).
"""

from __future__ import annotations

import msgspec

from beaconswarm.agents import behaviours
from beaconswarm.bus import lockstep


class Chirp(msgspec.Struct, frozen=True, tag="test_chirp"):
    n: int
    pad: str = ""


class ChirpParams(behaviours.NoParams, tag_field="kind", tag="chirp"):
    velocity: tuple[float, float] = (0.0, 0.0)
    to: str = "*"
    per_tick: int = 1
    pad: int = 0
    until: int = -1


class Listen(behaviours.NoParams, tag_field="kind", tag="listen"):
    pass


class ChirpRobot:
    def __init__(self, agent, scenario) -> None:
        self.p: ChirpParams = agent.behaviour
        self.n = 0

    def step(self, tick, sim_ns, sense, received):
        p = self.p
        transmit = []
        if p.until < 0 or tick <= p.until:
            for _ in range(p.per_tick):
                transmit.append((p.to, Chirp(self.n, "x" * p.pad)))
                self.n += 1
        return lockstep.StepResult(actuation=p.velocity, transmit=transmit)


class Listener:
    def __init__(self, agent, scenario) -> None:
        pass

    def step(self, tick, sim_ns, sense, received):
        return lockstep.StepResult()


behaviours.register(behaviours.BehaviourSpec(
    name="chirp", params=ChirpParams, factory=ChirpRobot, kinds=("robot",), bodies=(Chirp,), body="holonomic",
    every_tick=True,
))
behaviours.register(behaviours.BehaviourSpec(
    name="listen", params=Listen, factory=Listener, kinds=("beacon",), body="static",
))
