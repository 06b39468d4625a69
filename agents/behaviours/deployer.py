"""``deployer``: a robot that carries beacons to placement jobs it wins (``placement = "carried"``).

It localizes exactly like ``path_follower`` (:class:`~agents.behaviours.path_follower.RobotBehaviour`:
EKF on the odometry, ToTal fixes from the bearings to beacons whose positions it learned over the
radio) and also learns beacons from the designers' :class:`~agents.deployment.messages.Announce`
broadcasts (position, variance (xx + yy) / 2). It bids for the :class:`~agents.deployment.auction.Job` s
it hears (an :class:`~agents.deployment.auction.Bidder`, capacity from the scenario's
``[deployment].deployers`` entry) and drives to the job it holds with the go-to-goal controller
(:func:`agents.paths.path_command`) on its ESTIMATED pose. Once the award is confirmed and its
estimate is within ``tolerance`` of the job, it stops and drops the beacon where it REALLY is
(``SpawnRequest(here=True)``: the new agent ``<me>.<n>`` joins at the next tick) and reports
:class:`~agents.deployment.auction.Delivered`. With no job it stands still.

Events (``event/<me>``): the bidder's (``"bid"``, ``"accepted"``, ``"confirmed"``, ``"declined"``,
``"released"``), ``"dropped_beacon"`` ``{key, beacon, target [x, y], estimate [x, y]}`` and
``"localization_failed"`` ``{count, error}`` (a fix that raised is skipped, never fatal).
"""

from __future__ import annotations

import math
from typing import Annotated, Any

import msgspec
import numpy as np

from beaconswarm.agents.scenario.ids import spawned_id
from beaconswarm.agents import behaviours
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.behaviours.path_follower import RobotBehaviour
from beaconswarm.agents.deployment import auction
from beaconswarm.agents.deployment.messages import Announce
from beaconswarm.bus import lockstep
from beaconswarm.bus.messages import PositionReply, PositionRequest, Radio, Sense

Positive = scn.Positive


class Deployer(behaviours.NoParams, tag_field="kind", tag="deployer"):
    """Go-to-goal and drop parameters (the capacity is the ``[deployment].deployers`` entry's).

    ``tolerance`` (m): the estimate's distance to the job at which the robot drops (and at
    which the controller stops). ``speed`` (m/s), ``turn_gain`` (1/s), ``max_turn`` (rad/s):
    the controller's, as in a waypoint path. ``retry`` (ticks): first repeat interval of an
    unanswered Accept / Delivered.
    """

    tolerance: Positive = 0.02
    speed: Positive = 0.2
    turn_gain: Positive = 3.0
    max_turn: Positive = 2.5
    retry: Annotated[int, msgspec.Meta(ge=1)] = 2


def capacity_of(robot_id: str, s: scn.Scenario) -> int:
    """Beacons robot ``robot_id`` carries: its ``[deployment].deployers`` entry's capacity, or
    the schema's default capacity for a robot not listed there."""
    if s.deployment is not None:
        for deployer in s.deployment.deployers:
            if deployer.id == robot_id:
                return int(deployer.capacity)
    return int(scn.Deployer(id=robot_id).capacity)


class DeployerBehaviour(RobotBehaviour):
    """One deployer robot's per-tick logic; ``step`` is a function of its inputs and its past only."""

    def __init__(self, robot: scn.Robot, s: scn.Scenario) -> None:
        super().__init__(robot, s)
        self.deploy: Deployer = robot.behaviour if isinstance(robot.behaviour, Deployer) else Deployer()
        self.bidder = auction.Bidder(capacity_of(robot.id, s), robot.id, retry=self.deploy.retry)
        self.spawned = 0  # this agent's spawns so far: the next one is spawned_id(me, spawned + 1)

    def _learn(self, received: list[Radio]) -> None:
        for message in received:
            body = message.body
            if isinstance(body, PositionReply):
                self.known[message.src] = (body.position, body.variance)
            elif isinstance(body, Announce) and body.position is not None and body.covariance is not None:
                xx, _, _, yy = body.covariance
                variance = (xx + yy) / 2.0
                if all(math.isfinite(c) for c in (*body.position, variance)) and variance >= 0.0:
                    self.known[message.src] = ((float(body.position[0]), float(body.position[1])), float(variance))

    def _drive(self, tick: int, pose: np.ndarray, goal: tuple[float, float]) -> tuple[float, float]:
        """Wheel speeds of the go-to-goal controller toward ``goal`` from the estimated ``pose``."""
        p = self.deploy
        return self.drive_to(tick, pose, goal, scn.WaypointPath(points=(goal,), speed=p.speed, tolerance=p.tolerance,
                                                                turn_gain=p.turn_gain, max_turn=p.max_turn))

    def step(self, tick: int, sim_ns: int, sense: Sense | None, received: list[Radio]) -> lockstep.StepResult:
        self._learn(received)
        transmit: list[tuple[str, Any]] = []
        events: list[tuple[str, dict[str, Any]]] = []
        updated = self.localize(tick, sense, transmit, events)
        pose = np.asarray(self.ekf.x, dtype=float).reshape(3)
        here = (float(pose[0]), float(pose[1])) if np.all(np.isfinite(pose)) else None
        sent, happened = self.bidder.step(tick, here, [(m.src, m.body) for m in received])
        transmit += sent
        events += happened
        actuation = (0.0, 0.0)
        spawn: list[lockstep.SpawnRequest] = []
        target = self.bidder.target
        if target is not None and here is not None:
            distance = math.dist(here, target.position)
            if target.confirmed and distance <= self.deploy.tolerance:
                # Stop and drop: the world puts the beacon at our TRUE position (it joins next tick).
                self.spawned += 1
                beacon = spawned_id(self.robot.id, self.spawned)
                spawn.append(lockstep.SpawnRequest(kind="beacon", spec=dict(target.spec), here=True))
                transmit += self.bidder.dropped(tick, beacon)
                events.append(("dropped_beacon", {
                    "key": target.key, "auctioneer": target.auctioneer, "beacon": beacon,
                    "target": list(target.position), "estimate": list(here), "distance": distance,
                }))
            else:
                # Unconfirmed: drive there already, but wait at the target for the confirmation.
                actuation = self._drive(tick, pose, target.position)
        state = self.state(sim_ns, tick, pose, updated)
        # Idle (a run that ends when quiet may end): no job to drive to, nothing to say.
        idle = target is None and not transmit and not spawn
        return lockstep.StepResult(actuation=actuation, transmit=transmit, state=state, spawn=spawn, events=events, idle=idle)


behaviours.register(behaviours.BehaviourSpec(
    name="deployer",
    params=Deployer,
    factory=DeployerBehaviour,
    kinds=("robot",),
    # What it sends, and what it must decode: the auctioneers' bodies and the designers' Announce.
    bodies=(PositionRequest, PositionReply, *auction.BODIES, Announce),
    sensors=("odometry", "bearings"),
    every_tick=True,
    body="unicycle",
))
