"""The world's ground truth, sensing and link rows (pure: no process, no bus)."""

import math

import msgspec
import numpy as np
import pytest

from beaconswarm.agents import behaviours
from beaconswarm.agents import localization as loc
from beaconswarm.agents.world import World
from beaconswarm.agents import scenario as scn


def scenario(**changes):
    s = scn.Scenario(
        name="w",
        seed=1,
        beacons=(
            scn.Beacon(id="b1", position=(0.5, 0.0)),
            scn.Beacon(id="b2", position=(0.0, 0.5)),
            scn.Beacon(id="b3", position=(-0.5, 0.0)),
        ),
        robots=(scn.Robot(id="r1", pose=(0.0, 0.0, 0.0), speed_noise=0.0),),
        mission=((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)),
        sensors=scn.Sensors(bearing_var=0.0),
    )
    return msgspec.structs.replace(s, **changes)


def step(world, actuations):
    """One tick of the world: actuate, move, then the new tick's link table."""
    world.actuate(actuations)
    world.advance()
    world.update_links()


def beacons(world):
    return world.poses[world.landmarks(), :2]


def wheels(v, omega, robot):
    return tuple(float(w) for w in loc.unicycle_to_wheel_speeds(v, omega, robot.wheel_radius, robot.axle))


def test_commanded_wheel_speeds_drive_the_unicycle():
    s = scenario()
    world = World(s)
    robot = s.robots[0]
    for _ in range(10):
        step(world, {"r1": wheels(0.5, 0.0, robot)})
    np.testing.assert_allclose(world.poses[world.index["r1"]], [0.5 * 10 * s.dt, 0.0, 0.0], atol=1e-12)
    # A constant turn closes a circle of radius v / omega after 2 pi / omega seconds.
    world = World(s)
    omega = 2 * math.pi / 2.0
    for _ in range(20):
        step(world, {"r1": wheels(0.4, omega, robot)})
    np.testing.assert_allclose(world.poses[world.index["r1"]], [0.0, 0.0, 0.0], atol=1e-9)
    assert world.tick == 20


def test_noise_free_sense_is_the_truth():
    s = scenario()
    world = World(s)
    robot = s.robots[0]
    step(world, {"r1": wheels(0.3, 0.5, robot)})
    sense = world.sense(123, ["r1"])[0]
    assert sense.tick == 1 and sense.sim_ns == 123
    np.testing.assert_allclose(sense.odometry, [0.3, 0.5], atol=1e-12)
    expected = loc.bearings_to(world.poses[world.index["r1"]], beacons(world))
    assert [b.beacon for b in sense.bearings] == ["b1", "b2", "b3"]
    np.testing.assert_allclose([b.angle for b in sense.bearings], expected, atol=1e-12)
    assert World(s).sense(0, ["r1"])[0].odometry is None  # no motion before the first tick


def test_range_and_field_of_view_limit_the_bearings():
    s = scenario(sensors=scn.Sensors(bearing_var=0.0, range=0.6, fov=math.pi))  # sees ahead: |bearing| <= pi/2
    seen = [b.beacon for b in World(s).sense(0, ["r1"])[0].bearings]
    assert seen == ["b1", "b2"]  # b3 is straight behind
    s = scenario(sensors=scn.Sensors(bearing_var=0.0, range=0.4))
    assert World(s).sense(0, ["r1"])[0].bearings == []


def test_noise_statistics_and_determinism():
    s = scenario(
        robots=(scn.Robot(id="r1", pose=(0.0, 0.0, 0.0), speed_noise=0.01, turn_noise=0.0004),),
        sensors=scn.Sensors(bearing_var=0.001),
    )
    a, b, c = World(s), World(s), World(msgspec.structs.replace(s, seed=2))
    errors, odometry = [], []
    truth = loc.bearings_to(np.zeros(3), beacons(a))
    for _ in range(2000):
        sense = a.sense(0, ["r1"])[0]
        assert sense == b.sense(0, ["r1"])[0]
        errors.append(loc.wrap_angle(np.array([x.angle for x in sense.bearings]) - truth))
        step(a, {})
        step(b, {})
        odometry.append(a.sense(0, ["r1"])[0].odometry)
        b.sense(0, ["r1"])
    assert c.sense(0, ["r1"])[0] != World(s).sense(0, ["r1"])[0]
    # 2000 x 3 draws: the sample variance is within a few percent of the scenario's.
    assert np.var(errors) == pytest.approx(0.001, rel=0.1)
    assert np.var(np.array(odometry), axis=0) == pytest.approx([0.01, 0.0004], rel=0.1)


def test_link_rows_name_the_messages_and_the_links_in_range():
    s = scenario(radio=scn.Radio(range=0.6, loss=scn.Bernoulli(p=0.25)))
    world = World(s)
    rows = world.link_rows({"r1": [("b3", 0), ("b1", 2), ("b1", 1)], "b1": [("b3", 4), ("r1", 0)], "b2": []}, 7, final=True)
    assert rows["r1"].messages == [("b1", 1), ("b1", 2), ("b3", 0)]  # canonical order
    assert sorted(rows["r1"].links) == ["b1", "b3"]  # both within 0.6 m of the origin
    assert rows["r1"].links["b1"].loss == 0.25 and rows["r1"].links["b1"].in_range
    assert sorted(rows["b1"].links) == ["r1"]  # b3 is 1 m away: out of range, so not listed
    assert rows["b2"].messages == [] and rows["b2"].links == {}  # a wake-up row
    assert all(row.final and row.sim_ns == 7 and row.tick == 0 for row in rows.values())
    assert world.link_rows({}, 0) == {}


class Drifter(behaviours.NoParams, tag_field="kind", tag="test_drifter"):
    """A robot behaviour without sensors (registered here; it never runs)."""


behaviours.register(behaviours.BehaviourSpec(name="test_drifter", params=Drifter, factory=lambda agent, s: None, kinds=("robot",), body="holonomic"))


def test_holonomic_bodies_execute_their_velocity_and_face_their_motion():
    s = scenario(robots=(scn.Robot(id="h", pose=(0.0, 0.0, 0.0), localize=False, behaviour=Drifter()),))
    world = World(s)
    for _ in range(5):
        step(world, {"h": (0.0, 0.2)})
    np.testing.assert_allclose(world.poses[world.index["h"]], [0.0, 5 * 0.2 * s.dt, math.pi / 2], atol=1e-12)
    step(world, {"h": None})  # standing still keeps the heading
    np.testing.assert_allclose(world.poses[world.index["h"]], [0.0, 0.1, math.pi / 2], atol=1e-12)


def test_agents_join_and_leave_between_ticks_and_the_links_follow():
    s = scenario(radio=scn.Radio(range=0.6, loss=scn.GilbertElliott(p_gb=0.2, p_bg=0.3)))
    world = World(s)
    assert sorted(world.hearers("b1")) == ["r1"]  # b2 and b3 are over 0.6 m from b1
    step(world, {})
    world.add(scn.agent("beacon", {"id": "b4", "position": [0.5, 0.3]}), "beacon")
    world.update_links()
    assert world.ids == ["b1", "b2", "b3", "r1", "b4"] and world.agents["b4"].joined == 1
    assert sorted(world.hearers("b4")) == ["b1", "b2", "r1"]
    assert "b4" in world.table["b1"] and world.agents["b4"].body == "static"
    world.remove("b1")
    world.update_links()
    assert world.ids == ["b2", "b3", "r1", "b4"] and "b1" not in world.table["b4"]
    assert [b.beacon for b in world.sense(0, ["r1"])[0].bearings] == ["b2", "b3", "b4"]
    # a beacon with a bearing sensor does not see itself
    assert world.sense(0, ["r1"])[0].bearings[0].angle == pytest.approx(math.pi / 2)


def test_truth_is_one_batch_of_the_moving_bodies_and_the_new_static_ones():
    s = scenario()
    world = World(s)
    step(world, {"r1": wheels(0.5, 0.0, s.robots[0])})
    batch = world.truth(7, first={"b2"})
    assert (batch.sim_ns, batch.tick) == (7, 1)
    assert list(batch.poses) == ["b2", "r1"]  # id order; b1, b3 are static and not new
    assert batch.poses["r1"] == tuple(float(c) for c in world.poses[world.index["r1"]])
    assert batch.poses["b2"] == (0.0, 0.5, 0.0)
    assert list(world.truth(7).poses) == ["r1"]
