"""The world with a [coverage] table: obstacles block motion, the density sensor reads R(x, t)."""

import math

import msgspec
import numpy as np
import pytest

from beaconswarm.agents import localization as loc
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.coverage.robot import sense
from beaconswarm.agents.scenario.coverage import setup, space_of
from beaconswarm.agents.world import World, sensors

BASE = """
name = "wc"
seed = 3
dt = 0.1
duration = 5.0
mission = [[0, 0], [1, 0], [1, 1], [0, 1]]

[[beacons]]
id = "b1"
position = [0.9, 0.9]

[[robots]]
id = "r1"
pose = [0.22, 0.5, 0.0]
localize = false
behaviour = {kind = "path_follower"}
[robots.path]
kind = "waypoints"
points = [[0.9, 0.5]]
"""

#: A box across the robot's way to its waypoint.
OBSTACLE = ((0.5, 0.3), (0.6, 0.3), (0.6, 0.7), (0.5, 0.7))


def with_coverage(s, **coverage):
    """``s`` with a [coverage] table. (Loaded without one: the loader wants a coverage robot,
    and the coverage behaviour is not what these tests are about.)"""
    table = {"obstacles": [list(map(list, OBSTACLE))], "grid": 0.02, "cells": 20, **coverage}
    return msgspec.structs.replace(s, coverage=msgspec.convert(table, scn.Coverage))


def wheels(v, omega, robot):
    return tuple(float(w) for w in loc.unicycle_to_wheel_speeds(v, omega, robot.wheel_radius, robot.axle))


def step(world, actuations):
    world.actuate(actuations)
    world.advance()
    world.update_links()


def test_a_robot_driving_into_an_obstacle_stops_before_it_and_is_blocked():
    s = with_coverage(scn.loads(BASE))
    world = World(s)
    space = space_of(world.scenario)
    robot, i = s.robots[0], world.index["r1"]
    assert world.blocked.tolist() == [False, False]
    xs = []
    for k in range(12):  # 5 cm per tick toward the box at x = 0.5
        before = world.poses[i].copy()
        step(world, {"r1": wheels(0.5, 0.0, robot)})
        x, y, theta = world.poses[i]
        xs.append(x)
        assert space.contains(world.poses[[i], :2])[0]
        assert x < 0.5 and y == 0.5 and theta == 0.0
        assert world.blocked[i] == (before[0] + 0.05 > 0.5)
        assert not world.blocked[world.index["b1"]]
    assert world.blocked[i]
    assert xs[-1] == pytest.approx(0.5 - 1e-9, abs=1e-12)  # against the box, not pushed through
    np.testing.assert_allclose(world.executed[i], [0.5, 0.0, 0.0], atol=1e-12)  # the wheels still turned (v, omega; no third input)
    # Turning away: a quarter turn in place (heading as the body model gives it), then up and free.
    step(world, {"r1": wheels(0.0, math.pi / 2 / s.dt, robot)})
    assert world.poses[i, 2] == pytest.approx(math.pi / 2) and not world.blocked[i]
    for _ in range(3):
        step(world, {"r1": wheels(0.5, 0.0, robot)})
    assert world.poses[i, 1] == pytest.approx(0.65) and not world.blocked[i]


def test_a_robot_cannot_cross_a_thin_wall_in_one_tick_nor_leave_the_mission():
    wall = [[0.5, 0.1], [0.5005, 0.1], [0.5005, 0.9], [0.5, 0.9]]  # 0.5 mm: one tick jumps over it
    s = with_coverage(scn.loads(BASE), obstacles=[wall])
    world = World(s)
    robot, i = s.robots[0], world.index["r1"]
    for _ in range(10):
        step(world, {"r1": wheels(0.5, 0.0, robot)})
        assert world.poses[i, 0] < 0.5
    assert world.blocked[i]
    # Out of the mission: facing -x and driving keeps it in the square.
    world = World(with_coverage(scn.loads(BASE), obstacles=[]))
    world.poses[i, 2] = math.pi
    for _ in range(10):
        step(world, {"r1": wheels(0.5, 0.0, robot)})
    assert world.poses[i, 0] == pytest.approx(1e-9, abs=1e-12) and world.blocked[i]


def test_blocked_follows_joins_and_leaves():
    s = with_coverage(scn.loads(BASE))
    world = World(s)
    robot = s.robots[0]
    for _ in range(8):
        step(world, {"r1": wheels(0.5, 0.0, robot)})
    assert world.blocked.tolist() == [False, True]
    spec = scn.agent("robot", {"id": "r2", "pose": [0.1, 0.1, 0.0], "localize": False, "behaviour": {"kind": "path_follower"}})
    world.add(spec, "robot")
    assert world.blocked.tolist() == [False, True, False]
    world.remove("b1")
    assert world.ids == ["r1", "r2"] and world.blocked.tolist() == [True, False]
    step(world, {"r1": wheels(0.5, 0.0, robot), "r2": wheels(0.5, 0.0, robot)})
    assert world.blocked.tolist() == [True, False]
    assert world.poses[1, 0] == pytest.approx(0.15)


def test_without_a_coverage_table_nothing_is_stopped():
    s = scn.loads(BASE)
    world = World(s)
    robot, i = s.robots[0], world.index["r1"]
    for _ in range(20):
        step(world, {"r1": wheels(0.5, 0.0, robot)})
    assert world.poses[i, 0] == pytest.approx(0.22 + 1.0)  # through where the box would be, and out
    assert not world.blocked.any()
    assert sensors.read_density(world, [i]) == [{}]


def moving_density():
    """A bump that moves, so that the reading depends on t."""
    return {"kind": "bumps", "bumps": [{"centre": [0.3, 0.5], "spread": 0.15, "velocity": [0.05, 0.0]},
                                       {"centre": [0.8, 0.2], "spread": 0.1, "weight": 2.0}]}


def test_the_density_sensor_reads_what_sense_gives_at_the_true_position():
    s = with_coverage(scn.loads(BASE), density=moving_density())
    world = World(s)
    robot, i = s.robots[0], world.index["r1"]
    cs = setup(world.scenario)
    for _ in range(7):  # up against the box: some cells in the sensing disk are blocked
        step(world, {"r1": wheels(0.5, 0.0, robot)})
    (got,) = sensors.MODELS["density"](world, [i])
    reading = got["readings"]["density"]
    t = world.tick * s.dt
    want = sense(lambda p: cs.density(p, t), cs.grid, world.poses[i, :2], cs.params)
    cells, values = sensors.density_of_reading(reading)
    assert cells.tolist() == want.cells.tolist() and len(cells) > 0
    assert values.tolist() == want.values.tolist()  # bit for bit
    assert all(isinstance(v, str) for v in reading.values())  # JSON-ready, packed
    # The disk is D + margin around the truth, over free cells only (none inside the box).
    centres = cs.grid.centres[cells]
    assert np.linalg.norm(centres - world.poses[i, :2], axis=1).max() <= cs.params.sensing.radius + math.sqrt(2) * cs.grid.spacing
    assert cs.space.contains(centres).all()
    # At another time the moving bump gives other values: t is the world's tick x dt.
    at_zero = sense(lambda p: cs.density(p, 0.0), cs.grid, world.poses[i, :2], cs.params)
    assert values.tolist() != at_zero.values.tolist()
    # The model draws nothing from the world's RNG.
    state = world.rng.bit_generator.state
    sensors.MODELS["density"](world, [i, world.index["b1"]])
    assert world.rng.bit_generator.state == state


def test_world_sense_merges_the_density_reading_with_the_other_sensors(monkeypatch):
    s = with_coverage(scn.loads(BASE), density=moving_density())
    world = World(s)
    agent = world.agents["r1"]
    # As if its behaviour read the density (none registered here does): this agent's sensors only.
    monkeypatch.setattr(agent, "sensors", ("pose", "density"))
    step(world, {"r1": wheels(0.5, 0.0, s.robots[0])})
    (reading,) = world.sense(100, ["r1"])
    assert reading.pose == tuple(float(c) for c in world.poses[world.index["r1"]])
    assert set(reading.readings) == {"density"}
    assert reading.readings["density"] == sensors.read_density(world, [world.index["r1"]])[0]["readings"]["density"]
    assert reading.odometry is None and reading.bearings == []
