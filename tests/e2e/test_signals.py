"""Stopping a run from outside: SIGTERM is an orderly stop; a killed recorder's file is recoverable."""

import os
import signal
import time
from pathlib import Path

from beaconswarm.recordings import reader


def wait_for(predicate, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError("timed out")


def holder_of(path: Path, sid: int, swarm) -> int | None:
    """The pid (in session ``sid``) that has ``path`` open for writing: the recorder."""
    for pid in swarm.processes(sid):
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                if os.readlink(f"/proc/{pid}/fd/{fd}") == str(path):
                    return pid
        except OSError:
            continue
    return None


def test_sigterm_mid_run_stops_everything_and_finishes_the_file(swarm, small_scenario, tmp_path):
    out = tmp_path / "stopped.mcap"
    process = swarm.start("run", str(small_scenario), "--duration", "60", "--realtime", "--out", str(out))
    try:
        wait_for(lambda: holder_of(out, process.pid, swarm))
        time.sleep(3.0)  # some ticks, in real time
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert "Traceback" not in err
    assert swarm.wait_no_processes(process.pid) == []
    ticks = {m.tick for key, _, _, m in reader.messages(out) if key.endswith("/clock")}
    assert 5 < len(ticks) < 600
    stats = [m for key, _, _, m in reader.messages(out) if "/stats/" in key]
    assert {m.process for m in stats} >= {"world", "launcher", "r1", "b1"}


def test_sigkill_of_the_recorder_then_recover(swarm, small_scenario, tmp_path):
    out = tmp_path / "killed.mcap"
    process = swarm.start("run", str(small_scenario), "--duration", "4", "--realtime", "--out", str(out))
    try:
        recorder = wait_for(lambda: holder_of(out, process.pid, swarm))
        time.sleep(2.0)
        os.kill(recorder, signal.SIGKILL)
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert "recorder crashed" in err
    assert swarm.wait_no_processes(process.pid) == []
    fixed = tmp_path / "fixed.mcap"
    result = swarm.run("recover", str(out), "-o", str(fixed))
    assert result.returncode == 0, result.stderr
    keys = [record.key for record in reader.records(fixed)]
    assert any(k.endswith("/clock") for k in keys) and any("/hello/" in k for k in keys)
