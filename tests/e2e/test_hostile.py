"""A hostile user on the host against real runs: a router with authentication and the ACL on.

Every case of issue 11 that needs a whole run: a rogue client (none of the run's credentials,
or the observer's read-only ones) neither stops, steers nor stalls a run, which then records
exactly what it records alone; two runs of one scenario on one router stay apart; a SIGKILL of
the launcher leaves no process behind and a finished file; a stalled agent or a dead recorder
makes the exit code nonzero.
"""

from __future__ import annotations

import os
import re
import signal
import threading
import time
from pathlib import Path

import pytest
import zenoh

from beaconswarm.bus import codec, keys, messages, session
from beaconswarm.recordings import digest, reader


def _observer_config(process, lines: list[str], timeout: float = 60.0) -> Path:
    """Read the run's stderr until it names the observer's config (keeping every line)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if not line:
            break
        lines.append(line)
        found = re.search(r"observer config: (\S+)", line)
        if found:
            return Path(found.group(1))
    raise AssertionError("the run never printed its observer config:\n" + "".join(lines))


def _drain(process, lines: list[str]) -> threading.Thread:
    """Keep reading stderr (a full pipe would block the launcher)."""
    reader_thread = threading.Thread(target=lambda: lines.extend(iter(process.stderr.readline, "")), daemon=True)
    reader_thread.start()
    return reader_thread


def _writes(pid: int, path: Path) -> bool:
    try:
        return any(os.readlink(f"/proc/{pid}/fd/{fd}") == str(path) for fd in os.listdir(f"/proc/{pid}/fd"))
    except OSError:  # gone meanwhile
        return False


def _forgeries(run: str, tick: int) -> list[tuple[str, bytes]]:
    """Messages that, let through, would stop, steer or stall the small scenario's run."""
    k = lambda kind, name=None: keys.key(run, kind, name)  # noqa: E731
    e = codec.encode
    return [
        (k(keys.CONTROL, "stop"), e(messages.Control(sim_ns=0, verb="stop"))),
        (k(keys.CONTROL, "end"), e(messages.Control(sim_ns=0, verb="end", process="world"))),
        (k(keys.DONE, "r1"), e(messages.Done(sim_ns=0, tick=tick, agent="r1", actuation=(9.0, -9.0)))),
        (k(keys.DONE, "b1"), e(messages.Done(sim_ns=0, tick=tick, agent="b1", sent=[(10_000, "*")]))),
        (k(keys.HELLO, "zz"), b"garbage"),
        (k(keys.STATS, "world"), e(messages.Stats(sim_ns=0, process="world", published={}))),
        (k(keys.CLOCK), e(messages.Tick(sim_ns=0, tick=tick + 50, expected=[], rows=[], final=True))),
        (keys.radio(run, "b1", "r1"), b'{"sim_ns":0,"src":"b1","seq":0,"tick":1,"dst":"r1","body":{}}'),
    ]


def test_rogue_clients_neither_read_stop_steer_nor_stall_a_run(swarm, small_scenario, small_run, tmp_path):
    out = tmp_path / "attacked.mcap"
    process = swarm.start("run", str(small_scenario), "--realtime", "--out", str(out))
    lines: list[str] = []
    try:
        config = _observer_config(process, lines)
        assert config.stat().st_mode & 0o777 == 0o600
        run = config.name.removesuffix(".json5")
        endpoint = re.search(r"router (\S+) \(authentication", "".join(lines)).group(1)
        drained = _drain(process, lines)
        # No credentials: no connection at all (so nothing read, nothing written).
        anonymous = session.config(mode="client", connect=endpoint)
        anonymous.insert_json5("connect/timeout_ms", "1500")
        with pytest.raises(zenoh.ZError):
            zenoh.open(anonymous)
        # The observer's credentials: it reads the run, and every write it tries is denied.
        seen: list[str] = []
        with zenoh.open(zenoh.Config.from_file(str(config))) as observer:
            observer.declare_subscriber(keys.wildcard(run), lambda s: seen.append(str(s.key_expr)))
            deadline = time.monotonic() + 30
            while not any(k.endswith("/clock") for k in seen) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert any(k.endswith("/truths") for k in seen), "the observer reads ground truth"
            for tick in range(2, 12):
                for key, payload in _forgeries(run, tick):
                    observer.put(key, payload)
                time.sleep(0.05)
        process.wait(timeout=120)
        drained.join(10)
    finally:
        if process.poll() is None:
            process.kill()
    err = "".join(lines)
    assert process.returncode == 0, err
    assert swarm.wait_no_processes(process.pid) == []
    assert digest.digest(out) == digest.digest(small_run)  # as if nobody had been there
    assert not config.exists(), "the observer's credentials outlive the run"
    summary = reader.metadata(out)["recorder"]
    assert summary["complete"] == "true" and summary["stopped_by"] == "control/stop"


def test_no_secret_reaches_the_recording_the_logs_or_argv(swarm, small_scenario, tmp_path):
    out = tmp_path / "secret.mcap"
    process = swarm.start("run", str(small_scenario), "--realtime", "--out", str(out))
    lines: list[str] = []
    try:
        config = _observer_config(process, lines)
        import json

        password = json.loads(config.read_text())["transport"]["auth"]["usrpwd"]["password"]
        deadline = time.monotonic() + 60
        while len(swarm.processes(process.pid)) < 10 and time.monotonic() < deadline:  # + recorder, world, 5 agents
            time.sleep(0.05)
        cmdlines = []
        for pid in swarm.processes(process.pid):
            try:
                cmdlines.append(Path(f"/proc/{pid}/cmdline").read_bytes() + Path(f"/proc/{pid}/environ").read_bytes())
            except OSError:
                continue
        drained = _drain(process, lines)
        process.wait(timeout=120)
        drained.join(10)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, "".join(lines)
    assert len(cmdlines) >= 10
    assert all(password.encode() not in c for c in cmdlines)
    assert password not in "".join(lines) + process.stdout.read()
    assert password.encode() not in out.read_bytes()


def test_two_runs_of_one_scenario_on_one_router_stay_apart(swarm, small_scenario, small_run, tmp_path):
    with session.router() as endpoint:
        a = swarm.start("run", str(small_scenario), "--connect", endpoint, "--out", str(tmp_path / "a.mcap"))
        b = swarm.start("run", str(small_scenario), "--connect", endpoint, "--out", str(tmp_path / "b.mcap"))
        for process in (a, b):
            _, err = process.communicate(timeout=180)
            assert process.returncode == 0, err
    solo = digest.digest(small_run)
    assert digest.digest(tmp_path / "a.mcap") == solo and digest.digest(tmp_path / "b.mcap") == solo
    runs = {reader.metadata(tmp_path / n)["run"]["run"] for n in ("a.mcap", "b.mcap")}
    assert len(runs) == 2  # the nonce keeps their key spaces apart


def test_sigkill_of_the_launcher_leaves_no_process_and_a_finished_file(swarm, small_scenario, tmp_path):
    out = tmp_path / "orphaned.mcap"
    process = swarm.start("run", str(small_scenario), "--duration", "60", "--realtime", "--out", str(out))
    lines: list[str] = []
    config: Path | None = None
    try:
        config = _observer_config(process, lines)
        _drain(process, lines)
        deadline = time.monotonic() + 60
        while len(swarm.processes(process.pid)) < 8 and time.monotonic() < deadline:  # launcher, forkserver, tracker, 5 agents...
            time.sleep(0.1)
        time.sleep(2.0)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
        time.sleep(5.0)
        left = swarm.processes(process.pid)
    finally:
        if process.poll() is None:
            process.kill()
        for pid in swarm.processes(process.pid):
            os.kill(pid, signal.SIGKILL)
        if config is not None:  # a killed launcher cannot remove its credentials file (its router died with it)
            config.unlink(missing_ok=True)
    assert left == [], f"alive 5 s after the launcher's SIGKILL: {left}"
    summary = reader.metadata(out)["recorder"]  # a seeking reader opens it: the file is finished
    assert summary["stopped_by"] == "SIGTERM"
    assert sum(1 for key, *_ in reader.messages(out) if key.endswith("/clock")) > 5


def test_a_dead_recorder_stops_the_run_with_a_nonzero_exit(swarm, small_scenario, tmp_path):
    out = tmp_path / "unrecorded.mcap"
    process = swarm.start("run", str(small_scenario), "--duration", "60", "--realtime", "--out", str(out))
    lines: list[str] = []
    try:
        _observer_config(process, lines)
        drained = _drain(process, lines)
        time.sleep(3.0)
        recorder = [pid for pid in swarm.processes(process.pid) if _writes(pid, out)]
        assert len(recorder) == 1
        os.kill(recorder[0], signal.SIGKILL)
        started = time.monotonic()
        process.wait(timeout=60)
        waited = time.monotonic() - started
        drained.join(10)
    finally:
        if process.poll() is None:
            process.kill()
    err = "".join(lines)
    assert process.returncode == 1, err
    assert "the recorder died; stopping the run" in err and "recording is incomplete" in err
    assert waited < 30  # not the 57 s of simulated time left
    assert swarm.wait_no_processes(process.pid) == []


def test_an_agent_the_world_drops_as_stalled_fails_the_run(small_scenario, tmp_path):
    from beaconswarm.agents import scenario as scn
    from beaconswarm.launcher import runner

    s = scn.with_overrides(scn.load(small_scenario), duration=8.0)
    timers: list[threading.Timer] = []

    def on_started(pids: dict[str, int]) -> None:
        os.kill(pids["r1"], signal.SIGSTOP)  # alive (its token stays) but silent: a stall, not a crash
        timers.append(threading.Timer(5.0, os.kill, (pids["r1"], signal.SIGCONT)))
        timers[-1].start()

    result = runner.execute(s, tmp_path / "stalled.mcap", realtime=True, stall_s=2.0, on_started=on_started)
    for timer in timers:
        timer.join()
    assert [agent for agent, why in result.dropped] == ["r1"] and result.dropped[0][1].startswith("stalled")
    assert any("r1 was dropped: stalled" in p for p in result.problems())
    assert result.stopped == "completed" and result.access_control
