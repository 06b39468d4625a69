"""The quadrotor as a body the world moves and a robot that flies it (Sec. 3.5.3): the world's
``quadrotor`` body is the model's step exactly, its odometry has the configured noise, and a
``quadrotor_follower`` localizes over the radio better than its own dead reckoning."""

from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from beaconswarm.agents import scenario as sc
from beaconswarm.agents.localization import quadrotor
from beaconswarm.agents.world import World
from beaconswarm.bus import keys, messages
from beaconswarm.launcher import testing
from beaconswarm.recordings import reader

QUAD = """
name = "quad"
seed = 5
dt = 0.1
duration = {duration}
mission = [[0, 0], [1, 0], [1, 1], [0, 1]]

[[beacons]]
id = "b1"
position = [0.65, 0.7598076211353316]
variance = 0.0001
[[beacons]]
id = "b2"
position = [0.65, 0.2401923788646684]
variance = 0.0001
[[beacons]]
id = "b3"
position = [0.2, 0.5]
variance = 0.0001

[[robots]]
id = "q1"
pose = [0.1, 0.1, 0.0]
behaviour = {{kind = "quadrotor_follower"}}
{extra}
[robots.path]
kind = "waypoints"
points = [[0.9, 0.1], [0.9, 0.9], [0.1, 0.9], [0.1, 0.1]]
speed = 0.2
loop = true

[localization]
trigger = 0.01
"""


def quad(duration: float = 20.0, extra: str = "") -> sc.Scenario:
    return sc.loads(QUAD.format(duration=duration, extra=extra), source="quad.toml")


def test_the_world_flies_a_quadrotor_by_the_models_step():
    w = World(quad())
    u = np.array([0.05, -0.08, 0.3])
    w.actuate({"q1": tuple(u)})
    state = np.array([0.1, 0.1, 0.0, 0.0, 0.0])
    for _ in range(25):
        w.advance()
        state = quadrotor.step(state, u, 0.1)
        i = w.index["q1"]
        assert np.array_equal(w.poses[i], state[:3]) and np.array_equal(w.velocity[i], state[3:])
        assert np.array_equal(w.executed[i], u)  # no motion noise: flown as commanded


def test_quadrotor_odometry_has_the_configured_noise():
    s = quad(extra="tilt_noise = 0.0004\nyaw_rate_noise = 0.0009")
    w = World(s)
    u = np.array([0.02, 0.01, 0.1])
    w.actuate({"q1": tuple(u)})
    errors = []
    for _ in range(3000):
        w.advance()
        (reading,) = w.sense(0, ["q1"])
        errors.append(np.array(reading.odometry) - u)
    e = np.array(errors)
    n = len(e)
    # sample variances against the configured ones: 99.9 % chi-square band, ~ +-8 % at n = 3000
    for column, var in ((0, 4e-4), (1, 4e-4), (2, 9e-4)):
        assert abs(e[:, column].var() / var - 1.0) < 3.3 * math.sqrt(2.0 / n)
    assert abs(np.corrcoef(e[:, 0], e[:, 1])[0, 1]) < 0.07


def test_a_quadrotor_follower_needs_a_quadrotor_body():
    with pytest.raises(sc.ScenarioError, match=r'robots\[0\]\.body: .*needs body = "quadrotor", got \'unicycle\''):
        quad(extra='body = "unicycle"')


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("quad") / "quad.mcap"
    view = testing.run(quad(duration=25.0), out)
    assert view.result.stopped == "completed"
    return out


def _series(path: Path):
    truth, estimate, odometry = {}, {}, {}
    for r in reader.records(path):
        kind = keys.split(r.key)[1]
        if kind == keys.TRUTHS:
            m = msgspec.json.decode(r.data, type=messages.Truths)
            if "q1" in m.poses:
                truth[m.tick] = m.poses["q1"]
        elif kind == keys.DONE:
            m = msgspec.json.decode(r.data, type=messages.Done)
            if m.agent == "q1" and m.state is not None:
                estimate[m.tick] = m.state.pose
        elif kind == keys.SENSE:
            m = msgspec.json.decode(r.data, type=messages.Sense)
            if m.agent == "q1" and m.odometry is not None:
                odometry[m.tick] = m.odometry
    return truth, estimate, odometry


def test_a_quadrotor_localizes_over_the_radio_better_than_its_dead_reckoning_and_flies_its_square(flight):
    truth, estimate, odometry = _series(flight)
    ticks = sorted(set(truth) & set(estimate))
    assert len(ticks) >= 240
    # dead reckoning: the measured inputs of every tick integrated from the known start (what the
    # filter predicts with, without the fixes); the reading at tick k is the input flown into k
    state = np.array([0.1, 0.1, 0.0, 0.0, 0.0])
    dead = {0: state[:3]}
    for k in range(1, max(ticks) + 1):
        state = quadrotor.step(state, np.array(odometry[k]), 0.1)
        dead[k] = state[:3]
    err = lambda est: np.sqrt(np.mean([(est[k][0] - truth[k][0]) ** 2 + (est[k][1] - truth[k][1]) ** 2 for k in ticks]))  # noqa: E731
    ekf, dr = err(estimate), err(dead)
    assert ekf < 0.05 and ekf < dr / 2, (ekf, dr)
    # it really flies the square: within 0.1 m of every corner at some tick
    path = np.array([truth[k][:2] for k in ticks])
    for corner in ((0.9, 0.1), (0.9, 0.9), (0.1, 0.9)):
        assert np.min(np.hypot(*(path - corner).T)) < 0.1, corner
