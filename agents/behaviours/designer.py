"""``designer``: a beacon that designs, agrees on and places new beacons over the radio (thesis ch. 4).

The protocol is :class:`agents.deployment.node.Designer` (pure); this module wires it to the
runtime: radio bodies in and out, the beacon's bearing readings (world frame: a beacon stands
at heading 0), its timers, the beacons it places (``direct``: spawned at the agreed point) and
its events (``event/<beacon>``). It also answers position requests like ``position_server``,
so robots localize on a growing network. The default beacon behaviour of a scenario with a
``[deployment]`` table; a placed beacon runs it too, with ``origin``/``claim``/``designed`` set.
"""

from __future__ import annotations

import numpy as np

from beaconswarm.agents import behaviours
from beaconswarm.agents import polygon as poly_
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.deployment import auction
from beaconswarm.agents.deployment import messages as dm
from beaconswarm.agents.deployment.node import Designer, Settings
from beaconswarm.bus import lockstep
from beaconswarm.bus.messages import PositionReply, PositionRequest, Radio, Sense, State


class DesignerParams(behaviours.NoParams, tag_field="kind", tag="designer"):
    """Set by the runtime for a placed beacon: the task ``origin`` (A, B, C) and ``claim`` it was
    placed for, and the point it was ``designed`` at (m). Anchors leave them empty."""

    origin: tuple[str, ...] = ()
    claim: str = ""
    designed: tuple[float, float] | None = None


def settings(s: scn.Scenario) -> Settings:
    """The designers' shared settings from the scenario's ``[deployment]`` table (defaults without one)."""
    d = s.deployment or scn.Deployment()
    return Settings(
        polygon=poly_.validate_polygon(np.asarray(s.mission, dtype=float)),
        d_max=d.d_max, bearing_var=s.sensors.bearing_var, separation=scn.deployment_separation(d),
        self_range=scn.deployment_self_range(d), algorithm=d.algorithm, repair_shrink=d.repair_shrink,
        repair_floor=d.repair_floor, per_side=d.per_side, placement=d.placement, refine=d.refine, localize=d.localize,
    )


class DesignerBehaviour:
    """One designer beacon on the runtime (module doc)."""

    def __init__(self, beacon: scn.Beacon, s: scn.Scenario) -> None:
        params: DesignerParams = beacon.behaviour if isinstance(beacon.behaviour, DesignerParams) else DesignerParams()
        self.id = beacon.id
        anchor = not params.origin
        anchors = {b.id: b.position for b in s.beacons}
        var = beacon.variance
        self.node = Designer(
            beacon.id, settings(s), anchor=anchor,
            position=beacon.position if anchor else None,
            covariance=np.eye(2) * var if anchor else None,
            designed=params.designed if params.designed is not None else beacon.position,
            origin=params.origin, claim=params.claim, anchors=anchors,
        )

    def step(self, tick: int, sim_ns: int, sense: Sense | None, received: list[Radio]) -> lockstep.StepResult:
        inbox, placement, askers = [], {}, []
        for message in received:
            body = message.body
            if isinstance(body, dm.BODIES):
                inbox.append((message.src, body))
            elif isinstance(body, auction.BODIES):
                placement.setdefault(body.key, []).append((message.src, body))
            elif isinstance(body, PositionRequest) and self.id in body.wanted and message.src not in askers:
                askers.append(message.src)
        bearings = {b.beacon: b.angle for b in sense.bearings} if sense is not None else None
        out = self.node.step(tick, inbox, bearings, placement)
        transmit = list(out.transmit)
        node = self.node
        if askers and node.position is not None:
            reply = PositionReply(position=(float(node.position[0]), float(node.position[1])),
                                  variance=float(0.5 * np.trace(node.covariance)))
            transmit += [(src, reply) for src in askers]
        state = None
        if out.moved and node.position is not None:
            state = State(sim_ns=sim_ns, tick=tick, id=self.id, kind="beacon", pose=[float(c) for c in node.position],
                          covariance=np.asarray(node.covariance, dtype=float).tolist())
        spawn = [lockstep.SpawnRequest(kind="beacon", spec=spec) for spec in out.spawn]
        return lockstep.StepResult(transmit=transmit, state=state, wake=out.wake, spawn=spawn, events=out.events)


behaviours.register(behaviours.BehaviourSpec(
    name="designer",
    params=DesignerParams,
    factory=DesignerBehaviour,
    kinds=("beacon",),
    bodies=(*dm.BODIES, *auction.BODIES, PositionRequest, PositionReply),
    sensors=("bearings",),
    body="static",
))
