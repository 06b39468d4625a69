"""The hosts test bed's own checks (the runs across hosts are in tests/e2e/test_hosts.py)."""

from __future__ import annotations

import pytest

from beaconswarm.launcher import netns
from beaconswarm.launcher.cli import main


def test_a_test_bed_needs_a_host_and_only_other_hosts_have_a_cable():
    with pytest.raises(ValueError, match="hosts: 0"):
        netns.Testbed(0)
    bed = netns.Testbed(3)  # not entered: nothing made yet
    assert [h.netns is None for h in bed.hosts] == [True, False, False]
    assert len({h.address for h in bed.hosts}) == 3 and all(h.address.startswith(bed.subnet + ".") for h in bed.hosts)
    for k in (0, 3):
        with pytest.raises(ValueError, match=f"host {k}: only hosts 1..2"):
            bed.set_link(k, False)


def test_bench_across_hosts_is_refused_with_the_reason_where_namespaces_cannot_be_made(monkeypatch, capsys):
    monkeypatch.setattr(netns, "unavailable", lambda: "network namespaces need root")
    assert main(["bench", "swarm", "--quick", "--hosts", "3"]) == 2
    err = capsys.readouterr().err
    assert "--hosts: no network namespaces here: network namespaces need root" in err


def test_entering_a_namespace_that_does_not_exist_names_it():
    with pytest.raises(FileNotFoundError, match="swarm-no-such-host"):
        netns.enter("swarm-no-such-host")


def test_a_run_across_hosts_is_refused_before_anything_starts_unless_host_0_is_the_launchers(tmp_path):
    from beaconswarm.launcher import runner
    from beaconswarm.launcher.scenarios import sized

    s = sized.swarm_scenario(4, 1.0)
    elsewhere = [netns.Host("host0", "swarm-x-h0", "10.1.2.1")]
    with pytest.raises(ValueError, match="hosts: a run across hosts needs"):
        runner.execute(s, tmp_path / "x.mcap", hosts=elsewhere)
    with pytest.raises(ValueError, match="hosts: a run across hosts needs"):
        runner.execute(s, tmp_path / "x.mcap", hosts=[netns.Host("host0", None, "10.1.2.1")], connect="tcp/127.0.0.1:1")
    with pytest.raises(ValueError, match="tls: it secures the links between a run's routers, and this run has one router"):
        runner.execute(s, tmp_path / "x.mcap", routers=1, tls=True)
    with pytest.raises(ValueError, match="topology: 'ring' is not one of"):
        runner.execute(s, tmp_path / "x.mcap", routers=2, topology="ring")
    assert not (tmp_path / "x.mcap").exists()
