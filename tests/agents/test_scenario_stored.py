"""A scenario stored once for every process of a run: read back equal, refused when changed."""

import hashlib
import pickle

import pytest

from beaconswarm.agents import scenario as scn
from beaconswarm.agents.scenario import stored
from beaconswarm.bus import access
from beaconswarm.launcher import scenarios as shipped
from beaconswarm.launcher.scenarios import sized


def _store(s: scn.Scenario, path) -> stored.Stored:
    data, sha256 = stored.encode(s)
    access.write_private(path, data)
    return stored.Stored(str(path), sha256)


def test_a_stored_scenario_reads_back_equal_from_a_user_only_file(tmp_path):
    for s in (shipped.example("coverage"), sized.swarm_scenario(1000, 1.0)):
        ref = _store(s, tmp_path / f"{s.name}.scenario.pickle")
        assert stored.resolve(ref) == s
        assert (tmp_path / f"{s.name}.scenario.pickle").stat().st_mode & 0o777 == 0o600
        # The reference is what travels to each process: small, whatever the swarm's size.
        assert len(pickle.dumps(ref)) < 400 < len(stored.encode(s)[0])
    assert stored.resolve(s) is s  # a scenario passes as it is


def test_a_changed_or_missing_stored_scenario_is_refused_naming_the_file(tmp_path):
    s = shipped.demo()
    ref = _store(s, tmp_path / "run.scenario.pickle")
    other, _ = stored.encode(scn.with_overrides(s, duration=s.duration + 1.0))
    (tmp_path / "run.scenario.pickle").write_bytes(other)
    with pytest.raises(scn.ScenarioError, match=r"run\.scenario\.pickle: not the scenario the launcher stored"):
        stored.resolve(ref)
    not_a_scenario = pickle.dumps({"name": s.name})
    (tmp_path / "dict.pickle").write_bytes(not_a_scenario)
    with pytest.raises(scn.ScenarioError, match=r"dict\.pickle: holds a dict, not a scenario"):
        stored.resolve(stored.Stored(str(tmp_path / "dict.pickle"), hashlib.sha256(not_a_scenario).hexdigest()))
    with pytest.raises(scn.ScenarioError, match=r"gone\.pickle: the run's stored scenario cannot be read"):
        stored.resolve(stored.Stored(str(tmp_path / "gone.pickle"), ref.sha256))
