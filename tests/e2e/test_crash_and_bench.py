"""A crashed agent is reported and recorded while the run goes on; the swarm and floor benches smoke-run."""

import json
import os
import signal
import threading
import time

from beaconswarm.launcher import runner
from beaconswarm.launcher.lab.bench import floor as bench_floor
from beaconswarm.launcher.lab.bench import swarm as bench_swarm
from beaconswarm.agents import scenario as scn
from beaconswarm.recordings import reader


def test_killed_robot_is_reported_recorded_and_the_run_completes(small_scenario, tmp_path, capfd):
    s = scn.with_overrides(scn.load(small_scenario), duration=2.0)
    out = tmp_path / "crash.mcap"

    def kill_r1_soon(pids):
        threading.Timer(0.5, os.kill, (pids["r1"], signal.SIGKILL)).start()

    result = runner.execute(s, out, realtime=True, on_started=kill_r1_soon)
    assert result.stopped == "completed" and result.completed_ticks == scn.n_ticks(s)
    assert result.failures == [("r1", -signal.SIGKILL)]
    assert "r1 crashed (killed by signal 9)" in capfd.readouterr().err
    control = [m for key, _, _, m in reader.messages(out) if "/control/" in key]
    assert {(m.verb, m.process) for m in control} >= {("crashed", "r1"), ("exited", "r1"), ("stop", "")}
    time.sleep(0.5)
    for pid in result.pids.values():  # every child of the run is gone
        assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split()[2] == "Z"
    # ... and so are the run's private files: the stored scenario every process read, the observer config.
    assert not runner.run_file(result.run, ".scenario.pickle").exists()
    assert not runner.credentials_path(result.run).exists()


def test_bench_swarm_quick_measures_what_it_reports():
    result = bench_swarm.run(quick=True)
    assert result["stopped"] == "completed" and result["failures"] == 0 and result["dropped"] == []
    assert result["ticks"] == 20 and result["rtf"] > 0
    assert result["pss_agent_mib_mean"] > 1
    assert result["control_published"] == result["control_recorded"] > 0
    assert result["recorder"]["lost"] == 0
    # The second half's window: ticks 10 to 20 announced, every role of the run seen working.
    steady = result["steady"]
    assert steady["from_tick"] == 10 and steady["ticks"] == 10 and steady["rtf"] > 0
    assert {"launcher_and_router", "world", "recorder", "robots", "beacons"} <= set(steady["cpu_ms_per_tick"])
    assert steady["cpu_ms_per_tick"]["world"] > 0 and steady["cpu_us_per_robot_tick"] > 0
    table = bench_swarm.format_table(result)
    assert "real-time factor" in table and "CPU ms per tick by role" in table and "recorder msgs/s vs bare subscriber" in table
    json.dumps(result)  # --json prints it


def test_bench_floor_quick_answers_every_tick_and_the_sink_hears_all():
    result = bench_floor.run(quick=True, active=8)
    for mode in ("callback", "hop"):
        r = result[mode]
        # Every tick waited for the 8 active agents' answers (4 more processes idle); the sink heard
        # each clock, each answer and the two stops, nothing from the idle ones.
        assert r["agents"] == 12 and r["active"] == 8 and r["ticks"] == 20
        assert r["sink_messages"] == r["published"] == 20 * (8 + 1) + 2
        assert r["rtf"] == r["ticks_per_s"] * bench_floor.DT_S > 0
        assert r["cpu_us_per_agent_tick"]["agents"] > 0
    assert "answering from the main thread: real-time factor" in bench_floor.format_table(result)
    json.dumps(result)
