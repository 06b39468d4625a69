"""The robot's per-tick logic: asking for beacons, localizing, commanding its path (no process)."""

import msgspec
import numpy as np

from beaconswarm.agents import localization as loc
from beaconswarm.agents.behaviours.path_follower import REQUEST_RETRY_TICKS, RobotBehaviour
from beaconswarm.bus.messages import Bearing, PositionReply, PositionRequest, Radio, Sense
from beaconswarm.agents import paths
from beaconswarm.agents import scenario as scn

BEACONS = {"b1": (0.65, 0.7598076211353316), "b2": (0.65, 0.2401923788646684), "b3": (0.2, 0.5)}


def scenario(**robot):
    return scn.Scenario(
        name="r",
        beacons=tuple(scn.Beacon(id=k, position=v, variance=1e-4) for k, v in BEACONS.items()),
        robots=(scn.Robot(id="r1", **{"pose": (0.5, 0.5, 0.3), "speed_noise": 0.01, **robot}),),
    )


def sense(tick, pose, odometry=None, only=None):
    angles = loc.bearings_to(np.array(pose), np.array(list(BEACONS.values())))
    readings = [Bearing(b, float(a)) for b, a in zip(BEACONS, angles) if only is None or b in only]
    return Sense(sim_ns=0, tick=tick, agent="r1", odometry=odometry, bearings=readings)


def reply(beacon, seq=0):
    return Radio(sim_ns=0, src=beacon, seq=seq, tick=0, dst="r1", body=PositionReply(BEACONS[beacon], 1e-4))


def test_asks_each_unknown_beacon_then_backs_off():
    s = scenario()
    robot = RobotBehaviour(s.robots[0], s)
    pose = s.robots[0].pose
    first = robot.step(0, 0, sense(0, pose), [])
    assert first.transmit == [(b, PositionRequest(wanted=[b])) for b in ("b1", "b2", "b3")]
    assert robot.step(1, 0, sense(1, pose), [reply("b1")]).transmit == []
    # Unanswered beacons are asked again after the retry time, then after twice as long.
    asked = {t: [dst for dst, _ in out.transmit] for t in range(2, 40) if (out := robot.step(t, 0, sense(t, pose), [])).transmit}
    r = REQUEST_RETRY_TICKS
    assert asked == {r: ["b2", "b3"], 3 * r: ["b2", "b3"], 7 * r: ["b2", "b3"]}


def test_asks_only_for_as_many_beacons_as_it_misses():
    s = scenario()
    robot = RobotBehaviour(s.robots[0], s)
    out = robot.step(0, 0, sense(0, s.robots[0].pose), [reply("b1"), reply("b2")])
    assert [dst for dst, _ in out.transmit] == ["b3"]


def test_localizes_once_it_knows_three_beacons_and_its_covariance_grows():
    s = scenario()
    robot = RobotBehaviour(s.robots[0], s)
    true = np.array([0.45, 0.52, 0.25])
    replies = [reply(b, i) for i, b in enumerate(BEACONS)]
    result = robot.step(0, 0, sense(0, true), replies)
    assert result.state.known_beacons == 3 and not result.state.updated  # P0 is below the trigger
    for tick in range(1, 10):
        result = robot.step(tick, 0, sense(tick, true, odometry=(0.0, 0.0)), [])
        if result.state.updated:
            break
    assert result.state.updated
    # A noise-free fix from exact beacon positions pulls the estimate onto the truth.
    assert np.linalg.norm(np.array(result.state.pose[:2]) - true[:2]) < 0.02
    assert np.allclose(result.state.covariance, np.array(result.state.covariance).T)


def test_commands_are_the_paths_in_wheel_speeds():
    s = scenario()
    robot = RobotBehaviour(s.robots[0], s)
    r = s.robots[0]
    for tick in (0, 15):
        result = robot.step(tick, 0, sense(tick, r.pose, odometry=(0.0, 0.0) if tick else None), [])
        v, omega = loc.wheel_speeds_to_unicycle(*result.actuation, r.wheel_radius, r.axle)
        expected = paths.path_command(r, tick, s.dt, result.state.pose)
        np.testing.assert_allclose([v, omega], [expected.v, expected.omega], atol=1e-12)


def test_a_robot_that_does_not_localize_never_transmits():
    s = scenario(localize=False)
    robot = RobotBehaviour(s.robots[0], s)
    for tick in range(5):
        result = robot.step(tick, 0, sense(tick, s.robots[0].pose), [reply("b1")])
        assert result.transmit == [] and not result.state.updated


def test_same_inputs_same_outputs():
    s = scenario()
    runs = []
    for _ in range(2):
        robot = RobotBehaviour(s.robots[0], s)
        outs = []
        for tick in range(30):
            got = [reply(b, tick) for b in BEACONS] if tick == 2 else []
            outs.append(robot.step(tick, 0, sense(tick, (0.4, 0.5, 0.1), odometry=(0.1, 0.2) if tick else None), got))
        runs.append(msgspec.json.encode(outs))
    assert runs[0] == runs[1]
