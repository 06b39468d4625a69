"""A toy behaviour plug-in, complete in this one module (the open runtime's must-show).

``ping_pong`` beacons: one with ``every > 0`` pings ``peer`` every ``every`` ticks on a timer
(it is woken for nothing else but the pongs); every beacon answers a delivered ping with a pong.
A ``leaver`` leaves after tick ``leave_at``; a ``spawner`` asks for a beacon outside the
mission at tick ``bad_spawn_at`` (the world refuses it, the run goes on).
"""

from __future__ import annotations

import msgspec

from beaconswarm.agents import behaviours
from beaconswarm.bus import lockstep


class Ping(msgspec.Struct, frozen=True, tag="toy_ping"):
    n: int


class Pong(msgspec.Struct, frozen=True, tag="toy_pong"):
    n: int


class PingPong(behaviours.NoParams, tag_field="kind", tag="ping_pong"):
    peer: str = ""
    every: int = 0
    leave_at: int = -1
    bad_spawn_at: int = -1


class PingPongBeacon:
    def __init__(self, agent, scenario) -> None:
        self.params: PingPong = agent.behaviour
        self.sent = 0

    def step(self, tick, sim_ns, sense, received):
        p = self.params
        transmit = [(m.src, Pong(m.body.n)) for m in received if isinstance(m.body, Ping)]
        wake = None
        if p.every > 0 and tick % p.every == 0:
            transmit.append((p.peer, Ping(self.sent)))
            self.sent += 1
        if p.every > 0:
            wake = (tick // p.every + 1) * p.every
        spawn = []
        if tick == p.bad_spawn_at:
            spawn.append(lockstep.SpawnRequest(kind="beacon", spec={"position": [5.0, 5.0]}))
        return lockstep.StepResult(transmit=transmit, wake=wake, spawn=spawn, leave=tick == p.leave_at)


behaviours.register(behaviours.BehaviourSpec(
    name="ping_pong", params=PingPong, factory=PingPongBeacon, kinds=("beacon",), bodies=(Ping, Pong), body="static",
))
