"""The robot process: localization over the bus and path following.

:class:`RobotBehaviour` is the per-tick logic (no I/O): it asks the beacons in radio range for
their positions (broadcast :class:`~bus.messages.PositionRequest`, cached
:class:`~bus.messages.PositionReply`), predicts its EKF with the world's odometry, triangulates
the world's bearings with ToTal (``agents.localization.localize``) when it knows >= 3 of the
beacons it sees, fuses the fix when the filter's own covariance exceeds the scenario's trigger,
publishes its estimated pose + covariance and commands wheel speeds for its path.
:func:`main` runs it as an agent process (:func:`bus.lockstep.run_agent`).
"""

from __future__ import annotations

import threading

import numpy as np

from agents import localization as _library
from bus import lockstep
from bus.messages import PositionReply, PositionRequest, Radio, Sense, State
from launcher import scenario as scn

#: Ticks a robot waits for replies before it asks again for beacons it sees but does not know.
REQUEST_RETRY_TICKS = 5
#: Initial pose covariance: the robot starts from a known pose (thesis Sec. 6.1.1).
INITIAL_VARIANCE = 1e-6


class _Interim:
    """TEMPORARY stand-in for the parts of ``agents.localization`` that have not landed yet
    (same signatures as /work/notes/localization_api.md); removed once the library has them."""

    @staticmethod
    def covariance_trigger(P, threshold):
        return bool(np.sqrt(P[0, 0] + P[1, 1]) > threshold)

    class Estimate:
        def __init__(self, pose, covariance, valid, triplet):
            self.pose, self.covariance, self.valid, self.triplet = pose, covariance, valid, triplet

    @staticmethod
    def localize(beacons, bearings, beacon_var, bearing_var, method="best"):
        from itertools import combinations

        from agents.localization.covariance import total_covariance
        from agents.localization.total import total

        best = None
        for triplet in combinations(range(len(beacons)), 3):
            idx = list(triplet)
            fix = total(beacons[idx], bearings[idx])
            if not fix.valid:
                continue
            cov = total_covariance(beacons[idx], bearings[idx], np.asarray(beacon_var)[idx], bearing_var)
            score = cov[0, 0] + cov[1, 1]
            if np.isfinite(score) and (best is None or score < best[0]):
                best = (score, np.array([*fix.position, fix.heading]), cov, triplet)
        if best is None:
            return _Interim.Estimate(np.full(3, np.nan), np.full((3, 3), np.nan), False, ())
        return _Interim.Estimate(best[1], best[2], True, best[3])

    class IntermittentEKF:
        def __init__(self, pose0, P0, odometry_var):
            self.x, self.P, self.M = np.array(pose0, float), np.array(P0, float), np.array(odometry_var, float)

        def predict(self, v, omega, dt):
            th = self.x[2]
            F = np.array([[1, 0, -v * dt * np.sin(th)], [0, 1, v * dt * np.cos(th)], [0, 0, 1]])
            G = np.array([[dt * np.cos(th), 0], [dt * np.sin(th), 0], [0, dt]])
            self.x = self.x + np.array([v * dt * np.cos(th), v * dt * np.sin(th), omega * dt])
            self.P = F @ self.P @ F.T + G @ self.M @ G.T

        def update(self, z, R):
            y = np.asarray(z, float) - self.x
            y[2] = (y[2] + np.pi) % (2 * np.pi) - np.pi
            S = self.P + R
            K = self.P @ np.linalg.inv(S)
            self.x = self.x + K @ y
            self.P = (np.eye(3) - K) @ self.P
            return True


loc = _library if hasattr(_library, "IntermittentEKF") else _Interim


def unicycle_to_wheel_speeds(v: float, omega: float, wheel_radius: float, axle: float) -> tuple[float, float]:
    """Wheel speeds ``(w_right, w_left)`` (rad/s) that drive ``(v, omega)``: the inverse of
    ``agents.localization.wheel_speeds_to_unicycle`` (v = r (wR + wL) / 2, omega = r (wR - wL) / L)."""
    half = omega * axle / 2.0
    return (v + half) / wheel_radius, (v - half) / wheel_radius


class RobotBehaviour:
    """One robot's per-tick logic; ``step`` is a function of its inputs and its own past only."""

    kind = "robot"
    needs_sense = True

    def __init__(self, robot: scn.Robot, s: scn.Scenario) -> None:
        self.robot = robot
        self.scenario = s
        self.known: dict[str, tuple[tuple[float, float], float]] = {}
        self.last_request = -(10**9)
        self.target = 0
        odometry_var = np.diag([robot.speed_noise, robot.turn_noise])
        self.ekf = loc.IntermittentEKF(
            np.asarray(robot.pose, dtype=float), INITIAL_VARIANCE * np.eye(3), odometry_var
        )

    def _fix(self, sense: Sense):
        """ToTal fix from the bearings to known beacons, or None (fewer than 3, or invalid)."""
        seen = [b for b in sense.bearings if b.beacon in self.known]
        if len(seen) < 3:
            return None
        beacons = np.array([self.known[b.beacon][0] for b in seen])
        beacon_var = np.array([self.known[b.beacon][1] for b in seen])
        bearings = np.array([b.angle for b in seen])
        estimate = loc.localize(
            beacons, bearings, beacon_var, self.scenario.sensors.bearing_var, method=self.scenario.localization.method
        )
        if not estimate.valid or not np.all(np.isfinite(estimate.covariance)):
            return None
        return estimate

    def step(self, tick: int, sim_ns: int, sense: Sense | None, received: list[Radio]) -> lockstep.StepResult:
        for message in received:
            if isinstance(message.body, PositionReply):
                self.known[message.src] = (message.body.position, message.body.variance)
        transmit = []
        updated = False
        if sense is not None:
            if sense.odometry is not None:
                self.ekf.predict(sense.odometry[0], sense.odometry[1], self.scenario.dt)
            if self.robot.localize:
                unknown = [b.beacon for b in sense.bearings if b.beacon not in self.known]
                if unknown and tick - self.last_request >= REQUEST_RETRY_TICKS:
                    transmit.append(("*", PositionRequest()))
                    self.last_request = tick
                if loc.covariance_trigger(self.ekf.P, self.scenario.localization.trigger):
                    estimate = self._fix(sense)
                    if estimate is not None:
                        updated = bool(self.ekf.update(estimate.pose, estimate.covariance))
        pose = np.asarray(self.ekf.x, dtype=float).reshape(3)
        command = scn.path_command(self.robot, tick, self.scenario.dt, pose, self.target)
        self.target = command.target
        wheels = unicycle_to_wheel_speeds(command.v, command.omega, self.robot.wheel_radius, self.robot.axle)
        state = State(
            sim_ns=sim_ns,
            tick=tick,
            id=self.robot.id,
            kind="robot",
            pose=[float(c) for c in pose],
            covariance=np.asarray(self.ekf.P, dtype=float).reshape(3, 3).tolist(),
            updated=updated,
            known_beacons=len(self.known),
        )
        return lockstep.StepResult(command=wheels, transmit=transmit, state=state)


def main(connect: str, run: str, s: scn.Scenario, robot_id: str) -> None:
    """Body of one robot process."""
    from bus import session

    robot = next(r for r in s.robots if r.id == robot_id)
    stop = threading.Event()
    lockstep.install_stop_signals(stop)
    with session.client(connect) as zs:
        bus = session.Bus(zs, run, robot_id)
        try:
            lockstep.run_agent(bus, robot_id, RobotBehaviour(robot, s), s.seed, stop)
        finally:
            bus.close()
