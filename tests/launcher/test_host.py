"""``swarm host`` and the launcher's side of the mesh, on loopback (a worker needs no namespace:
two hosts' worth of the protocol on 127.0.0.1). Runs across namespaces: tests/e2e/test_workers.py."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from beaconswarm.agents import scenario as scn
from beaconswarm.bus import codec, keys, session
from beaconswarm.bus.messages import Capacity, Release, StartAgents
from beaconswarm.launcher import runner
from beaconswarm.launcher.scenarios import sized
from beaconswarm.launcher.faults import parented
from beaconswarm.launcher.host import Mesh, MeshError
from beaconswarm.recordings import reader
from beaconswarm.recordings.digest import digest

SWARM = str(Path(sys.executable).with_name("swarm"))


def swarm(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([SWARM, *argv], capture_output=True, text=True, timeout=120)


@pytest.fixture
def worker() -> Iterator[tuple[str, subprocess.Popen]]:
    """One worker, ``solo``, that is its own mesh router on loopback."""
    mesh = session.endpoint(session.free_port())
    proc = subprocess.Popen([SWARM, "host", "--listen", mesh, "--name", "solo"], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        present: list[str] = []
        while time.monotonic() < deadline and present != ["solo"] and proc.poll() is None:
            time.sleep(0.2)
            with session.client(mesh) as zs:
                present = Mesh(zs, mesh).workers()
        assert present == ["solo"], proc.stderr.read() if proc.poll() is not None else "no worker on the mesh"
        yield mesh, proc
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0  # an orderly stop


def test_agent_i_runs_on_host_i_mod_n_and_the_agents_a_process_fault_signals_on_the_launchers():
    ids = [f"b{i}" for i in range(7)]
    assert runner.placement(ids, 3) == {a: i % 3 for i, a in enumerate(ids)}
    assert runner.placement(ids, 3, {"b4", "b5"}) == {**{a: i % 3 for i, a in enumerate(ids)}, "b4": 0, "b5": 0}
    s = scn.with_faults(sized.swarm_scenario(12, 2.0), ["kill:b1@0.5", "hang:b2@0.5,wall=0.1", "blind:r1@0.5,duration=1"])
    assert parented(s) == {"b1", "b2"}  # blind acts on the agent's senses, not its process


def test_a_router_links_to_the_launchers_to_the_one_before_or_to_all_before_it():
    earlier = ["r0", "r1", "r2"]
    assert runner.uplinks("star", earlier) == ["r0"]
    assert runner.uplinks("line", earlier) == ["r2"]
    assert runner.uplinks("mesh", earlier) == ["r0", "r1", "r2"]
    with pytest.raises(ValueError, match="topology: 'ring' is not one of star, line, mesh"):
        runner.uplinks("ring", earlier)


def test_host_keys_are_outside_every_run_and_checked():
    assert keys.host("h1") == "swarm-hosts/h1" and keys.host("h1", "start") == "swarm-hosts/h1/start"
    assert keys.run_on_mesh("r1") == "swarm-runs/r1"
    with pytest.raises(ValueError, match="host verb 'stop'"):
        keys.host("h1", "stop")
    with pytest.raises(ValueError, match="host name"):
        keys.host("a/b")


def test_a_worker_says_what_it_offers_and_refuses_a_bad_request_yet_lives_on(worker):
    mesh, proc = worker
    with session.client(mesh) as zs:
        m = Mesh(zs, mesh)
        offered = m.ask("solo", "capacity", None, Capacity)
        assert offered.host == "solo" and offered.address == "127.0.0.1" and offered.pid == proc.pid
        assert offered.cores == os.cpu_count() and offered.memory_bytes == os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        with pytest.raises(MeshError, match="refused start: run nope has no router on host solo"):
            m.ask("solo", "start", StartAgents(run="nope", agents={}))
        replies = list(zs.get(keys.host("solo", "assign"), payload=b"\x93not msgpack", timeout=10))
        assert [codec.decode(r.ok.payload.to_bytes(), dict)["ok"] for r in replies] == [False]
        assert m.ask("solo", "release", Release(run="nope")).ok  # nothing of it here: nothing to do
        with pytest.raises(MeshError, match=r"--hosts 2: 1 workers on the mesh .* \(solo\)"):
            m.take(2)
        assert [c.host for c in m.take("auto")] == ["solo"]
    assert proc.poll() is None


def test_a_run_on_a_worker_records_the_same_digest_and_keeps_fault_targets_at_home(tmp_path, worker):
    mesh, _ = worker
    s = scn.with_faults(sized.swarm_scenario(12, 2.0), ["kill:b1@0.5"])
    home = runner.execute(s, tmp_path / "home.mcap")
    away = runner.execute(s, tmp_path / "away.mcap", mesh=mesh, workers="auto")
    assert home.stopped == away.stopped == "completed" and away.faulted == home.faulted == [("b1", "kill fault at tick 5")]
    assert digest(tmp_path / "home.mcap") == digest(tmp_path / "away.mcap")
    assigned = json.loads(reader.metadata(tmp_path / "away.mcap")["run"]["hosts"])
    ids = scn.agent_ids(s)
    assert assigned["solo"] == [a for a in ids[1::2] if a != "b1"] and "b1" in assigned["launcher"]
    assert {a for a in away.pids if a in ids} == set(assigned["launcher"])


def test_the_cli_refuses_too_few_workers_and_half_a_mesh_request(tmp_path, worker):
    mesh, _ = worker
    path = tmp_path / "s.toml"
    path.write_bytes(scn.to_toml_bytes(sized.swarm_scenario(4, 0.5)))
    few = swarm("run", str(path), "--out", str(tmp_path / "r.mcap"), "--hosts", "2", "--mesh", mesh)
    assert few.returncode == 2 and "--hosts 2: 1 workers on the mesh" in few.stderr and "solo" in few.stderr
    assert not (tmp_path / "r.mcap").exists()
    half = swarm("run", str(path), "--hosts", "1")
    assert half.returncode == 2 and "--hosts and --mesh go together" in half.stderr
    bad = swarm("run", str(path), "--hosts", "0", "--mesh", mesh)
    assert bad.returncode == 2 and "expected auto or a positive count of hosts, got '0'" in bad.stderr
    both = swarm("run", str(path), "--hosts", "1", "--mesh", mesh, "--inproc")
    assert both.returncode == 2 and "not with --connect or --inproc" in both.stderr
    alone = swarm("run", str(path), "--topology", "line")
    assert alone.returncode == 2 and "--topology: only with --hosts" in alone.stderr
    lone = swarm("run", str(path), "--tls")
    assert lone.returncode == 2 and "--tls: only with --hosts" in lone.stderr
    ring = swarm("run", str(path), "--hosts", "1", "--mesh", mesh, "--topology", "ring")
    assert ring.returncode == 2 and "expected one of star, line, mesh, got 'ring'" in ring.stderr


def test_swarm_host_refuses_a_bad_name_and_a_dead_mesh():
    name = swarm("host", "--listen", "tcp/127.0.0.1:0", "--name", "a/b")
    assert name.returncode == 2 and "--name" in name.stderr
    dead = swarm("host", "--connect", session.endpoint(session.free_port()))
    assert dead.returncode == 2 and "--connect: no router accepts connections" in dead.stderr
    neither = swarm("host")
    assert neither.returncode == 2 and "one of the arguments --connect --listen is required" in neither.stderr
