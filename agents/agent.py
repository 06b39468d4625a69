"""The one entry point of every agent, whatever its behaviour: build its protocol core.

:func:`core` turns an agent's scenario Struct into a :class:`bus.lockstep.AgentCore` over any
transport (used by the in-process runtime too); :func:`main` is the body of an agent's OS process.
"""

from __future__ import annotations

from typing import Any

from beaconswarm.agents import behaviours
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario.stored import Stored, resolve
from beaconswarm.bus import channel, lockstep
from beaconswarm.bus.messages import Join


def find(s: scn.Scenario, agent_id: str) -> tuple[Any, str]:
    """The scenario Struct and kind (``"beacon"`` / ``"robot"``) of agent ``agent_id``."""
    for b in s.beacons:
        if b.id == agent_id:
            return b, "beacon"
    for r in s.robots:
        if r.id == agent_id:
            return r, "robot"
    raise KeyError(f"no agent {agent_id!r} in scenario {s.name!r}")


def core(transport: Any, s: scn.Scenario, agent: Any, kind: str, join_ns: int = 0) -> lockstep.AgentCore:
    """The protocol core of ``agent`` (its behaviour built by the registry's factory), with the
    scenario's ``raise`` and ``slow`` faults of this agent from the tick it joins at."""
    from beaconswarm.agents.scenario import faults

    spec = behaviours.get(agent.behaviour.__struct_config__.tag)
    joined = round(join_ns / (s.dt * 1e9))
    return lockstep.AgentCore(
        transport, agent.id, spec.factory(agent, s), s.seed,
        sensed=bool(spec.sensors), kind=kind, behaviour_name=spec.name, join_ns=join_ns,
        raise_at=faults.raised(s, agent.id, joined), slow=faults.slowed(s, agent.id),
        radio_model=channel.ReceiverModel(s.radio),
    )


def from_join(join: Join, s: scn.Scenario | None = None) -> tuple[Any, str]:
    """The scenario Struct and kind of an agent that joined at run time: a scenario agent's own
    entry when it is one (a restarted agent: cold, as the scenario started it), else the spawn's."""
    if s is not None and join.id in scn.agent_ids(s):
        return find(s, join.id)
    return scn.agent(join.kind, join.spec, source=join.id), join.kind


def main(connect: str, run: str, s: scn.Scenario | Stored, agent: str, join: Join | None = None) -> None:
    """Body of one agent process: a scenario agent, or (``join``) one spawned at run time; ``s``
    the scenario or where the launcher stored it (:mod:`agents.scenario.stored`)."""
    s = resolve(s)
    struct, kind = from_join(join, s) if join is not None else find(s, agent)
    join_ns = join.sim_ns if join is not None else 0
    lockstep.serve(connect, run, lambda bus: core(bus, s, struct, kind, join_ns))
