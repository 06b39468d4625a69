"""The open runtime over real processes: a plug-in behaviour from one module, agents spawned at
run time as new OS processes, and the same digest in one process and in many."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

from beaconswarm.launcher import scenarios
from beaconswarm.recordings import reader
from beaconswarm.recordings.digest import digest

TESTS = Path(__file__).parents[1]
_spec = importlib.util.spec_from_file_location("_inproc_tests", TESTS / "launcher" / "test_inproc.py")
_inproc_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_inproc_tests)


def run_both(swarm, scenario: Path, folder: Path, *options: str) -> tuple[str, str, Path]:
    """Digests of ``swarm run`` (one process per agent) and ``swarm run --inproc``."""
    multi, single = folder / "multi.mcap", folder / "single.mcap"
    for out, extra in ((multi, ()), (single, ("--inproc",))):
        result = swarm.run("run", str(scenario), "--out", str(out), *extra, *options, cwd=folder)
        assert result.returncode == 0, result.stderr
    return digest(multi), digest(single), multi


def test_a_plugin_behaviour_runs_in_real_processes_unchanged(swarm, tmp_path):
    scenario = _inproc_tests.ping_pong_scenario(tmp_path)  # the module sits beside the scenario file
    multi, single, path = run_both(swarm, scenario, tmp_path)
    assert multi == single
    hellos = {d.message.id: d.message for d in reader.messages(path) if d.key.split("/")[2] == "hello"}
    assert {hellos[a].behaviour for a in ("p1", "p2", "p3")} == {"ping_pong"}
    assert len({hellos[a].pid for a in ("p1", "p2", "p3", "world", "launcher")}) == 5  # one process each
    # the pings and pongs are the in-process run's, message for message
    assert _inproc_tests.expected_ticks(path)["p1"] == set(range(0, 31, 5)) | {2, 7, 12, 17, 22, 27}


def test_a_dropped_beacon_is_a_new_process_and_the_run_repeats(swarm, tmp_path):
    scenario = Path(scenarios.__file__).parent / "drop.toml"
    multi, single, path = run_both(swarm, scenario, tmp_path)
    assert multi == single
    again = tmp_path / "again.mcap"
    assert swarm.run("run", str(scenario), "--out", str(again)).returncode == 0
    assert digest(again) == multi
    hellos = {d.message.id: d.message for d in reader.messages(path) if d.key.split("/")[2] == "hello"}
    dropped = hellos["r1.1"]
    assert dropped.sim_ns == 2_100_000_000 and dropped.behaviour == "position_server"
    assert dropped.pid not in {h.pid for name, h in hellos.items() if name != "r1.1"}
    replies = [d for d in reader.messages(path) if d.key.split("/")[2:4] == ["radio", "r1.1"]]
    assert replies and all(d.sim_ns > 2.0e9 for d in replies)


# drop: below; deploy: whole, over processes under load against one process, in test_deployment_over_bus.py
@pytest.mark.parametrize("name", [n for n in scenarios.examples() if n not in ("drop", "deploy")])
def test_every_shipped_scenario_has_one_digest_in_one_process_and_in_many(swarm, tmp_path, name):
    scenario = Path(scenarios.__file__).parent / f"{name}.toml"
    shutil.copy(scenario, tmp_path / scenario.name)
    # The deployment and coverage scenarios run for minutes: their first 8 s hold every kind of
    # exchange (designs, agreements, claims, placements, bids; positions, map deltas, acks);
    # the coverage ones run whole in process
    # in tests/agents/behaviours/test_coverage.py and over the bus in test_coverage_over_bus.py.
    options = ("--duration", "8") if name.startswith(("deploy", "coverage", "explore")) else ()
    multi, single, _ = run_both(swarm, tmp_path / scenario.name, tmp_path, *options)
    assert multi == single
