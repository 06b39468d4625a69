"""``coverage``: a robot that covers and explores (thesis ch. 5) and merges maps on encounter over the radio.

Each tick it runs :func:`agents.coverage.robot.step` — Eq. 37's gradient or Lloyd's centroid,
or F1-F3 exploration (Eqs. 41, 58, 59) over the run's CVT — on what it knows: its position
(the truth from the ``pose`` sensor with ``[coverage] localization = "perfect"``, else its EKF
estimate from odometry and ToTal fixes, as ``path_follower``), the event density the world's
``density`` sensor read at the grid cells within D of where it REALLY is, and the radio:

- every tick it broadcasts :class:`~agents.coverage.messages.CoveragePosition` (the neighbours
  of Eq. 37; hearing one is an encounter);
- with ``merge = true`` it sends each robot it heard this tick the :class:`MapDelta` of its
  map since what that robot acknowledged (:mod:`agents.coverage.exchange`; entries that robot
  gave it are left out), and acknowledges every delta it receives in its next position
  broadcast (:class:`MapAck`); a lost delta or ack is resent.

It moves by the displacement of the step: a velocity for a holonomic body, a go-to-goal
toward ``estimate + displacement`` for a unicycle. In the last ``[coverage] settle`` seconds it
holds still, stops sensing and only exchanges maps. With ``[coverage.static]`` the planner (the
first coverage robot) places static sensing beacons (``static_sensor``) once its map has every
reachable cell visited, and every robot that hears one covers the residual density.

Events (``event/<robot>``): ``visit`` {cell, t} at the start of each visit of a Voronoi cell;
``map`` {digest, known, visited} when its map changed; ``stalled`` {target, position, ticks}
when it tried to move for :data:`STALL_TICKS` ticks without moving (blocked, never silent);
``all_visited`` {t}; ``static_claim`` {sites, region (the informative cells the sites cover with
probability >= C_th), informative (how many cells have R-hat > R_MIN), complete, threshold, achieved}; ``step_failed``
{count, error} (a step that raised is skipped: the robot holds still, never dies of numerics).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import msgspec
import numpy as np

from beaconswarm.agents import behaviours
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.behaviours.path_follower import RobotBehaviour
from beaconswarm.agents.coverage import mixed
from beaconswarm.agents.coverage.exchange import MapExchange
from beaconswarm.agents.coverage.maps import CoverageMap, merge_entries
from beaconswarm.agents.coverage.messages import BODIES, CoveragePosition, MapAck, MapDelta
from beaconswarm.agents.coverage.robot import PositionMessage, Reading, Received, initial_state, step
from beaconswarm.agents.coverage.sensing import joint_range_coverage
from beaconswarm.agents.scenario import coverage as cov
from beaconswarm.agents.world.sensors import density_of_reading
from beaconswarm.bus import lockstep
from beaconswarm.bus.messages import PositionReply, PositionRequest, Radio, Sense

#: Ticks a robot may try to move without moving before it reports ``stalled``.
STALL_TICKS = 10
#: A tick "moved" when the position changed by more than this fraction of the commanded step.
STALL_FRACTION = 0.1
#: Commands shorter than this fraction of the step (gradient creep near a maximum) are not tries.
STALL_MIN_STEP = 0.25


class CoverageRobot(behaviours.NoParams, tag_field="kind", tag="coverage"):
    """``strategy``: this robot's, overriding ``[coverage] strategy``. ``turn_gain`` (1/s) and
    ``max_turn`` (rad/s): the go-to-goal controller of a unicycle body."""

    strategy: Literal["gradient", "lloyd", "F1", "F2", "F3"] | None = None
    turn_gain: scn.Positive = 3.0
    max_turn: scn.Positive = 2.5


def select_sensors(robot: scn.Robot, s: scn.Scenario) -> tuple[str, ...]:
    """The truth for a robot with perfect localization, odometry and bearings for one that localizes."""
    perfect = s.coverage is not None and s.coverage.localization == "perfect"
    return ("pose", "density") if perfect else ("odometry", "bearings", "density")


class CoverageBehaviour(RobotBehaviour):
    """One coverage robot on the runtime (module docstring)."""

    def __init__(self, robot: scn.Robot, s: scn.Scenario) -> None:
        super().__init__(robot, s)
        c = s.coverage or scn.Coverage()
        self.cover = c
        self.own: CoverageRobot = robot.behaviour if isinstance(robot.behaviour, CoverageRobot) else CoverageRobot()
        self.setup = cov.setup(s)
        self.robots = self.setup.robots
        self.map_id = {r: i for i, r in enumerate(self.robots)}  # agent id -> map id (its writer index)
        self.me = self.map_id[robot.id]
        self.context = self.setup.context(self.own.strategy or c.strategy)
        self.perfect = c.localization == "perfect"
        self.memory = self.setup.params.exploration.memory
        self.cstate = initial_state(self.me, np.asarray(robot.pose[:2], dtype=float), self.context)
        self.exchange = MapExchange(len(self.setup.grid.centres), len(self.setup.tessellation.areas))
        self.settle_from = scn.n_ticks(s) - math.ceil(c.settle / s.dt - 1e-9) if c.settle > 0 else None
        self.reachable = self.setup.reachable
        self.visiting = -1
        self.previous: np.ndarray | None = None
        self.trying = 0
        self.stalled = False
        self.all_visited = False
        self.failed = 0
        self.static_sites: dict[tuple[float, float], None] = {}
        self.planned = False

    # ------------------------------------------------------------------ radio in

    def _inbox(self, received: list[Radio]) -> tuple[list[PositionMessage], list[tuple[str, MapDelta]], list[tuple[str, MapAck]], list]:
        latest: dict[str, PositionMessage] = {}
        deltas, acks, sensors = [], [], []
        for message in received:
            body, src = message.body, message.src
            if isinstance(body, CoveragePosition) and src in self.map_id and src != self.robot.id:
                latest[src] = PositionMessage(self.map_id[src], body.t, np.asarray(body.position, dtype=float))
                acks += [(src, ack) for ack in body.acks if ack.to == self.robot.id]
            elif isinstance(body, MapDelta) and src in self.map_id and src != self.robot.id:
                deltas.append((src, body))
            elif isinstance(body, StaticSensorHello):
                sensors.append(body)
            elif isinstance(body, PositionReply):
                self.known[src] = (body.position, body.variance)
        return [latest[k] for k in sorted(latest)], deltas, acks, sensors

    # ------------------------------------------------------------------ the tick

    def _position(self, tick: int, sense: Sense | None, transmit: list, events: list) -> tuple[np.ndarray, bool]:
        """Where the robot believes it is: the truth (perfect) or its EKF (``path_follower``'s localization)."""
        if self.perfect:
            pose = sense.pose if sense is not None and sense.pose is not None else (*self.cstate.position, 0.0)
            return np.asarray(pose[:2], dtype=float), False
        updated = self.localize(tick, sense, transmit, events)
        return np.asarray(self.ekf.x, dtype=float).reshape(3)[:2].copy(), updated

    def _learn_static(self, sensors: list) -> None:
        new = [tuple(h.position) for h in sensors if tuple(h.position) not in self.static_sites]
        if not new:
            return
        for site in new:
            self.static_sites[site] = None
        sites = np.array(sorted(self.static_sites), dtype=float)
        coverage = joint_range_coverage(self.setup.grid.centres, sites, self.setup.params.range_sensor)
        self.context = self.context._replace(static_miss=1.0 - coverage)

    def _plan_static(self, tick: int, events: list) -> list[lockstep.SpawnRequest]:
        """Mixed coverage (§5.5): the planner places static sensors on its model's peaks once."""
        c = self.cover.static
        if c is None or self.planned or self.me != 0 or not self.all_visited:
            return []
        self.planned = True
        p = self.setup.params
        m = self.cstate.map
        sites, achieved = mixed.place_static_sensors(m.value, self.setup.grid, p.r_min, p.coverage_threshold, p.range_sensor, c.count)
        informative = mixed.informative_region(m.value, self.setup.grid, p.r_min)
        # Claim only what the sites meet (Eq. 51): all of R-hat > R_MIN when ``count`` sufficed.
        covered = joint_range_coverage(self.setup.grid.centres[informative], sites, p.range_sensor) if len(sites) else np.zeros(len(informative))
        region = informative[covered >= p.coverage_threshold]
        events.append(("static_claim", {
            "sites": [[float(x), float(y)] for x, y in sites], "region": [int(i) for i in region],
            "informative": int(len(informative)), "complete": bool(len(region) == len(informative)),
            "threshold": p.coverage_threshold, "achieved": float(achieved), "t": tick,
        }))
        return [lockstep.SpawnRequest(kind="beacon", spec={"position": [float(x), float(y)], "behaviour": {"kind": "static_sensor"}})
                for x, y in sites]

    def _drive(self, tick: int, position: np.ndarray, displacement: np.ndarray) -> tuple[float, float] | None:
        dt = self.scenario.dt
        if not np.any(displacement):
            return None if self.robot.body == "holonomic" else (0.0, 0.0)
        if self.robot.body == "holonomic":
            return (float(displacement[0] / dt), float(displacement[1] / dt))
        goal = (float(position[0] + displacement[0]), float(position[1] + displacement[1]))
        path = scn.WaypointPath(points=(goal,), speed=self.cover.speed, tolerance=1e-3 * self.cover.speed * dt + 1e-9,
                                turn_gain=self.own.turn_gain, max_turn=self.own.max_turn)
        return self.drive_to(tick, np.asarray(self.ekf.x, dtype=float).reshape(3), goal, path)

    def _stall(self, position: np.ndarray, wanted: float, target: int, events: list) -> None:
        """Count ticks spent trying to move without moving; report once per episode."""
        if self.previous is not None and wanted >= STALL_MIN_STEP * self.setup.params.motion.max_step:
            moved = float(np.linalg.norm(position - self.previous))
            self.trying = self.trying + 1 if moved < STALL_FRACTION * wanted else 0
        else:
            self.trying = 0
        if self.trying >= STALL_TICKS and not self.stalled:
            self.stalled = True
            events.append(("stalled", {"target": target, "position": [float(position[0]), float(position[1])], "ticks": self.trying}))
        elif self.trying == 0:
            self.stalled = False

    def step(self, tick: int, sim_ns: int, sense: Sense | None, received: list[Radio]) -> lockstep.StepResult:
        positions, deltas, acks, sensors = self._inbox(received)
        transmit: list[tuple[str, Any]] = []
        events: list[tuple[str, dict[str, Any]]] = []
        for src, ack in acks:
            self.exchange.acknowledged(src, ack, tick)
        before = self.cstate.map
        # The peers' deltas merged entry by entry into a copy (the join is the library's merge;
        # robot.step then gets no maps to merge), acknowledged in this tick's position broadcast.
        merged, credits, answers = before, [], []
        for src, delta in deltas:
            try:
                entries, ack = self.exchange.receive_entries(src, delta)
            except ValueError as exc:
                events.append(("bad_map", {"src": src, "error": str(exc)}))
                continue
            if merged is before:
                merged = CoverageMap(before.value.copy(), before.stamp.copy(), before.writer.copy(), before.visited.copy())
            merge_entries(merged, entries, inplace=True)
            credits.append((src, entries))
            answers.append(ack)
        self.cstate = self.cstate._replace(map=merged)
        self._learn_static(sensors)
        position, updated = self._position(tick, sense, transmit, events)
        settling = self.settle_from is not None and tick >= self.settle_from
        displacement, target = np.zeros(2), self.cstate.target
        if not settling and np.all(np.isfinite(position)):
            try:
                cells, values = density_of_reading(sense.readings.get("density") if sense is not None else None)
                if len(cells) and (cells.min() < 0 or cells.max() >= len(self.setup.grid.centres)):
                    raise ValueError("density reading names cells outside the grid")
                r = Reading(position, cells, values)
                self.cstate, command, _ = step(self.cstate, Received(r, tuple(positions)), self.context)
                displacement, target = command.displacement, self.cstate.target
                self._stall(position, float(np.linalg.norm(displacement)), target, events)
            except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
                self.failed += 1
                events.append(("step_failed", {"count": self.failed, "error": f"{type(exc).__name__}: {exc}"}))
        self.previous = position
        after = self.cstate.map  # settling, lost or a failed step: still what the peers sent
        changed = self.exchange.note(before, after, tick) or not np.array_equal(before.visited, after.visited)
        for src, entries in credits:
            self.exchange.credit(src, entries, after)
        if changed:
            events.append(("map", {"digest": self.exchange.digest, "known": int(np.count_nonzero(after.known)),
                                   "visited": int(np.count_nonzero(after.visited >= 0))}))
        if self.cstate.visiting >= 0 and self.cstate.visiting != self.visiting:
            events.append(("visit", {"cell": int(self.cstate.visiting), "t": tick}))
        self.visiting = self.cstate.visiting if not settling else -1
        if not self.all_visited and bool(np.all((after.visited >= 0) | ~self.reachable)):
            self.all_visited = True
            events.append(("all_visited", {"t": tick}))
        spawn = self._plan_static(tick, events)

        if np.all(np.isfinite(position)):  # a robot lost in its numerics says nothing of where it is
            transmit.append(("*", CoveragePosition(t=tick, position=(float(position[0]), float(position[1])), acks=answers)))
        if self.cover.merge:
            for heard in positions:
                peer = self.robots[heard.robot]
                delta = self.exchange.delta(peer, after, tick, tick)
                if delta is not None:
                    transmit.append((peer, delta))
        actuation = None if settling else self._drive(tick, position, displacement)
        pose = np.array([position[0], position[1], 0.0]) if self.perfect else np.asarray(self.ekf.x, dtype=float).reshape(3)
        state = self.state(sim_ns, tick, pose, updated)
        return lockstep.StepResult(actuation=actuation, transmit=transmit, state=state, spawn=spawn, events=events)


# --------------------------------------------------------------------------- static sensors


class StaticSensorHello(msgspec.Struct, frozen=True, tag="static_sensor"):
    """A static sensing beacon's position (m): robots that hear it cover the residual density."""

    position: tuple[float, float]


class StaticSensorParams(behaviours.NoParams, tag_field="kind", tag="static_sensor"):
    """``every`` (ticks): how often it repeats its hello (robots out of range hear a later one)."""

    every: Annotated[int, msgspec.Meta(ge=1)] = 20


class StaticSensor:
    """A beacon placed for mixed coverage (§5.5): says where it is every ``every`` ticks and
    answers position requests (robots localize on it like on any beacon)."""

    def __init__(self, beacon: scn.Beacon, s: scn.Scenario) -> None:
        self.beacon = beacon
        self.params = beacon.behaviour if isinstance(beacon.behaviour, StaticSensorParams) else StaticSensorParams()
        self.next_hello: int | None = None  # its first tick (when it joins) says hello

    def step(self, tick: int, sim_ns: int, sense: Sense | None, received: list[Radio]) -> lockstep.StepResult:
        position = (float(self.beacon.position[0]), float(self.beacon.position[1]))
        transmit: list[tuple[str, Any]] = []
        if self.next_hello is None or tick >= self.next_hello:
            transmit.append(("*", StaticSensorHello(position=position)))
            self.next_hello = tick + self.params.every
        for message in received:
            if isinstance(message.body, PositionRequest) and self.beacon.id in message.body.wanted:
                transmit.append((message.src, PositionReply(position=position, variance=float(self.beacon.variance))))
        return lockstep.StepResult(transmit=transmit, wake=self.next_hello)


behaviours.register(behaviours.BehaviourSpec(
    name="coverage",
    params=CoverageRobot,
    factory=CoverageBehaviour,
    kinds=("robot",),
    bodies=(*BODIES, StaticSensorHello, PositionRequest, PositionReply),
    sensors=("odometry", "bearings", "pose", "density"),
    select_sensors=select_sensors,
    every_tick=True,
    body="holonomic",
))

behaviours.register(behaviours.BehaviourSpec(
    name="static_sensor",
    params=StaticSensorParams,
    factory=StaticSensor,
    kinds=("beacon",),
    bodies=(StaticSensorHello, PositionRequest, PositionReply),
    body="static",
))
