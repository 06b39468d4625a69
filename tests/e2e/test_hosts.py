"""One run across hosts: three "hosts" on this machine (network namespaces on a bridge,
launcher.netns), a router on each, the agents spread over them. Needs root; skipped otherwise."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from beaconswarm.launcher import netns, runner, scenarios
from beaconswarm.launcher.scenarios import sized
from beaconswarm.recordings import inspect, reader
from beaconswarm.recordings.digest import digest

pytestmark = pytest.mark.netns

_WHY = netns.unavailable()


@pytest.fixture
def bed():
    if _WHY is not None:
        pytest.skip(f"no network namespaces here: {_WHY}")
    with netns.Testbed(3) as testbed:
        yield testbed
    # all removed: the namespaces (and with them the veth pairs) and the bridge
    assert not any(host.netns in _namespaces() for host in testbed.hosts[1:])
    assert subprocess.run(["ip", "link", "show", testbed.bridge], capture_output=True).returncode != 0


def _namespaces() -> set[str]:
    return set(os.listdir("/run/netns")) if os.path.isdir("/run/netns") else set()


def _netns_inode(pid: int) -> int:
    return os.stat(f"/proc/{pid}/ns/net").st_ino


SCENARIOS = {
    "bench": lambda: sized.swarm_scenario(12, 1.0),
    "demo": scenarios.demo,
    # beacons designed and deployed at run time: new processes, started on the hosts in turn
    "deploy": lambda: scenarios.example("deploy"),
}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_a_run_across_three_hosts_records_the_same_digest_as_on_one(tmp_path, bed, name, request):
    s = SCENARIOS[name]()
    if name == "deploy":  # run whole on one host once for the suite (tests/e2e/conftest.py)
        one, one_path = request.getfixturevalue("deploy_on_one_host")
    else:
        one, one_path = runner.execute(s, tmp_path / "one.mcap"), tmp_path / "one.mcap"
    where: dict[str, int] = {}

    def started(pids: dict[str, int]) -> None:
        where.update({name: _netns_inode(pid) for name, pid in pids.items()})

    three = runner.execute(s, tmp_path / "three.mcap", hosts=bed.hosts, on_started=started)
    assert one.stopped == three.stopped == "completed" and not one.failures and not three.failures
    assert three.routers == 3 and three.dropped == one.dropped
    assert digest(one_path) == digest(tmp_path / "three.mcap")
    control = inspect.summarize(tmp_path / "three.mcap")["control_plane"]
    assert control["published"] == control["recorded"] > 0  # lossless across the hosts' links
    # The assignment is recorded, and each process ran in its host's namespace.
    assigned = json.loads(reader.metadata(tmp_path / "three.mcap")["run"]["hosts"])
    ids = [b.id for b in s.beacons] + [r.id for r in s.robots]
    assert sorted(a for agents in assigned.values() for a in agents) == sorted(ids) and len(assigned) == 3
    if name == "deploy":  # beacons designed and deployed at run time, started on the hosts in turn
        assert [a for a in three.pids if a not in where] and [a for a in one.pids if a not in ids and "." in a]
    inode = {host.name: os.stat(f"/run/netns/{host.netns}").st_ino if host.netns else _netns_inode(os.getpid())
             for host in bed.hosts}
    for host, agents in assigned.items():
        assert {where[a] for a in agents} == {inode[host]}
    assert where["router1"] == inode["host1"] and where["router2"] == inode["host2"]
    assert where["world"] == where["recorder"] == inode["host0"]


def test_a_host_cut_off_for_two_seconds_stalls_the_run_which_then_resumes_unchanged(tmp_path, bed):
    s = sized.swarm_scenario(12, 30.0)
    runner.execute(s, tmp_path / "one.mcap")
    ticks: list[int] = []
    cut: dict[str, int] = {}

    def unplug() -> None:
        with bed.cut(2):
            cut["at"] = ticks[-1]
            time.sleep(2.0)
            cut["until"] = ticks[-1]

    def progress(tick: int, last: int) -> None:
        ticks.append(tick)
        if tick == 50:
            threading.Thread(target=unplug).start()

    result = runner.execute(s, tmp_path / "cut.mcap", hosts=bed.hosts, progress=progress)
    assert result.stopped == "completed" and not result.failures and not result.dropped
    # While host 2 was unplugged no tick could end (its agents' answers could not cross): at most
    # the one in flight did. Then the run went on to its last tick.
    assert cut["until"] <= cut["at"] + 2 and ticks[-1] == 300
    assert digest(tmp_path / "one.mcap") == digest(tmp_path / "cut.mcap")
    control = inspect.summarize(tmp_path / "cut.mcap")["control_plane"]
    assert control["published"] == control["recorded"] > 0


def test_a_host_that_vanishes_loses_its_agents_and_the_run_goes_on(tmp_path, bed):
    s = sized.swarm_scenario(12, 6.0)
    pids: dict[str, int] = {}

    def progress(tick: int, last: int) -> None:
        if tick == 10:
            os.kill(pids["router2"], signal.SIGKILL)  # host 2's router: the host is gone

    result = runner.execute(s, tmp_path / "gone.mcap", hosts=bed.hosts, on_started=pids.update, progress=progress)
    assert result.stopped == "completed"
    assigned = json.loads(reader.metadata(tmp_path / "gone.mcap")["run"]["hosts"])
    # Every agent of host 2 was seen gone (its liveliness) and recorded crashed; no other one.
    assert sorted(agent for agent, why in result.dropped) == sorted(assigned["host2"])
    assert all(why.startswith("crashed") for _, why in result.dropped)
    assert result.completed_ticks == 60
    for name, pid in pids.items():  # no orphan: every process of the run has ended
        assert not Path(f"/proc/{pid}").exists() or _zombie(pid), name


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] == "Z"
    except OSError:
        return True


def _peers(ns: str) -> set[str]:
    """The remote ``address:port`` of every established TCP connection in namespace ``ns``."""
    listed = subprocess.run(["ip", "netns", "exec", ns, "ss", "-tnH", "state", "established"],
                            capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in listed.splitlines() if line.strip()}


@pytest.mark.parametrize("topology, tls", [("line", False), ("mesh", False), ("line", True)])
def test_the_routers_link_as_the_topology_says_and_the_digest_stays(tmp_path, bed, topology, tls):
    s = sized.swarm_scenario(12, 3.0)
    runner.execute(s, tmp_path / "one.mcap")
    seen: dict[int, set[str]] = {}

    def progress(tick: int, last: int) -> None:
        if tick == 10:
            seen.update({k: _peers(bed.hosts[k].netns) for k in (1, 2)})

    result = runner.execute(s, tmp_path / "t.mcap", hosts=bed.hosts, topology=topology, tls=tls, progress=progress)
    assert result.stopped == "completed" and not result.dropped
    assert digest(tmp_path / "one.mcap") == digest(tmp_path / "t.mcap")
    meta = reader.metadata(tmp_path / "t.mcap")["run"]
    assert meta["topology"] == topology and meta.get("tls") == ("mutual" if tls else None)
    address = [h.address for h in bed.hosts]
    linked = {k: {a for a in address if any(p.startswith(a + ":") for p in seen[k])} for k in (1, 2)}
    assert address[0] in linked[1]  # router 1 links to the launcher's in every topology
    # Host 2's router: to host 1's only on a line, to both in a mesh (its agents stay on its own);
    # over TLS on the port the routers link on, never on its agents' TCP one.
    linked_at = {f"{address[1]}:{port}" for port in (netns.HOST_ROUTER_PORT, netns.HOST_TLS_PORT)} & seen[2]
    assert linked_at == {f"{address[1]}:{netns.HOST_TLS_PORT if tls else netns.HOST_ROUTER_PORT}"}
    assert (address[0] in linked[2]) == (topology == "mesh")
