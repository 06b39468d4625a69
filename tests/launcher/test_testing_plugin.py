"""The ``beaconswarm`` pytest plugin (``launcher.testing``): active through its entry point, its
``swarm`` fixture runs a scenario (shipped name, TOML file or Scenario) and returns the recording's
view; importing it costs nothing heavy; a user's ~10-line test file passes in an inline pytest run."""

import importlib.metadata
import subprocess
import sys

import pytest

import beaconswarm.agents.scenario as scn
import beaconswarm.launcher.testing
from beaconswarm import launcher
from beaconswarm.launcher import scenarios
from beaconswarm.launcher.commands.scenarios import source
from beaconswarm.launcher.errors import UsageError
from beaconswarm.recordings.view import RunView

pytest_plugins = ["pytester"]

#: The test a user writes: the shape the README shows.
USER_TEST = '''
def test_the_demo_robots_stay_localized(swarm):
    view = swarm("demo", duration=2.0, seed=7)
    assert view.result.stopped == "completed"
    assert view.alive_at_end() == set(view.agents)
    assert view.crashes() == []
    for robot in view.robots:
        assert view.metrics[robot]["rmse"] < 0.1
        assert view.error(robot)[:, 1].max() < 0.2
'''


def test_the_plugin_is_installed_as_an_entry_point(request):
    [entry] = [e for e in importlib.metadata.entry_points(group="pytest11") if e.name == "beaconswarm"]
    assert entry.value == "beaconswarm.launcher.testing"
    assert request.config.pluginmanager.get_plugin("beaconswarm") is launcher.testing


def test_importing_the_plugin_imports_nothing_heavy():
    # bus.cpu (the numpy pin, stdlib only) is the one module below the launcher it takes
    heavy = ("numpy", "zenoh", "mcap", "msgspec", "scipy", "beaconswarm.agents", "beaconswarm.recordings")
    code = (f"import sys, beaconswarm.launcher.testing; print([m for m in sys.modules if m.startswith({heavy!r}) "
            "or m.startswith('beaconswarm.bus.') and m != 'beaconswarm.bus.cpu'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_demo_runs_in_process_and_is_viewed(swarm):
    view = swarm("demo", duration=2.0)
    assert isinstance(view, RunView)
    assert view.result.stopped == "completed" and view.result.transport == "inproc"
    assert view.result.completed_ticks == view.final_tick == 20
    assert view.robots == ["r1", "r2"] and view.alive_at_end() == set(view.agents)
    for robot in view.robots:
        assert view.metrics[robot]["rmse"] < 0.1
    assert view.scenario.duration == 2.0


def test_the_digest_follows_the_seed(swarm):
    first, again, other = (swarm("demo", duration=1.0, seed=seed) for seed in (3, 3, 4))
    assert first.path != again.path
    assert first.digest == again.digest != other.digest
    assert (first.scenario.seed, other.scenario.seed) == (3, 4)


def test_one_process_per_agent_records_what_one_process_does(swarm):
    processes = swarm("demo", duration=1.0, inproc=False)
    assert processes.result.transport == "processes" and processes.result.stopped == "completed"
    assert processes.alive_at_end() == set(processes.agents)
    assert processes.digest == swarm("demo", duration=1.0).digest


def test_a_shipped_scenario_by_name(swarm):
    view = swarm("lossy", duration=5.0)
    assert view.scenario.name == "lossy"
    assert view.beacons == scn.agent_ids(scenarios.example("lossy"), "beacon")
    assert isinstance(view.scenario.radio.loss, scn.GilbertElliott)
    assert view.dropped() and view.delivered_ratio() < 1  # a bursty radio loses some


def test_a_scenario_object_a_toml_file_and_an_out_path(swarm, tmp_path):
    s = scn.with_overrides(scenarios.demo(), seed=5)
    by_object = swarm(s, duration=1.0, out=tmp_path / "mine" / "object.mcap")
    assert by_object.path == tmp_path / "mine" / "object.mcap" and by_object.scenario.seed == 5
    toml = tmp_path / "my_demo.toml"
    toml.write_text(source("demo").replace("seed = 7", "seed = 5"))
    by_file = swarm(toml, duration=1.0)
    by_text = swarm(str(toml), duration=1.0)
    # the same scenario and seed however it is named: the same recording
    assert by_object.digest == by_file.digest == by_text.digest
    assert by_file.digest != swarm(toml, duration=1.0, seed=6).digest


def test_a_bad_scenario_is_a_clear_error(swarm, tmp_path):
    with pytest.raises(UsageError, match=r"no shipped scenario 'no_such_thing' \(shipped: .*demo"):
        swarm("no_such_thing")
    with pytest.raises(scn.ScenarioError, match="no such scenario file"):
        swarm(str(tmp_path / "missing.toml"))
    with pytest.raises(TypeError, match="got int"):
        swarm(42)


def test_faults_go_through_with_faults_only_when_given(swarm, monkeypatch):
    calls = []

    def with_faults(s, faults):
        calls.append(faults)
        return s

    # agents.scenario.with_faults is another change's: the plugin's contract is only the call.
    monkeypatch.setattr(scn, "with_faults", with_faults, raising=False)
    swarm("demo", duration=0.5)
    assert calls == []
    swarm("demo", duration=0.5, faults=iter(["kill:b2@0.2", {"kind": "kill", "agent": "b1"}]))
    assert calls == [("kill:b2@0.2", {"kind": "kill", "agent": "b1"})]


def test_a_users_test_file_passes(pytester):
    pytester.makepyfile(test_user=USER_TEST)
    result = pytester.runpytest("-p", "no:cacheprovider")
    result.assert_outcomes(passed=1)
