"""A test-only plug-in: a ``designer`` beacon that leaves (dies) after tick ``leave_at``.

It runs the real designer protocol until then, so it leaves in the middle of whatever it was
doing — an agreement, a claim — as a crashed beacon would.
"""

from __future__ import annotations

from beaconswarm.agents import behaviours
from beaconswarm.agents.behaviours.designer import DesignerBehaviour
from beaconswarm.agents.deployment import auction
from beaconswarm.agents.deployment import messages as dm
from beaconswarm.bus.messages import PositionReply, PositionRequest


class MortalDesigner(behaviours.NoParams, tag_field="kind", tag="mortal_designer"):
    leave_at: int = 0


class MortalDesignerBehaviour(DesignerBehaviour):
    def __init__(self, beacon, s) -> None:
        super().__init__(beacon, s)
        self.leave_at = beacon.behaviour.leave_at

    def step(self, tick, sim_ns, sense, received):
        result = super().step(tick, sim_ns, sense, received)
        if tick >= self.leave_at:
            result.leave = True
        return result


behaviours.register(behaviours.BehaviourSpec(
    name="mortal_designer",
    params=MortalDesigner,
    factory=MortalDesignerBehaviour,
    kinds=("beacon",),
    bodies=(*dm.BODIES, *auction.BODIES, PositionRequest, PositionReply),
    sensors=("bearings",),
    body="static",
))
