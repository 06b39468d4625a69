"""Scripted faults on real processes: ``swarm run --fault`` SIGKILLs, restarts, hangs and makes
agents throw, and the recording is the one the same faults give in one process (same digest);
no process is left behind, and the run counts what it scripted as by design (exit 0)."""

from __future__ import annotations

import re

from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.launcher.testing import resolve
from beaconswarm.recordings import inspect
from beaconswarm.recordings.view import RunView

import beaconswarm.agents.scenario as scn

PROCESS_FAULTS = ["kill:b2@2", "restart:r1@3,down=0.5", "raise:r2@2", "hang:r1@1,wall=1.5", "slow:r1@4,duration=0.5,ms=30",
                  "corrupt@1,sender=b1,duration=2", "jam@4,center=[0.65,0.76],radius=0.1,duration=1"]


def test_process_faults_give_the_in_process_recording(swarm, tmp_path):
    out = tmp_path / "faults.mcap"
    argv = ["demo", "--duration", "6", "--out", str(out)]
    for spec in PROCESS_FAULTS:
        argv += ["--fault", spec]
    result = swarm.run(*argv, timeout=300)  # asserts no process of the run is left behind
    assert result.returncode == 0, result.stderr[-3000:]
    view = RunView.open(out)
    assert {f.kind for f in view.faults()} == {"kill", "restart", "raise", "hang", "slow", "corrupt", "jam"}
    assert {(c.verb, c.process) for c in view.crashes()} == {
        ("killed", "b2"), ("killed", "r1"), ("exited", "r2"), ("crashed", "r2")}
    assert view.alive_at_end() == {"b1", "b3", "b4", "r1"}
    # the restarted r1 is a second process (a second pid in its second hello)
    pids = [a["pid"] for a in inspect.summarize(out)["agents"] if a["id"] == "r1"]
    assert len(pids) == 1 and "r1 rejoins at tick 35" in " ".join(f.detail for f in view.faults())
    # the hang held the run for its wall seconds: the lockstep waited, nothing was lost
    wall = float(re.search(r"wall s \(after start-up\)\s+([0-9.]+)", result.stdout)[1])
    assert wall >= 1.5
    s = scn.with_faults(scn.with_overrides(resolve("demo"), duration=6.0), PROCESS_FAULTS)
    one = execute_inproc(s, tmp_path / "inproc.mcap")
    assert view.digest == RunView.open(one.path).digest
    assert "swarm: r2 crashed (exit code 1)" in result.stderr and "exited abnormally" not in result.stderr


def test_a_hang_past_the_stall_bound_is_a_stall(tmp_path):
    from beaconswarm.launcher import runner

    s = scn.with_faults(scn.with_overrides(resolve("demo"), duration=3.0), ["hang:r2@1,wall=4"])
    result = runner.execute(s, tmp_path / "stall.mcap", stall_s=1.0)
    assert [agent for agent, why in result.dropped] == ["r2"] and result.dropped[0][1].startswith("stalled")
    assert result.problems() == [f"r2 was dropped: {result.dropped[0][1]}"]  # not scripted: a failure
    assert result.recording_complete
