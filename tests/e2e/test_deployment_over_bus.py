"""Beacons deploy beacons in real processes: `swarm run launcher/scenarios/deploy.toml`.

Three anchor processes grow a network over Zenoh with a radio losing 20 % of the messages; every
placed beacon is a new process. Checked from the recordings: the unit square ends covered, each
beacon had its own PID, every design, agreement and placement re-verifies bit for bit, the
quality is the library's sequential growth's within the measured margin, and the same digest
comes out of the run under CPU load and out of a run in one process.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from beaconswarm.agents.deployment.growth import grow
from beaconswarm.launcher.lab.bench.deployment import library_config
from beaconswarm.launcher.scenarios import example
from beaconswarm.recordings import inspect, reader

SCENARIO = Path(__file__).parents[2] / "launcher" / "scenarios" / "deploy.toml"
HOG = "while True: pass"


@pytest.fixture(scope="module")
def loaded_run(swarm, tmp_path_factory) -> Path:
    """The multi-process run, with two CPU hogs on the two cores."""
    out = tmp_path_factory.mktemp("deploy") / "deploy.mcap"
    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(2)]
    try:
        result = swarm.run("run", str(SCENARIO), "--out", str(out), timeout=600)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert result.returncode == 0, result.stderr[-2000:]
    return out


@pytest.fixture(scope="module")
def summary(loaded_run) -> dict:
    return inspect.summarize(loaded_run)


def test_three_anchors_grow_to_a_covered_square_each_beacon_its_own_process(summary, loaded_run):
    d = summary["deployment"]
    assert d["anchors"] == 3 and d["covered"] == 1.0
    beacons = [a for a in summary["agents"] if a["kind"] == "beacon"]
    assert len(beacons) == d["beacons"] == 3 + d["placed"]
    assert len({a["pid"] for a in beacons}) == len(beacons)  # one OS process each
    joined = summary["lifecycle"]["joined"]
    assert len(joined) == d["placed"] and all(j["kind"] == "beacon" for j in joined)
    stops = [d.message for d in reader.messages(loaded_run) if d.key.endswith("/control/quiet")]
    assert len(stops) == 1  # the run ended by itself once nothing could happen any more


def test_every_design_agreement_and_placement_reverifies(summary):
    d = summary["deployment"]
    v = d["verified"]
    assert v["mismatches"] == [] and v["placements"] == d["placed"]
    assert d["disagreements"] == 0 and d["agreements"] >= d["placed"]
    assert 0 < d["offers_delivered"] < d["offers_sent"]  # the radio lost some


def test_quality_against_the_library_sequential_growth(summary):
    """The library grows the same anchors one beacon at a time with global knowledge. Measured
    in one process over seeds 1-5 the distributed growth placed 1.10-1.25x its 40 beacons with a
    fraction below 0.1 m^2 between 0.001 and 0.054 lower (median 0.025; the closing note of
    issue 9 says why)."""
    s = example("deploy")
    d = s.deployment
    cfg = library_config(s)
    g = grow("algorithm5", cfg, s.seed)
    library = g.metrics(cfg, cfg.validated())
    ours = summary["deployment"]
    assert ours["placed"] <= 1.25 * len(g.steps)
    assert ours["fraction_below_threshold"] >= library["fraction_below_0.1"] - 0.06
    assert ours["min_distance"] >= 0.4 * d.d_max / 3**0.5  # the repair's floor


def test_same_digest_under_load_and_in_one_process(swarm, loaded_run, tmp_path):
    inproc = tmp_path / "inproc.mcap"
    result = swarm.run("run", str(SCENARIO), "--inproc", "--out", str(inproc), timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert inspect.summarize(inproc)["digest"] == inspect.summarize(loaded_run)["digest"]
