"""Path following (agents.paths): the thesis trajectory and waypoints."""

import math

import numpy as np
import pytest

from beaconswarm.agents import paths
from beaconswarm.agents import scenario as sc


def unicycle(pose, v, omega, dt):
    x, y, theta = pose
    if abs(omega) < 1e-12:
        return (x + v * dt * math.cos(theta), y + v * dt * math.sin(theta), theta)
    return (
        x + v / omega * (math.sin(theta + omega * dt) - math.sin(theta)),
        y - v / omega * (math.cos(theta + omega * dt) - math.cos(theta)),
        theta + omega * dt,
    )


@pytest.mark.parametrize("dt", [0.1, 0.05])
def test_thesis_path_is_the_typical_trajectory_at_any_tick_length(dt):
    robot = sc.Robot(id="r1", pose=(0.0, 0.0, 0.0))  # the default path is the thesis trajectory
    steps = round(3.0 / dt)
    commands = [paths.path_command(robot, k, dt, (0.0, 0.0, 0.0)) for k in range(steps + 5)]
    straight = round(1.0 / dt)
    assert all(c[:2] == (0.8, 0.0) for c in commands[:straight])
    assert all(c[:2] == (1.0, 2.5) for c in commands[straight:])  # after = "turn" keeps turning
    pose = (0.0, 0.0, 0.0)
    for c in commands[:steps]:
        pose = unicycle(pose, c.v, c.omega, dt)
    # 0.8 m straight, then 2 s on a circle of radius 1 / 2.5 = 0.4 m centred at (0.8, 0.4).
    angle = 2.0 * 2.5
    expected = (0.8 + 0.4 * math.sin(angle), 0.4 - 0.4 * math.cos(angle), angle)
    assert np.allclose(pose, expected, atol=1e-9)
    stop = sc.Robot(id="x", pose=(0, 0, 0), path=sc.ThesisPath(after="stop"))
    assert paths.path_command(stop, round(3.0 / dt), dt, pose)[:2] == (0.0, 0.0)
    assert paths.path_command(stop, round(3.0 / dt) - 1, dt, pose)[:2] == (1.0, 2.5)


@pytest.mark.parametrize("loop", [False, True])
def test_waypoint_path_visits_every_waypoint_in_order(loop):
    points = ((0.8, 0.2), (0.8, 0.8), (0.2, 0.8))
    robot = sc.Robot(id="x", pose=(0.2, 0.2, math.pi), path=sc.WaypointPath(points=points, speed=0.5, loop=loop))
    pose, target, dt, visited = robot.pose, 0, 0.1, []
    for k in range(400):
        command = paths.path_command(robot, k, dt, pose, target)
        if command.target != target:
            visited.append(target)
        target = command.target
        assert 0.0 <= command.v <= 0.5 and abs(command.omega) <= 2.5
        pose = unicycle(pose, command.v, command.omega, dt)
    if loop:
        assert visited[:6] == [0, 1, 2, 0, 1, 2]
    else:
        assert visited == [0, 1, 2] and target == 3
        assert paths.path_command(robot, 400, dt, pose, target)[:2] == (0.0, 0.0)
        assert math.dist(pose[:2], points[-1]) <= robot.path.tolerance
