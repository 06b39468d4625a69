"""``quadrotor_follower``: a quadrotor that localizes over the radio and follows its path (Sec. 3.5.3).

It localizes as ``path_follower`` does (:class:`~agents.behaviours.path_follower.RobotBehaviour`:
beacon positions over the radio, ToTal fixes checked for integrity, fused when the filter's own
position covariance exceeds the trigger), but on the planar quadrotor: its filter is
:class:`~agents.localization.quadrotor.QuadrotorEKF` (state x, y, psi, v_x, v_y), predicted
with its measured inputs (roll, pitch, yaw rate: the ``odometry`` of a ``quadrotor`` body).

It flies its path like a unicycle would drive it: the path's command (v, omega)
(:func:`agents.paths.path_command` on the estimated pose, the thesis's typical trajectory or
waypoints) asks for the velocity v along its heading and the turn rate omega. A velocity loop
turns that into an acceleration, ``a = velocity_gain (v_des - v_est)``, capped at
``g tan(max_tilt)``, and the model's inversion
(:func:`~agents.localization.quadrotor.attitude_for`) into roll and pitch at the tick's
mid-heading; the yaw rate is ``omega cos(phi) cos(theta)`` (so that psi' = omega).
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec
import numpy as np

from beaconswarm.agents import behaviours, paths
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.behaviours.path_follower import INITIAL_VARIANCE, RobotBehaviour
from beaconswarm.agents.localization import quadrotor
from beaconswarm.bus.messages import PositionRequest


class QuadrotorFollower(behaviours.NoParams, tag_field="kind", tag="quadrotor_follower"):
    """``velocity_gain`` (1/s) of the velocity loop, ``max_tilt`` (rad) the largest roll or
    pitch it commands (module docstring); ``drops`` as ``path_follower``'s are not offered."""

    velocity_gain: Annotated[float, msgspec.Meta(gt=0.0, le=100.0)] = 2.0
    max_tilt: Annotated[float, msgspec.Meta(gt=0.0, lt=1.5)] = 0.3


class QuadrotorBehaviour(RobotBehaviour):
    """One quadrotor's per-tick logic: ``path_follower``'s localization on the quadrotor EKF."""

    def __init__(self, robot: scn.Robot, s: scn.Scenario) -> None:
        super().__init__(robot, s)
        self.flight: QuadrotorFollower = robot.behaviour if isinstance(robot.behaviour, QuadrotorFollower) else QuadrotorFollower()
        tilt = robot.tilt_noise if robot.tilt_noise is not None else quadrotor.TILT_VAR
        yaw = robot.yaw_rate_noise if robot.yaw_rate_noise is not None else quadrotor.YAW_RATE_VAR
        p0 = np.diag([INITIAL_VARIANCE] * 3 + [quadrotor.P0[3, 3], quadrotor.P0[4, 4]])
        self.ekf = quadrotor.QuadrotorEKF(np.array([*robot.pose, 0.0, 0.0]), p0, np.array([tilt, tilt, yaw]))

    def predict(self, odometry: tuple[float, ...]) -> None:
        """The quadrotor filter's prediction over a tick from the measured (phi, theta, r)."""
        self.ekf.predict(np.asarray(odometry[:3], dtype=float), self.scenario.dt)

    def pose(self) -> np.ndarray:
        return np.asarray(self.ekf.pose, dtype=float).reshape(3)

    def pose_covariance(self) -> np.ndarray:
        return np.asarray(self.ekf.pose_covariance, dtype=float).reshape(3, 3)

    def actuate(self, tick: int, pose: np.ndarray) -> tuple[float, ...]:
        """Roll, pitch and yaw rate for the path's (v, omega) at the estimated state (module docstring)."""
        dt = self.scenario.dt
        command = paths.path_command(self.robot, tick, dt, pose, self.target)
        self.target = command.target
        velocity = np.asarray(self.ekf.x, dtype=float)[3:]
        wanted = command.v * np.array([math.cos(pose[2]), math.sin(pose[2])])
        accel = self.flight.velocity_gain * (wanted - velocity)
        cap = quadrotor.GRAVITY * math.tan(self.flight.max_tilt)
        norm = float(np.hypot(*accel))
        if norm > cap:
            accel *= cap / norm
        phi, theta = quadrotor.attitude_for(accel, float(pose[2]) + 0.5 * command.omega * dt, velocity)
        phi = max(-self.flight.max_tilt, min(self.flight.max_tilt, phi))
        theta = max(-self.flight.max_tilt, min(self.flight.max_tilt, theta))
        return float(phi), float(theta), float(command.omega * math.cos(phi) * math.cos(theta))


behaviours.register(behaviours.BehaviourSpec(
    name="quadrotor_follower",
    params=QuadrotorFollower,
    factory=QuadrotorBehaviour,
    kinds=("robot",),
    bodies=(PositionRequest,),
    sensors=("odometry", "bearings"),
    every_tick=True,
    body="quadrotor",
))
