"""Carried placement end to end on the in-process runtime: designers agree and claim, deployer
robots bid over the radio, the winner drives on its ESTIMATED pose and drops the beacon where it
REALLY is — so its localization error becomes the placement error."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import pytest

from beaconswarm.agents import scenario as sc
from beaconswarm.agents.behaviours.deployer import Deployer
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings import reader
from beaconswarm.recordings.deployment import section

SCENARIO = Path(__file__).with_name("carried_small.toml")


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("carried") / "carried.mcap"
    return Path(execute_inproc(sc.load(SCENARIO), out).path)


@pytest.fixture(scope="module")
def messages(recording) -> list:
    return list(reader.messages(recording))


def _kind(m) -> str:
    return m.key.split("/")[2]


def test_every_beacon_comes_from_one_confirmed_drop_at_the_robots_true_pose(messages):
    truth = {(t.id, t.tick): t.pose for m in messages if _kind(m) == "truths" for t in m.message.each()}
    joins = {m.message.id: m.message for m in messages if _kind(m) == "join"}
    drops = [m.message for m in messages if _kind(m) == "event" and m.message.kind == "dropped_beacon"]
    assert len(drops) >= 10
    assert Counter(d.data["key"] for d in drops).most_common(1)[0][1] == 1  # never two drops for one job
    tolerance = Deployer().tolerance
    for d in drops:
        join = joins.get(d.data["beacon"])
        if join is None:
            continue  # refused by the world (outside the mission): recorded on control/refused
        assert join.parent == d.agent
        # the world puts it where the robot really is at the drop
        assert tuple(join.pose[:2]) == tuple(truth[(d.agent, d.tick)][:2])
        # the robot drove there on its estimate
        assert math.dist(d.data["estimate"], d.data["target"]) <= tolerance
        placement_error = math.dist(join.pose[:2], d.data["target"])
        localization_error = math.dist(join.pose[:2], d.data["estimate"])
        assert abs(placement_error - localization_error) <= tolerance + 1e-12


def test_robots_never_drop_more_than_they_carry(recording, messages):
    s = sc.loads(reader.attachments(recording)["scenario.toml"])
    capacity = {d.id: d.capacity for d in s.deployment.deployers}
    dropped = Counter(m.message.agent for m in messages if _kind(m) == "event" and m.message.kind == "dropped_beacon")
    assert dropped and all(n <= capacity[r] for r, n in dropped.items())
    assert len(dropped) == 2  # both robots won jobs


def test_the_recording_verifies_and_reports_the_placement_error(recording):
    d = section(recording)
    # the claims kept their agreed points apart (the drops' truth may not: placement error)
    assert d["verified"]["mismatches"] == [] and d["disagreements"] == 0
    assert d["verified"]["separations_violated"] == 0
    assert d["placed"] >= 10
    pe = d["placement_error"]
    assert 0 < pe["mean"] <= pe["max"] < 0.1  # centimetres: the robots' localization error
