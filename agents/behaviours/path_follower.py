"""``path_follower``: a robot that localizes over the radio and follows its path (the default robot).

:class:`RobotBehaviour` is the per-tick logic (no I/O): it asks the beacons it sees for their
positions (a :class:`~bus.messages.PositionRequest` to each; the beacons in radio range answer
with a :class:`~bus.messages.PositionReply`, which it caches), predicts its EKF with the
world's odometry, triangulates the world's bearings with ToTal (``agents.localization.localize``)
when it knows >= 3 of the beacons it sees and the filter's own covariance exceeds the
scenario's trigger, fuses the fix, publishes its estimated pose + covariance and commands wheel
speeds for its path (:func:`agents.paths.path_command` on its estimated pose).
"""

from __future__ import annotations

import math
from typing import Annotated, Any

import msgspec

import numpy as np

from beaconswarm.agents import behaviours, paths
from beaconswarm.agents import localization as loc
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.localization.integrity import checked_fix
from beaconswarm.bus import lockstep
from beaconswarm.bus.messages import PositionReply, PositionRequest, Radio, Sense, State


class PathFollower(behaviours.NoParams, tag_field="kind", tag="path_follower"):
    """The path, noises and ``localize`` are the robot's own scenario keys.

    ``drops``: simulated times (s) at which the robot drops a beacon where it really is (a new
    ``position_server`` agent, its own process, joining at the next tick) with position
    variance ``drop_variance`` (m^2); one beacon per listed time, at the first tick at or after it.
    """

    drops: tuple[Annotated[float, msgspec.Meta(ge=0.0)], ...] = ()
    drop_variance: Annotated[float, msgspec.Meta(ge=0.0)] = 1e-4

#: Ticks a robot waits for replies before it asks again for a beacon it sees but does not know;
#: doubled after each unanswered request (a beacon seen beyond radio range never answers).
REQUEST_RETRY_TICKS = 5
REQUEST_RETRY_MAX_TICKS = 80
#: A robot asks for positions only while it knows fewer than this many of the beacons it sees
#: (ToTal needs 3; one more keeps a choice of triplet), and only for the missing number.
KNOWN_IN_VIEW = 4
#: The events of a robot's localization (any robot that localizes records them).
LOCALIZATION_EVENTS = ("localization_failed", "fix_rejected", "filter_reset", "fix_inconsistent", "beacons_excluded")
#: Initial pose covariance: the robot starts from a known pose (thesis Sec. 6.1.1).
INITIAL_VARIANCE = 1e-6


class RobotBehaviour:
    """One robot's per-tick logic; ``step`` is a function of its inputs and its own past only."""

    def __init__(self, robot: scn.Robot, s: scn.Scenario) -> None:
        self.robot = robot
        self.scenario = s
        self.params: PathFollower = robot.behaviour if isinstance(robot.behaviour, PathFollower) else PathFollower()
        # ticks of the drops still to come (first tick at or after each time)
        self.drops = sorted(max(0, math.ceil(t / s.dt - 1e-9)) for t in self.params.drops)
        self.known: dict[str, tuple[tuple[float, float], float]] = {}
        # beacon id -> (tick of the last request naming it, ticks to wait before the next one)
        self.asked: dict[str, tuple[int, int]] = {}
        self.target = 0
        self.failed_fixes = 0
        odometry_var = np.diag([robot.speed_noise, robot.turn_noise])
        self.ekf = loc.IntermittentEKF(
            np.asarray(robot.pose, dtype=float), INITIAL_VARIANCE * np.eye(3), odometry_var
        )

    def _wanted(self, tick: int, sense: Sense) -> list[str]:
        """Beacons seen but not known whose retry time has come (marked as asked now), as many
        as are missing to know :data:`KNOWN_IN_VIEW` of the beacons in view."""
        wanted: list[str] = []
        missing = KNOWN_IN_VIEW - sum(1 for b in sense.bearings if b.beacon in self.known)
        for reading in sense.bearings:
            if len(wanted) >= missing:
                break
            if reading.beacon in self.known:
                continue
            last, wait = self.asked.get(reading.beacon, (None, REQUEST_RETRY_TICKS))
            if last is None or tick - last >= wait:
                wanted.append(reading.beacon)
                self.asked[reading.beacon] = (tick, wait if last is None else min(2 * wait, REQUEST_RETRY_MAX_TICKS))
        return wanted

    def _fix(self, sense: Sense, events: list[tuple[str, dict[str, Any]]]):
        """ToTal fix from the bearings to known beacons, or None (fewer than 3, or invalid). With
        4 or more, bearings that contradict each other (a beacon moved since it said where it is)
        refuse the fix (``fix_inconsistent``), or with 5 or more leave the culprit out
        (``beacons_excluded``): :func:`agents.localization.integrity.checked_fix`."""
        seen = [b for b in sense.bearings if b.beacon in self.known]
        if len(seen) < 3:
            return None
        beacons = np.array([self.known[b.beacon][0] for b in seen])
        beacon_var = np.array([self.known[b.beacon][1] for b in seen])
        bearings = np.array([b.angle for b in seen])
        settings = self.scenario.localization
        if not settings.integrity:
            estimate = loc.localize(beacons, bearings, beacon_var, self.scenario.sensors.bearing_var, method=settings.method)
            return estimate if estimate.valid and np.all(np.isfinite(estimate.covariance)) else None
        checked = checked_fix(beacons, bearings, beacon_var, self.scenario.sensors.bearing_var, method=settings.method)
        estimate = checked.estimate
        if checked.excluded:
            events.append(("beacons_excluded", {"beacons": [seen[i].beacon for i in checked.excluded],
                                                "chi2": checked.chi2, "kept": len(seen) - len(checked.excluded)}))
        elif checked.chi2 is not None and not estimate.valid:
            events.append(("fix_inconsistent", {"beacons": [b.beacon for b in seen], "chi2": checked.chi2}))
        if not estimate.valid or not np.all(np.isfinite(estimate.covariance)):
            return None
        return estimate

    def localize(self, tick: int, sense: Sense | None, transmit: list[tuple[str, Any]],
                 events: list[tuple[str, dict[str, Any]]]) -> bool:
        """Predict the EKF with the odometry, ask for the beacons it sees but does not know, and
        fuse a ToTal fix when the filter's covariance exceeds the trigger; True if a fix was
        fused. A fix that fails numerically is skipped and counted (``localization_failed``); one
        the filter's gate rejects is recorded (``fix_rejected``), as is a reset (``filter_reset``)."""
        if sense is None:
            return False
        if sense.odometry is not None:
            self.predict(sense.odometry)
        if not self.robot.localize:
            return False
        # One unicast per wanted beacon: the bearing sensor tells beacons apart, and a
        # unicast reaches only its addressee (a broadcast reaches every agent's process).
        for beacon in self._wanted(tick, sense):
            transmit.append((beacon, PositionRequest(wanted=[beacon])))
        if not loc.covariance_trigger(self.ekf.P, self.scenario.localization.trigger):
            return False
        try:
            estimate = self._fix(sense, events)
            if estimate is None:
                return False
            resets = self.ekf.resets
            fused = bool(self.ekf.update(estimate.pose, estimate.covariance))
            # The gate's decisions are recorded: a rejected fix, and a reset on agreeing rejected
            # ones (the filter was lost: kidnapped, restarted cold, or after a slip).
            if self.ekf.resets > resets:
                events.append(("filter_reset", {"resets": self.ekf.resets, "pose": [float(c) for c in estimate.pose]}))
            elif not fused:
                events.append(("fix_rejected", {"rejections": self.ekf.rejections, "pose": [float(c) for c in estimate.pose]}))
            return fused
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
            self.failed_fixes += 1
            events.append(("localization_failed", {"count": self.failed_fixes, "error": f"{type(exc).__name__}: {exc}"}))
            return False

    def predict(self, odometry: tuple[float, ...]) -> None:
        """The filter's prediction over a tick from the measured ``(v, omega)``."""
        self.ekf.predict(odometry[0], odometry[1], self.scenario.dt)

    def pose(self) -> np.ndarray:
        """The estimated pose (x, y, theta) (3,)."""
        return np.asarray(self.ekf.x, dtype=float).reshape(3)

    def pose_covariance(self) -> np.ndarray:
        """The covariance (3, 3) of :meth:`pose`."""
        return np.asarray(self.ekf.P, dtype=float).reshape(3, 3)

    def actuate(self, tick: int, pose: np.ndarray) -> tuple[float, ...]:
        """Wheel speeds for the path's command at the estimated ``pose``."""
        command = paths.path_command(self.robot, tick, self.scenario.dt, pose, self.target)
        self.target = command.target
        w_right, w_left = loc.unicycle_to_wheel_speeds(command.v, command.omega, self.robot.wheel_radius, self.robot.axle)
        return float(w_right), float(w_left)

    def step(self, tick: int, sim_ns: int, sense: Sense | None, received: list[Radio]) -> lockstep.StepResult:
        for message in received:
            if isinstance(message.body, PositionReply):
                self.known[message.src] = (message.body.position, message.body.variance)
        transmit: list[tuple[str, Any]] = []
        events: list[tuple[str, dict[str, Any]]] = []
        updated = self.localize(tick, sense, transmit, events)
        pose = self.pose()
        actuation = self.actuate(tick, pose)
        spawn = []
        while self.drops and self.drops[0] <= tick:
            self.drops.pop(0)
            spawn.append(lockstep.SpawnRequest(kind="beacon", spec={"variance": self.params.drop_variance}, here=True))
        state = self.state(sim_ns, tick, pose, updated)
        return lockstep.StepResult(actuation=actuation, transmit=transmit, state=state, spawn=spawn, events=events)

    def drive_to(self, tick: int, pose: np.ndarray, goal: tuple[float, float], path: scn.WaypointPath) -> tuple[float, float]:
        """Wheel speeds of the go-to-goal controller (``path``'s speed, tolerance and gains) toward
        ``goal`` from the estimated ``pose`` (3,)."""
        path = msgspec.structs.replace(path, points=(goal,))
        command = paths.path_command(msgspec.structs.replace(self.robot, path=path), tick, self.scenario.dt, pose, 0)
        w_right, w_left = loc.unicycle_to_wheel_speeds(command.v, command.omega, self.robot.wheel_radius, self.robot.axle)
        return float(w_right), float(w_left)

    def state(self, sim_ns: int, tick: int, pose: np.ndarray, updated: bool) -> State:
        """The robot's state (sent in its ``Done``): its estimated pose ``(3,)``, the filter's covariance, whether it fused a fix."""
        return State(
            sim_ns=sim_ns,
            tick=tick,
            id=self.robot.id,
            kind="robot",
            pose=[float(c) for c in pose],
            covariance=self.pose_covariance().tolist(),
            updated=updated,
            known_beacons=len(self.known),
        )


behaviours.register(behaviours.BehaviourSpec(
    name="path_follower",
    params=PathFollower,
    factory=RobotBehaviour,
    kinds=("robot",),
    bodies=(PositionRequest,),
    sensors=("odometry", "bearings"),
    every_tick=True,
    body="unicycle",
))
