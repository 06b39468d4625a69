"""Designer beacons on the in-process runtime: the whole protocol over each kind of radio.

Every run is checked from its recording alone (``recordings.deployment``): each design
re-computed from the beliefs its designer recorded, each agreement against both designers'
candidates, each placement against both designers' decided value — bit for bit — and the
geometry: the network covers the mission and no two beacons stand closer than the exclusion
radius their claims kept (the repair's floor at worst).
"""

from __future__ import annotations

import itertools
import math
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from beaconswarm.agents import scenario as sc
from beaconswarm.agents.deployment import params as P
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings import reader
from beaconswarm.recordings.deployment import section

PLUGIN = Path(__file__).parents[2] / "plugins" / "mortal_designer.py"

#: A 0.7 m square around the thesis's anchor triangle (d_max = 0.25 m): ~20 beacons, seconds to run.
SMALL = """
name = "small"
seed = {seed}
dt = 0.1
duration = 90.0
mission = [[0.0, 0.0], [0.7, 0.0], [0.7, 0.7], [0.0, 0.7]]
{plugins}
[[beacons]]
id = "a"
position = [0.225, 0.2778312163512968]
variance = 0.0001
{behaviour_a}
[[beacons]]
id = "b"
position = [0.475, 0.2778312163512968]
variance = 0.0001
[[beacons]]
id = "c"
position = [0.35, 0.4943375672974064]
variance = 0.0001

[radio]
{radio}

[deployment]
per_side = 50
"""

RADIOS = {
    "lossless": "",
    "bernoulli50": '[radio.loss]\nmodel = "bernoulli"\np = 0.5',
    "bursts": '[radio.loss]\nmodel = "gilbert_elliott"\np_gb = 0.1\np_bg = 0.3\nloss_good = 0.05\nloss_bad = 0.95',
    # b and everything it places are cut off from a and c for the first 8 s
    "partition": '[[radio.partitions]]\nstart = 0.0\nend = 8.0\ngroups = [["a", "c"]]',
}


def run(tmp: Path, radio: str, seed: int = 1, behaviour_a: str = "", plugins: str = "") -> Path:
    path = tmp / "small.toml"
    path.write_text(SMALL.format(seed=seed, radio=radio, behaviour_a=behaviour_a, plugins=plugins))
    result = execute_inproc(sc.load(path), tmp / "small.mcap")
    assert result.stopped == "completed"
    return Path(result.path)


def events(path: Path) -> list:
    return [d.message for d in reader.messages(path) if d.key.split("/")[2] == "event"]


def claim_separations(evs) -> dict[str, float]:
    """The exclusion radius each placed beacon's claim kept (anchors: none)."""
    claims = {e.data["key"]: e.data["separation"] for e in evs if e.kind == "claim"}
    return {e.data["beacon"]: claims[e.data["key"]] for e in evs if e.kind == "placed"}


def true_positions(path: Path) -> dict[str, np.ndarray]:
    s = sc.loads(reader.attachments(path)["scenario.toml"])
    out = {b.id: np.asarray(b.position) for b in s.beacons}
    for d in reader.messages(path):
        if d.key.split("/")[2] == "join":
            out[d.message.id] = np.asarray(d.message.pose[:2])
    return out


@pytest.fixture(scope="module", params=sorted(RADIOS))
def recording(request, tmp_path_factory) -> tuple[str, Path]:
    return request.param, run(tmp_path_factory.mktemp(request.param), RADIOS[request.param])


def test_every_design_agreement_and_placement_reverifies_bit_for_bit(recording):
    _, path = recording
    d = section(path)
    v = d["verified"]
    assert v["mismatches"] == []
    assert v["designs"] >= 2 * d["placed"] and v["decisions"] >= 2 * d["placed"] and v["placements"] == d["placed"]
    assert d["disagreements"] == 0 and d["agreements"] >= d["placed"] > 10


def test_the_network_covers_the_mission_and_keeps_its_separations(recording):
    name, path = recording
    d = section(path)
    # every sample point sees a usable triplet (a lone point may miss it on a hard radio)
    assert d["covered"] >= (1.0 if name in ("lossless", "bernoulli50") else 0.999), name
    positions = true_positions(path)
    kept = claim_separations(events(path))
    floor = P.REPAIR_FLOOR * P.SEPARATION
    for (i, p), (j, q) in itertools.combinations(sorted(positions.items()), 2):
        gap = float(np.linalg.norm(p - q))
        # the later of two beacons kept its own claim's radius from the earlier one (up to the
        # floating-point slack of the design lattice)
        need = min(kept.get(i, math.inf), kept.get(j, math.inf))
        if need < math.inf:  # (two anchors: the scenario's own geometry)
            assert gap >= need * (1 - 1e-9) and gap >= floor, (name, i, j, gap, need)
    assert d["min_distance"] >= floor
    assert d["verified"]["separations_violated"] == 0  # the same, from the agreed points alone


def test_placed_beacons_are_new_agents_of_their_leader_at_the_agreed_point(recording):
    _, path = recording
    evs = events(path)
    placed = {e.data["beacon"]: e for e in evs if e.kind == "placed"}
    joins = {d.message.id: d.message for d in reader.messages(path) if d.key.split("/")[2] == "join"}
    assert set(placed) == set(joins)
    for beacon, e in placed.items():
        j = joins[beacon]
        assert j.parent == e.agent == e.data["designers"][0] and j.behaviour == "designer"
        assert list(j.pose[:2]) == e.data["position"]
        assert j.spec["behaviour"]["claim"] == e.data["key"]


def test_the_radio_really_lost_what_it_says(recording):
    name, path = recording
    dropped = Counter()
    delivered = 0
    for d in reader.messages(path):
        if d.key.split("/")[2] == "channel":
            delivered += len(d.message.delivered)
            dropped.update(reason for _s, _q, reason in d.message.dropped)
    decided = delivered + sum(dropped.values())
    if name == "lossless":
        assert dropped["loss"] == 0 and dropped["partition"] == 0
    elif name == "bernoulli50":
        assert abs(dropped["loss"] / decided - 0.5) < 0.03
    elif name == "bursts":
        # a quarter of the time a link is bad (p_gb / (p_gb + p_bg)) and loses 95 %, else 5 %
        assert dropped["burst"] > 2 * dropped["loss"] > 0
        assert 0.15 < (dropped["burst"] + dropped["loss"]) / decided < 0.45
    elif name == "partition":
        assert dropped["partition"] > 0


def test_concurrent_designs_are_resolved_by_claims(tmp_path):
    """With many pairs designing at once, some claims are refused or yield; each withdrawal
    is recorded with its reason, and none leaves a beacon behind."""
    path = run(tmp_path, RADIOS["bernoulli50"], seed=4)
    evs = events(path)
    withdrawn = [e for e in evs if e.kind == "withdrawn"]
    placed_keys = {e.data["key"] for e in evs if e.kind == "placed"}
    assert withdrawn, "expected at least one contested claim"
    for e in withdrawn:
        assert e.data["reason"] and e.data["key"] not in placed_keys


def test_a_designer_that_dies_mid_agreement_leaves_no_half_agreed_beacon(tmp_path):
    """Anchor a (the lowest id: it leads its tasks) dies right after starting an agreement: the
    run is the same as an undisturbed one up to then, so that moment is found in the latter."""
    (tmp_path / "whole").mkdir()
    whole = events(run(tmp_path / "whole", RADIOS["bernoulli50"], seed=2))
    t_die = min(e.tick for e in whole if e.kind == "design" and e.agent == "a" and e.tick >= 30 and e.data["candidate"])
    shutil.copy(PLUGIN, tmp_path / "mortal_designer.py")
    path = run(tmp_path, RADIOS["bernoulli50"], seed=2, plugins='plugins = ["mortal_designer"]',
               behaviour_a=f'behaviour = {{kind = "mortal_designer", leave_at = {t_die}}}')
    evs = events(path)
    left = [d.message for d in reader.messages(path) if d.key.split("/")[2] == "leave"]
    assert [(m.id, m.tick) for m in left] == [("a", t_die)]
    dying = {e.data["task"] for e in evs if e.kind == "design" and e.agent == "a" and e.tick == t_die and e.data["candidate"]}
    assert dying
    # no beacon was ever placed for those tasks; every partner that had started agreeing
    # recorded the task as dropped, its leader silent
    assert not [e for e in evs if e.kind == "placed" and e.data["task"] in dying]
    started = {e.data["task"] for e in evs if e.kind == "design" and e.data["task"] in dying and e.agent != "a"}
    dropped = {e.data["task"]: e.data["reason"] for e in evs if e.kind == "dropped" and e.agent != "a"}
    assert started, "the partner should have answered a's last offer"
    assert all("leader a silent" in dropped.get(t, "") for t in started), (started, dropped)
    # the rest of the network grows on, and the recording still verifies
    d = section(path)
    assert d["placed"] > sum(1 for e in whole if e.kind == "placed" and e.tick < t_die)
    assert d["verified"]["mismatches"] == []


def test_same_scenario_and_seed_give_the_same_recording(tmp_path):
    from beaconswarm.recordings.digest import digest

    paths = []
    for n in (1, 2):
        (tmp_path / str(n)).mkdir()
        paths.append(run(tmp_path / str(n), RADIOS["bursts"], seed=3))
    assert digest(paths[0]) == digest(paths[1])


CORRIDOR = """
name = "corridor"
seed = 3
dt = 0.1
duration = 120.0
mission = [[0.0, 0.0], [1.2, 0.0], [1.2, 0.3], [0.0, 0.3]]
[[beacons]]
id = "a"
position = [0.05, 0.04174682452694517]
variance = 0.01
[[beacons]]
id = "b"
position = [0.3, 0.04174682452694517]
variance = 0.01
[[beacons]]
id = "c"
position = [0.175, 0.2582531754730548]
variance = 0.01
[radio.loss]
model = "bernoulli"
p = 0.2
[deployment]
per_side = 60
refine = {refine}
"""


def test_refinement_halves_the_hop_by_hop_error_on_a_corridor(tmp_path):
    """Over the radio, with the beacons' own noisy bearings: the believed-vs-true RMS error of
    the beacons with and without cooperative refinement (agents.deployment.refine)."""
    results = {}
    for refine in ("false", "true"):
        folder = tmp_path / refine
        folder.mkdir()
        path = folder / "corridor.toml"
        path.write_text(CORRIDOR.format(refine=refine))
        results[refine] = section(Path(execute_inproc(sc.load(path), folder / "c.mcap").path))
    plain, refined = results["false"], results["true"]
    assert refined["verified"]["mismatches"] == [] and plain["verified"]["mismatches"] == []
    assert refined["beacon_rms_error"] <= 0.5 * plain["beacon_rms_error"], (plain["beacon_rms_error"], refined["beacon_rms_error"])
    assert refined["covered"] >= plain["covered"]
