"""Bearings blocked by ``sensors.occluders`` (agents.localization.occlusion) in the world's sensor
model and over a whole run."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.localization import occlusion
from beaconswarm.agents.world import World
from beaconswarm.bus import keys
from beaconswarm.launcher import scenarios
from beaconswarm.launcher.testing import run
from beaconswarm.recordings import reader

#: A wall between the demo's r2 (driving up x = 0.8) and b4 (0.9, 0.9): it hides b4 from the
#: lower part of r2's first leg, not from its top.
WALL = ((0.85, 0.3), (0.87, 0.3), (0.87, 0.85), (0.85, 0.85))


def _world_scenario(**sensors) -> scn.Scenario:
    return scn.Scenario(
        name="occ", seed=3,
        beacons=(scn.Beacon(id="b1", position=(0.5, 0.0)), scn.Beacon(id="b2", position=(0.0, 0.5)),
                 scn.Beacon(id="b3", position=(-0.5, 0.0))),
        robots=(scn.Robot(id="r1", pose=(0.0, 0.0, 0.0), speed_noise=0.0),),
        mission=((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)),
        sensors=scn.Sensors(**sensors),
    )


def test_an_occluder_hides_the_beacon_behind_it_and_leaves_the_others_and_the_noise_as_they_were():
    block = ((0.2, -0.05), (0.3, -0.05), (0.3, 0.05), (0.2, 0.05))  # between r1 at the origin and b1
    plain, walled = World(_world_scenario(bearing_var=0.001)), World(_world_scenario(bearing_var=0.001, occluders=(block,)))
    seen, hidden = plain.sense(0, ["r1"])[0].bearings, walled.sense(0, ["r1"])[0].bearings
    assert [b.beacon for b in seen] == ["b1", "b2", "b3"] and [b.beacon for b in hidden] == ["b2", "b3"]
    # Same draw of noise: the bearings still read are the very same numbers.
    assert [b for b in seen if b.beacon != "b1"] == list(hidden)
    assert plain.rng.standard_normal() == walled.rng.standard_normal()


def test_occluders_are_validated_with_the_key_that_is_wrong():
    outside = ((0.5, 0.5), (1.5, 0.5), (1.5, 0.6), (0.5, 0.6))
    with pytest.raises(scn.ScenarioError, match=r"sensors\.occluders\[0\]\[1\]: \[1\.5, 0\.5\] is outside the mission polygon"):
        scn.validate(_world_scenario(occluders=(outside,)))
    bowtie = ((0.0, 0.0), (0.2, 0.2), (0.2, 0.0), (0.0, 0.2))
    with pytest.raises(scn.ScenarioError, match=r"sensors\.occluders\[1\]"):
        scn.validate(_world_scenario(occluders=(((0.1, 0.1), (0.2, 0.1), (0.2, 0.2)), bowtie)))


def _bearings_by_tick(view, agent: str) -> dict[int, set[str]]:
    return {d.message.tick: {b.beacon for b in d.message.bearings} for d in reader.messages(view.path)
            if d.key.split("/")[2] == keys.SENSE and d.message.agent == agent}


def _truth_by_tick(view) -> dict[int, dict[str, list[float]]]:
    return {d.message.tick: d.message.poses for d in reader.messages(view.path) if d.key.split("/")[2] == keys.TRUTHS}


def test_a_robot_behind_a_wall_stops_receiving_that_beacons_bearings_in_a_run(tmp_path):
    s = scenarios.demo()
    walled = msgspec.structs.replace(s, sensors=msgspec.structs.replace(s.sensors, occluders=(WALL,)))
    plain_view = run(s, tmp_path / "plain.mcap", duration=8.0)
    view = run(walled, tmp_path / "walled.mcap", duration=8.0)
    plain, got = _bearings_by_tick(plain_view, "r2"), _bearings_by_tick(view, "r2")
    lost = sorted(t for t in got if "b4" in plain.get(t, set()) and "b4" not in got[t])
    assert len(lost) >= 10  # the lower part of its first leg
    assert all(plain[t] - got[t] <= {"b4"} for t in got)  # only b4, and only some ticks
    # At every tick the world read b4 exactly when the true sight line was free.
    truths, b4 = _truth_by_tick(view), np.asarray(s.beacons[3].position)
    pose: list[float] | None = None
    checked = 0
    for t in sorted(got):
        pose = truths.get(t, {}).get("r2", pose)
        if pose is None or "b4" not in plain.get(t, set()):
            continue
        assert ("b4" in got[t]) == bool(occlusion.visible(np.asarray(pose[:2])[None], b4[None], [WALL])[0, 0]), t
        checked += 1
    assert checked >= 40
