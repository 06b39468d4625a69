"""Localization over the bus equals the library's EKF run offline on the same inputs.

The inputs are what the recording says each robot received: its sense readings (odometry and
bearings) and the beacon replies the channel delivered to it, at their deliver ticks.
"""

import collections

import numpy as np

from beaconswarm.agents import localization as loc
from beaconswarm.agents.behaviours.path_follower import INITIAL_VARIANCE
from beaconswarm.bus.messages import PositionReply
from beaconswarm.agents import scenario as scn
from beaconswarm.recordings import reader


def offline_estimates(s, robot, senses, replies):
    """The library EKF + ToTal on one robot's recorded inputs: poses (T, 3) and update flags."""
    ekf = loc.IntermittentEKF(np.array(robot.pose), INITIAL_VARIANCE * np.eye(3), np.diag([robot.speed_noise, robot.turn_noise]))
    known = {}
    poses, updates = [], []
    for tick in sorted(senses):
        for beacon, position, variance in replies.get(tick, []):
            known[beacon] = (position, variance)
        sense = senses[tick]
        if sense.odometry is not None:
            ekf.predict(*sense.odometry, s.dt)
        updated = False
        if loc.covariance_trigger(ekf.P, s.localization.trigger):
            seen = [b for b in sense.bearings if b.beacon in known]
            if len(seen) >= 3:
                fix = loc.localize(
                    np.array([known[b.beacon][0] for b in seen]),
                    np.array([b.angle for b in seen]),
                    np.array([known[b.beacon][1] for b in seen]),
                    s.sensors.bearing_var,
                    method=s.localization.method,
                )
                if fix.valid and np.all(np.isfinite(fix.covariance)):
                    updated = bool(ekf.update(fix.pose, fix.covariance))
        poses.append(np.array(ekf.x, dtype=float))
        updates.append(updated)
    return np.array(poses), updates


def test_bus_localization_matches_the_library_ekf(small_run, small_scenario):
    s = scn.load(small_scenario)
    senses, states, truth = collections.defaultdict(dict), collections.defaultdict(dict), collections.defaultdict(dict)
    radio, reports = {}, []
    for key, _, _, m in reader.messages(small_run):
        kind = key.split("/")[2]
        if kind == "sense":
            senses[m.agent][m.tick] = m
        elif kind == "done" and m.state is not None and m.state.kind == "robot":
            states[m.agent][m.tick] = m.state
        elif kind == "truths":
            for t in m.each():
                truth[t.id][t.tick] = np.array(t.pose)
        elif kind == "radio":
            radio[(m.src, m.seq)] = m
        elif kind == "channel":
            reports.append(m)
    for robot in s.robots:
        replies = collections.defaultdict(list)
        for report in (r for r in reports if r.receiver == robot.id):
            for src, seq, _, at in report.delivered:
                body = radio[(src, seq)].body
                if isinstance(body, PositionReply):
                    replies[at].append((src, body.position, body.variance))
        poses, updates = offline_estimates(s, robot, senses[robot.id], replies)
        ticks = sorted(senses[robot.id])
        bus_poses = np.array([states[robot.id][t].pose for t in ticks])
        np.testing.assert_allclose(bus_poses, poses, atol=1e-9)
        assert [states[robot.id][t].updated for t in ticks] == updates
        assert sum(updates) > 0  # the robot did localize over the radio
        true = np.array([truth[robot.id][t] for t in ticks])
        rmse_bus = np.sqrt(np.mean(np.sum((bus_poses[:, :2] - true[:, :2]) ** 2, axis=1)))
        rmse_lib = np.sqrt(np.mean(np.sum((poses[:, :2] - true[:, :2]) ** 2, axis=1)))
        assert abs(rmse_bus - rmse_lib) < 1e-9
        assert rmse_bus < 0.1  # and it localizes: well inside the unit-square mission
