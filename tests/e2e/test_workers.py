"""Runs across `swarm host` workers: a worker daemon in each of two "hosts" (network namespaces
on a bridge, launcher.netns) on one mesh, the launcher on the third. Needs root; skipped otherwise."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from beaconswarm.agents import scenario as scn
from beaconswarm.bus import session
from beaconswarm.launcher import netns, runner, scenarios
from beaconswarm.launcher.scenarios import sized
from beaconswarm.launcher.host import Mesh
from beaconswarm.recordings import inspect, reader
from beaconswarm.recordings.digest import digest

pytestmark = pytest.mark.netns

_WHY = netns.unavailable()
SWARM = str(Path(sys.executable).with_name("swarm"))
MESH_PORT = 7446


class Workers:
    """A test bed of three hosts with a `swarm host` worker on hosts 1 (the mesh router) and 2."""

    def __init__(self, bed: netns.Testbed) -> None:
        self.bed = bed
        self.mesh = f"tcp/{bed.hosts[1].address}:{MESH_PORT}"
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, k: int) -> None:
        host = self.bed.hosts[k]
        where = ["--listen", self.mesh] if k == 1 else ["--connect", self.mesh]
        self.procs[host.name] = subprocess.Popen(["ip", "netns", "exec", host.netns, SWARM, "host", *where, "--name", host.name])

    def pids(self, k: int) -> set[int]:
        """Every process in host ``k``'s namespace."""
        listed = subprocess.run(["ip", "netns", "pids", self.bed.hosts[k].netns], capture_output=True, text=True).stdout
        return {int(p) for p in listed.split()}

    def present(self, names: list[str], timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        with session.client(self.mesh) as zs:
            while time.monotonic() < deadline:
                if Mesh(zs, self.mesh).workers() == sorted(names):
                    return
        raise AssertionError(f"workers {names} did not appear on the mesh")


def _wait(condition, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


@pytest.fixture
def workers() -> Iterator[Workers]:
    if _WHY is not None:
        pytest.skip(f"no network namespaces here: {_WHY}")
    with netns.Testbed(3) as bed:
        w = Workers(bed)
        try:
            w.start(1)
            _wait(lambda: netns_listening(bed.hosts[1].netns, MESH_PORT), 20.0)
            w.start(2)
            w.present(["host1", "host2"])
            yield w
        finally:
            for p in w.procs.values():
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)
            for p in w.procs.values():
                p.wait(30)
            # An orderly stop leaves nothing behind in either namespace.
            assert _wait(lambda: not w.pids(1) and not w.pids(2), 10.0), (w.pids(1), w.pids(2))


def netns_listening(ns: str, port: int) -> bool:
    listed = subprocess.run(["ip", "netns", "exec", ns, "ss", "-ltnH"], capture_output=True, text=True).stdout
    return f":{port} " in listed


class _Census(threading.Thread):
    """The most processes seen in each worker's namespace while a run goes on."""

    def __init__(self, w: Workers) -> None:
        super().__init__(daemon=True)
        self.w, self.most, self.done = w, {1: 0, 2: 0}, threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            for k in (1, 2):
                self.most[k] = max(self.most[k], len(self.w.pids(k)))
            time.sleep(0.05)


@pytest.mark.parametrize("name, topology, tls", [("bench", "star", False), ("deploy", "star", False), ("bench", "line", True)])
def test_a_run_on_two_workers_records_the_same_digest_as_on_one_host(tmp_path, workers, name, topology, tls, request):
    s = sized.swarm_scenario(12, 1.0) if name == "bench" else scenarios.example("deploy")
    if name == "deploy":  # run whole on one host once for the suite (tests/e2e/conftest.py)
        one, one_path = request.getfixturevalue("deploy_on_one_host")
    else:
        one, one_path = runner.execute(s, tmp_path / "one.mcap"), tmp_path / "one.mcap"
    idle = {k: workers.pids(k) for k in (1, 2)}  # a worker and its forkserver
    census = _Census(workers)
    census.start()
    meshed = runner.execute(s, tmp_path / "mesh.mcap", mesh=workers.mesh, workers=2, topology=topology, tls=tls)
    census.done.set()
    census.join()
    assert one.stopped == meshed.stopped == "completed" and not meshed.failures and meshed.dropped == one.dropped
    assert digest(one_path) == digest(tmp_path / "mesh.mcap")
    control = inspect.summarize(tmp_path / "mesh.mcap")["control_plane"]
    assert control["published"] == control["recorded"] > 0
    assigned = json.loads(reader.metadata(tmp_path / "mesh.mcap")["run"]["hosts"])
    ids = scn.agent_ids(s)
    assert list(assigned) == ["launcher", "host1", "host2"]
    meta = reader.metadata(tmp_path / "mesh.mcap")["run"]
    assert meta["topology"] == topology and meta.get("tls") == ("mutual" if tls else None)
    assert assigned == {h: ids[k::3] for k, h in enumerate(assigned)}  # agent i on host i % 3
    # The launcher's children are its own share (and any beacon deployed at run time), no other.
    local = {a for a in meshed.pids if a in ids}
    assert local == set(assigned["launcher"])
    # Each worker ran the run's router and its agents in its namespace, and released them all.
    for k in (1, 2):
        assert census.most[k] >= len(idle[k]) + 1 + len(assigned[f"host{k}"])
        assert _wait(lambda: workers.pids(k) == idle[k], 10.0), k


def test_a_killed_worker_loses_exactly_its_agents_and_leaves_no_process(tmp_path, workers):
    s = sized.swarm_scenario(12, 6.0)

    def progress(tick: int, last: int) -> None:
        if tick == 10:
            workers.procs["host2"].send_signal(signal.SIGKILL)

    result = runner.execute(s, tmp_path / "gone.mcap", mesh=workers.mesh, workers=2, progress=progress)
    assert result.stopped == "completed" and result.completed_ticks == 60
    assigned = json.loads(reader.metadata(tmp_path / "gone.mcap")["run"]["hosts"])
    assert sorted(agent for agent, why in result.dropped) == sorted(assigned["host2"])
    assert all(why.startswith("crashed") for _, why in result.dropped)
    # Its run router and agents watched it: none outlived it.
    assert _wait(lambda: not workers.pids(2), 10.0), workers.pids(2)


def test_a_launcher_killed_mid_run_leaves_nothing_running_on_the_workers(tmp_path, workers):
    s = sized.swarm_scenario(12, 60.0)
    path = tmp_path / "s.toml"
    path.write_bytes(scn.to_toml_bytes(s))
    idle = {k: workers.pids(k) for k in (1, 2)}
    launcher = subprocess.Popen([SWARM, "run", str(path), "--out", str(tmp_path / "r.mcap"), "--realtime",
                                 "--hosts", "auto", "--mesh", workers.mesh], stderr=subprocess.PIPE, text=True)
    try:
        # Its agents are up on both workers: then it dies without a word.
        assert _wait(lambda: all(len(workers.pids(k)) >= len(idle[k]) + 3 for k in (1, 2)), 60.0)
        time.sleep(1.0)
        launcher.send_signal(signal.SIGKILL)
        launcher.wait(10)
        # Its token left the mesh: each worker stopped the run's processes there.
        for k in (1, 2):
            assert _wait(lambda: workers.pids(k) == idle[k], 15.0), (k, workers.pids(k), idle[k])
        assert all(p.poll() is None for p in workers.procs.values())  # the workers live on
    finally:
        if launcher.poll() is None:
            launcher.kill()
