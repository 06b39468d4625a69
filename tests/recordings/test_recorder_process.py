"""The recorder in its own process on a real loopback router, with real publisher processes.

Completeness: the file holds exactly what every publisher says it published, per key, also when
``control/stop`` overtakes the publishers' Stats. SIGKILL: ``recover`` gives a readable file of
decodable messages. SIGTERM (at once) and SIGINT (a stop request): a valid, complete file.
"""

import os
import signal
import threading
import time

import pytest

from beaconswarm.bus import codec, keys, messages, session as bus_session
from beaconswarm.recordings import loopback, reader
from beaconswarm.recordings.recorder import FLUSH_S, record
from beaconswarm.recordings.recover import recover

RUN = "rec-test"
CTX = loopback.context()


@pytest.fixture
def bus():
    with bus_session.router() as endpoint, bus_session.client(endpoint) as session:
        yield endpoint, session


def start_recorder(endpoint, session, path, **options):
    process = CTX.Process(target=record, kwargs=dict(connect=endpoint, run=RUN, path=path,
                                                      metadata={"scenario": "test", "seed": "5"},
                                                      attachments={"scenario.toml": b"seed = 5\n"}, **options))
    process.start()
    loopback.wait_alive(session, keys.key(RUN, keys.ALIVE, "recorder"))
    return process


def start_publishers(endpoint, names, count, seconds=0.0, malformed=0):
    go = CTX.Event()
    procs = [CTX.Process(target=loopback.publisher, args=(endpoint, RUN, name, count, seconds, go, malformed))
             for name in names]
    for p in procs:
        p.start()
    time.sleep(1.0)
    go.set()
    return procs, go  # the caller keeps ``go`` alive: Process.start() drops its args


def expected_counts(names, count, malformed):
    out = {}
    for name in names:
        out[keys.key(RUN, keys.HELLO, name)] = 1
        out[keys.key(RUN, keys.RADIO, name)] = (count + 1) // 2 + malformed
        out[keys.key(RUN, keys.STATE, name)] = count // 2
        out[keys.key(RUN, keys.STATS, name)] = 1
    return out


def join_all(procs, timeout=60):
    for p in procs:
        p.join(timeout)
    for p in procs:
        if p.is_alive():
            p.kill()
            p.join()


def file_counts(path):
    counts = {}
    for r in reader.records(path):
        counts[r.key] = counts.get(r.key, 0) + 1
    return counts


@pytest.mark.parametrize("early_stop", [False, True], ids=["stop-after-exit", "stop-overtakes-stats"])
def test_file_holds_exactly_what_was_published(bus, tmp_path, early_stop):
    endpoint, session = bus
    path = tmp_path / "run.mcap"
    names, count, malformed = ["p0", "p1", "p2"], 6000 if early_stop else 3000, 2
    recorder = start_recorder(endpoint, session, path)
    hellos = threading.Semaphore(0)
    watch = session.declare_subscriber(keys.wildcard(RUN, keys.HELLO), lambda s: hellos.release())
    t0 = time.time_ns()
    procs, _go = start_publishers(endpoint, names, count, malformed=malformed)
    try:
        if early_stop:  # every hello is out, the publishers are still publishing
            for _ in names:
                assert hellos.acquire(timeout=30)
            loopback.publish_stop(session, RUN)
        join_all(procs)
        if not early_stop:
            loopback.publish_stop(session, RUN)
        recorder.join(60)
    finally:
        watch.undeclare()
        join_all([*procs, recorder])
    t1 = time.time_ns()
    assert recorder.exitcode == 0
    counts = file_counts(path)
    stop_key = keys.key(RUN, keys.CONTROL, "stop")
    assert counts.pop(stop_key) == 1
    assert counts == expected_counts(names, count, malformed)  # equality: nothing lost, nothing extra
    info = reader.metadata(path)
    assert info["recorder"]["complete"] == "true" and info["recorder"]["stopped_by"] == "control/stop"
    assert info["recorder"]["malformed"] == str(malformed * len(names))
    assert "shortfall" not in info
    assert info["run"] == {"run": RUN, "scenario": "test", "seed": "5"}
    assert reader.attachments(path) == {"scenario.toml": b"seed = 5\n"}
    for d in reader.messages(path):
        if d.message is not None and hasattr(d.message, "sim_ns"):
            assert d.sim_ns == d.message.sim_ns  # log_time is the simulated time
        assert t0 <= d.publish_ns <= t1  # publish_time is the HLC wall time


def test_a_process_that_never_sends_stats_times_out_and_is_named(bus, tmp_path):
    endpoint, session = bus
    path = tmp_path / "ghost.mcap"
    recorder = start_recorder(endpoint, session, path, stop_timeout=1.0)
    hello = messages.Hello(sim_ns=0, id="ghost", kind="robot", pid=1)
    session.put(keys.key(RUN, keys.HELLO, "ghost"), codec.encode(hello))
    loopback.publish_stop(session, RUN)
    recorder.join(30)
    join_all([recorder])
    info = reader.metadata(path)["recorder"]
    assert info["stopped_by"] == "timeout" and info["complete"] == "false" and info["missing_stats"] == "ghost"


def test_sigkill_then_recover_gives_a_readable_file(bus, tmp_path):
    endpoint, session = bus
    broken, fixed = tmp_path / "killed.mcap", tmp_path / "fixed.mcap"
    recorder = start_recorder(endpoint, session, broken)
    start_size = broken.stat().st_size
    procs, _go = start_publishers(endpoint, ["p0", "p1"], count=0, seconds=4.0)
    try:
        deadline = time.monotonic() + 20
        while broken.stat().st_size < start_size + 50_000 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert broken.stat().st_size > start_size, "no chunk was written"
        os.kill(recorder.pid, signal.SIGKILL)
        recorder.join(10)
    finally:
        join_all([*procs, recorder])
    assert recorder.exitcode == -signal.SIGKILL
    with pytest.raises(ValueError, match="swarm recover"):
        list(reader.records(broken))  # a seeking reader cannot open it
    result = recover(broken, fixed)
    assert result["truncated"] and result["chunks"] >= 1 and result["messages"] > 0
    decoded = list(reader.messages(fixed))
    assert len(decoded) == result["messages"]
    assert all(d.message is not None for d in decoded)  # every recovered message decodes
    assert reader.metadata(fixed)["run"]["seed"] == "5"


def test_sigkill_after_a_quiet_second_loses_nothing(bus, tmp_path):
    """The open chunk is written once it is FLUSH_S old, so a slow run killed loses ~nothing."""
    endpoint, session = bus
    broken, fixed = tmp_path / "killed.mcap", tmp_path / "fixed.mcap"
    recorder = start_recorder(endpoint, session, broken)
    names, count = ["p0"], 300
    procs, _go = start_publishers(endpoint, names, count)
    try:
        join_all(procs)
        time.sleep(FLUSH_S + 1.5)
        os.kill(recorder.pid, signal.SIGKILL)
        recorder.join(10)
    finally:
        join_all([*procs, recorder])
    recover(broken, fixed)
    assert file_counts(fixed) == expected_counts(names, count, 0)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_finishes_a_valid_file(bus, tmp_path, signum):
    endpoint, session = bus
    path = tmp_path / "term.mcap"
    recorder = start_recorder(endpoint, session, path)
    names, count = ["p0", "p1"], 2000
    procs, _go = start_publishers(endpoint, names, count)
    try:
        join_all(procs)
        time.sleep(2.0)  # everything published has reached the recorder's queue
        os.kill(recorder.pid, signum)
        recorder.join(30)
    finally:
        join_all([*procs, recorder])
    assert recorder.exitcode == 0
    assert file_counts(path) == expected_counts(names, count, 0)
    info = reader.metadata(path)["recorder"]
    assert info["stopped_by"] == signal.Signals(signum).name and info["complete"] == "true"
