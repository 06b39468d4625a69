"""The ``coverage`` section of ``swarm inspect`` on synthetic recordings of known content.

Two robots on the unit square around a square obstacle: their true paths, visits, map
exchange, radio traffic and a static-sensor claim are scripted here, and every number of the
section is checked against a value computed here (travel by hand, F with the library's
objective at the scripted positions, energies with Appendix A's formula written out).
"""

import importlib.util
import json
import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from beaconswarm.agents import behaviours
from beaconswarm.agents import scenario as scn
from beaconswarm.agents.coverage.objective import coverage_objective
from beaconswarm.agents.coverage.sensing import joint_range_coverage
from beaconswarm.agents.scenario.coverage import setup
from beaconswarm.bus import keys, messages
from beaconswarm.recordings.coverage import section
from beaconswarm.recordings.digest import digest
from beaconswarm.recordings.inspect import format_summary, summarize
from beaconswarm.recordings.writer import RecordingWriter

# the synthetic-message encoder of the inspect tests, this folder's sibling module
_spec = importlib.util.spec_from_file_location("_inspect_tests", Path(__file__).with_name("test_inspect.py"))
_inspect_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_inspect_tests)
make = _inspect_tests.make

RUN = "cover-s3"
S = 100_000_000  # one tick of 0.1 s in ns
TICKS = 100  # duration 10 s
STEP = 0.004  # m per tick of the scripted paths
GAMMA, BETA, ETA = 180e-9, 10e-12, 180e-9  # RadioEnergyParams' defaults (Appendix A), n = 2
SITES = [[0.2, 0.8], [0.8, 0.2]]
B1 = (0.5, 0.1)


def scenario_toml(static: bool = False, coverage: bool = True, plugin: str | None = None) -> bytes:
    lines = ['name = "cover"', "seed = 3", "dt = 0.1", f"duration = {TICKS * 0.1!r}",
             "mission = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]"]
    if plugin is not None:
        lines.append(f'plugins = ["{plugin}"]')
    lines += ["[[beacons]]", 'id = "b1"', f"position = [{B1[0]!r}, {B1[1]!r}]"]
    for robot_id, (x, y) in (("r1", (0.1, 0.1)), ("r2", (0.9, 0.9))):
        lines += ["[[robots]]", f'id = "{robot_id}"', f"pose = [{x!r}, {y!r}, 0.0]", "localize = false"]
        if not coverage:
            lines.append('behaviour = {kind = "path_follower"}')
    if coverage:
        lines += ["[coverage]", 'localization = "perfect"', "grid = 0.05", "radius = 0.2", "speed = 0.5", "cells = 6",
                  "lloyd_iterations = 5", "obstacles = [[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]]",
                  "[coverage.density]", 'kind = "bumps"',
                  "bumps = [{centre = [0.8, 0.8], spread = 0.15}, {centre = [0.2, 0.2], spread = 0.1, end = 0.5}]"]
        if static:
            lines += ["[coverage.static]", "count = 2", "threshold = 0.9", "r = 0.1", "r_l = 0.05", "lam = 0.5", "beta = 0.5"]
    return ("\n".join(lines) + "\n").encode()


@pytest.fixture(autouse=True)
def coverage_behaviour(monkeypatch):
    """The ``coverage`` behaviour, or a stand-in with its name while it is not registered (the
    section needs only the scenario's robots to carry it, never its code)."""
    if "coverage" in behaviours.names():
        return

    class StandIn(behaviours.NoParams, tag_field="kind", tag="coverage"):
        strategy: str | None = None

    monkeypatch.setitem(behaviours._REGISTRY, "coverage", behaviours.BehaviourSpec(
        name="coverage", params=StandIn, factory=lambda agent, s: None, kinds=("robot",), every_tick=True, body="holonomic"))


def coverage_setup(static: bool = False):
    return setup(scn.loads(scenario_toml(static)))


class Run:
    """A synthetic coverage run: what the world and the robots would record."""

    def __init__(self):
        self.rows: list[tuple[str, int, bytes]] = []
        self.seq: dict[str, int] = {}
        self.pos: dict[str, dict[int, tuple[float, float]]] = {}

    def truth(self, tick, agent, x, y):
        self.pos.setdefault(agent, {})[tick] = (x, y)
        self.rows.append((keys.key(RUN, keys.TRUTH, agent), tick * S,
                          make(messages.Truth, sim_ns=tick * S, tick=tick, id=agent, pose=(x, y, 0.0))))

    def event(self, tick, agent, kind, data):
        self.rows.append((keys.key(RUN, keys.EVENT, agent), tick * S,
                          make(messages.Event, sim_ns=tick * S, tick=tick, agent=agent, kind=kind, data=data)))

    def radio(self, tick, src, dst, body: dict) -> tuple[int, bytes]:
        """Send ``body``; returns (seq, raw body JSON)."""
        seq = self.seq.get(src, 0)
        self.seq[src] = seq + 1
        raw = msgspec.json.encode(body)
        self.rows.append((keys.radio(RUN, src, dst), tick * S, make(
            messages.Radio, sim_ns=tick * S, src=src, seq=seq, tick=tick, dst=dst, body=msgspec.Raw(raw))))
        return seq, raw

    def report(self, tick, receiver, delivered=(), dropped=()):
        """``delivered``: ``(src, seq, copies, deliver_tick)``."""
        self.rows.append((keys.key(RUN, keys.CHANNEL, receiver), tick * S, make(
            messages.ChannelReport, sim_ns=tick * S, tick=tick, receiver=receiver, delivered=list(delivered),
            dropped=list(dropped))))

    def join(self, tick, beacon, spec_position, pose):
        self.rows.append((keys.key(RUN, keys.JOIN, beacon), tick * S, make(
            messages.Join, sim_ns=tick * S, tick=tick, id=beacon, kind="beacon", behaviour="static_sensor",
            parent="r1", spec={"position": list(spec_position), "behaviour": {"kind": "static_sensor"}},
            pose=(pose[0], pose[1], 0.0))))

    def write(self, path, scenario: bytes | None):
        with RecordingWriter(path, chunk_size=4000) as writer:
            writer.add_metadata("run", {"scenario": "cover", "seed": "3"})
            if scenario is not None:
                writer.add_attachment("scenario.toml", scenario, media_type="application/toml")
            for i, (key, sim, data) in enumerate(self.rows):
                writer.add(key, sim, 10**9 + i, data)
        return path


def r1_at(k):
    """r1: +x for ticks 1..50 (0.1 -> 0.3), then +y for ticks 51..99."""
    return (0.1 + STEP * min(k, 50), 0.1 + STEP * max(k - 50, 0))


def r2_at(k):
    """r2: still until tick 50, then -y."""
    return (0.9, 0.9 - STEP * max(k - 50, 0))


def delta(full: int, upto: int) -> dict:
    return {"type": "map_delta", "base": -1, "upto": upto, "cells": "AAAAAA==", "values": "AAAAAAAAAAA=",
            "stamps": "AAAAAA==", "writers": "AAA=", "visits": "", "visited": "", "full": full}


def base_run(cross=False, last_digests=("fff", "fff"), late_exchange=True) -> Run:
    run = Run()
    run.truth(0, "b1", *B1)  # a static body: one truth
    for k in range(TICKS):
        run.truth(k, "r1", *r1_at(k))
        if cross and k == TICKS - 1:
            run.truth(k, "r2", 0.3, 0.5)  # a jump straight through the obstacle [0.4, 0.6]^2
        else:
            run.truth(k, "r2", *r2_at(k))
    # visits: every cell by tick 7 (b1's visit and a cell that does not exist are no robot's)
    for tick, robot, cell in ((1, "r1", 0), (2, "r2", 5), (3, "r1", 1), (4, "r2", 4), (5, "r1", 0), (6, "r2", 3),
                              (7, "r1", 2), (8, "r2", 99)):
        run.event(tick, robot, "visit", {"cell": cell, "t": tick})
    run.event(0, "b1", "visit", {"cell": 2, "t": 0})
    # map exchange: one early delta r1 -> r2, late deltas both ways, acks
    seq_pos, _ = run.radio(10, "r1", "*", {"type": "coverage_position", "t": 10, "position": list(r1_at(10))})
    run.report(11, "r2", delivered=[("r1", seq_pos, 2, 11)])
    run.report(11, "b1", delivered=[("r1", seq_pos, 1, 11)])
    d1, raw1 = run.radio(20, "r1", "r2", delta(5000, 3))
    run.report(21, "r2", delivered=[("r1", d1, 1, 21)])
    a1, _ = run.radio(21, "r2", "*", {"type": "coverage_position", "t": 21, "position": [0.5, 0.5],
                                      "acks": [{"type": "map_ack", "upto": 3, "have": 3, "to": "r1"}]})
    run.report(22, "r1", delivered=[("r2", a1, 1, 22)])
    raws, fulls = [raw1], [5000]
    if late_exchange:
        d2, raw2 = run.radio(95, "r1", "r2", delta(6000, 9))
        d3, raw3 = run.radio(96, "r2", "r1", delta(7000, 4))
        run.report(96, "r2", delivered=[("r1", d2, 1, 96)])
        run.report(97, "r1", delivered=[("r2", d3, 1, 97)])
        a2, _ = run.radio(97, "r1", "*", {"type": "coverage_position", "t": 97, "position": [0.5, 0.5],
                                          "acks": [{"type": "map_ack", "upto": 4, "have": 4, "to": "r2"}]})
        run.report(98, "r2", dropped=[("r1", a2, "loss")])
        raws += [raw2, raw3]
        fulls += [6000, 7000]
    run.map_raws, run.map_fulls = raws, fulls
    for tick, robot, digest_ in ((20, "r1", "aaa"), (97, "r1", last_digests[0]), (30, "r2", "zzz"),
                                 (98, "r2", last_digests[1])):
        run.event(tick, robot, "map", {"digest": digest_, "known": 10, "visited": 6})
    run.event(60, "r2", "stalled", {"target": 3, "position": [0.9, 0.86], "ticks": 10})
    run.event(80, "r2", "stalled", {"target": 3, "position": [0.9, 0.78], "ticks": 10})
    run.event(81, "r1", "step_failed", {"count": 1, "error": "ValueError: x"})
    return run


def recording(tmp_path, name="run.mcap", **kwargs):
    run = base_run(**kwargs)
    return run.write(tmp_path / name, scenario_toml()), run


def test_every_number_of_a_coverage_run(tmp_path):
    path, run = recording(tmp_path)
    s = section(path)
    assert s is not None and "error" not in s
    json.dumps(s, allow_nan=False)
    st = coverage_setup()
    assert len(st.tessellation.areas) == 6 and st.reachable.all()
    assert s["robots"] == ["r1", "r2"]
    assert (s["cells"], s["reachable"]) == (6, 6)
    assert s["visited"] == {"fraction": 1.0, "per_robot": {"r1": 0.5, "r2": 0.5}}
    assert s["all_visited_at"] == 0.7  # r1's visit of cell 2 at tick 7 (b1's at tick 0 is no robot's)
    # travel: r1 50 + 49 steps, r2 49 steps
    assert s["travel"]["r1"] == pytest.approx(99 * STEP, rel=1e-12)
    assert s["travel"]["r2"] == pytest.approx(49 * STEP, rel=1e-12)
    # F at the TRUE final positions with R at 9.9 s (the bump that ended at 0.5 s is gone)
    final = np.array([r1_at(99), r2_at(99)])
    assert s["F_final"] == pytest.approx(coverage_objective(final, st.values(9.9), st.grid, st.params.sensing), rel=1e-12)
    assert len(s["F_timeline"]) == 50
    t0, f0 = s["F_timeline"][0]
    assert t0 == 0.0
    assert f0 == pytest.approx(coverage_objective(np.array([r1_at(0), r2_at(0)]), st.values(0.0), st.grid,
                                                  st.params.sensing), rel=1e-12)
    assert s["F_timeline"][-1] == [9.9, s["F_final"]]
    assert all(b[0] > a[0] for a, b in zip(s["F_timeline"], s["F_timeline"][1:]))
    # map exchange
    assert s["map_messages"] == 3
    assert s["map_bytes"] == sum(len(r) for r in run.map_raws)
    assert s["full_map_bytes"] == 18000
    assert s["delta_ratio"] == pytest.approx(s["map_bytes"] / 18000, rel=1e-15)
    assert s["acks"] == 2
    assert s["maps_agree"] == {"pairs": [["r1", "r2", True]], "all": True}
    assert s["stalled"] == {"r1": 0, "r2": 2}
    assert s["step_failed"] == {"r1": 1, "r2": 0}
    assert set(s["energy_j"]) == {"b1", "r1", "r2"}
    assert s["static"] is None
    assert s["verified"] == {"segments": 2 * (TICKS - 1), "through_obstacles": 0}


def test_a_segment_through_the_obstacle_is_counted(tmp_path):
    path, _run = recording(tmp_path, cross=True)
    s = section(path)
    assert s["verified"]["through_obstacles"] == 1
    jump = math.dist(r2_at(98), (0.3, 0.5))
    assert s["travel"]["r2"] == pytest.approx(48 * STEP + jump, rel=1e-12)
    assert "1/198 segments leave Omega  MISMATCH" in format_summary(summarize(path))


def test_maps_agree_compares_the_last_digests(tmp_path):
    path, _run = recording(tmp_path, last_digests=("fff", "eee"))
    assert section(path)["maps_agree"] == {"pairs": [["r1", "r2", False]], "all": False}
    # only an early exchange: no pair is compared
    early, _run = recording(tmp_path, name="early.mcap", late_exchange=False)
    s = section(early)
    assert s["maps_agree"] == {"pairs": [], "all": None}
    assert (s["map_messages"], s["full_map_bytes"], s["acks"]) == (1, 5000, 1)


def test_energy_of_single_messages_is_appendix_a(tmp_path):
    run = Run()
    run.truth(0, "b1", *B1)
    for k in (0, 10, 12):
        run.truth(k, "r1", *r1_at(k))
        run.truth(k, "r2", *r2_at(k))
    # a broadcast heard by r2 (twice: a duplicate) and b1: the sender pays for the farther, r2
    seq, raw = run.radio(10, "r1", "*", {"type": "coverage_position", "t": 10, "position": list(r1_at(10))})
    run.report(11, "r2", delivered=[("r1", seq, 2, 11)])
    run.report(11, "b1", delivered=[("r1", seq, 1, 11)])
    # a unicast nobody received: d = 0
    lost, raw_lost = run.radio(12, "r1", "r2", {"type": "map_ack", "upto": 1, "have": 0})
    run.report(13, "r2", dropped=[("r1", lost, "loss")])
    # a unicast from the static beacon to r1, received
    reply, raw_reply = run.radio(12, "b1", "r1", {"type": "position_reply", "position": list(B1), "variance": 0.0})
    run.report(13, "r1", delivered=[("b1", reply, 1, 13)])
    path = run.write(tmp_path / "energy.mcap", scenario_toml())
    e = section(path)["energy_j"]
    bits, bits_lost, bits_reply = 8 * len(raw), 8 * len(raw_lost), 8 * len(raw_reply)
    d = math.dist(r1_at(10), r2_at(10))
    assert d > math.dist(r1_at(10), B1)
    d_reply = math.dist(B1, r1_at(12))
    assert e["r1"] == pytest.approx(bits * (GAMMA + BETA * d**2) + bits_lost * GAMMA + bits_reply * ETA, rel=1e-12)
    assert e["r2"] == pytest.approx(2 * bits * ETA, rel=1e-12)
    assert e["b1"] == pytest.approx(bits * ETA + bits_reply * (GAMMA + BETA * d_reply**2), rel=1e-12)


def static_run(offset_r12=(0.0, -0.002), joined=True) -> tuple[Run, np.ndarray]:
    st = coverage_setup(static=True)
    region = np.concatenate([st.grid.cells_within(np.array(site), 0.05) for site in SITES])
    assert len(region) == 8
    run = Run()
    for k in range(3):
        run.truth(k, "r1", *r1_at(k))
        run.truth(k, "r2", *r2_at(k))
    run.event(1, "r1", "static_claim", {"sites": SITES, "region": region.tolist(), "threshold": 0.9, "achieved": 1.0,
                                        "t": 1})
    truths = [(0.203, 0.8), (SITES[1][0] + offset_r12[0], SITES[1][1] + offset_r12[1])]
    if joined:
        run.join(2, "r1.1", SITES[0], truths[0])
        run.join(2, "r1.2", SITES[1], truths[1])
        run.join(2, "r1.3", (0.5, 0.9), (0.5, 0.9))  # not a claimed site
    sensors = np.array(truths if joined else SITES)
    return run, joint_range_coverage(st.grid.centres[region], sensors, st.params.range_sensor).min()


@pytest.mark.parametrize("offset, joined, met", [((0.0, -0.002), True, True), ((0.0, -0.1), True, False),
                                                 ((0.0, 0.0), False, True)])
def test_static_claim_checked_on_the_true_positions(tmp_path, offset, joined, met):
    run, expected = static_run(offset, joined)
    path = run.write(tmp_path / "static.mcap", scenario_toml(static=True))
    st = section(path)["static"]
    assert st == {"sites": 2, "joined": 2 if joined else 0, "claimed_cells": 8, "threshold": 0.9, "achieved": 1.0,
                  "claimed_min": pytest.approx(expected, rel=1e-12), "met": met, "claims": 1}
    assert bool(expected >= 0.9) is met
    if not met:
        assert expected < 0.9 and "NOT MET" in format_summary(summarize(path))


def test_summarize_carries_the_section(tmp_path):
    path, _run = recording(tmp_path)
    s = summarize(path)
    assert s["coverage"] == section(path)
    assert s["digest"] == digest(path)
    json.dumps(s, allow_nan=False)
    text = format_summary(s)
    assert "coverage       2 robots, 6 cells (6 reachable): visited 100.0% (r1 50.0%, r2 50.0%), all at 0.700 s" in text
    assert "agree 1/1 pairs" in text and "0/198 segments leave Omega" in text
    assert "MISMATCH" not in text and "DISAGREE" not in text
    assert text.splitlines()[-1].startswith("digest")


def test_no_coverage_table_or_no_scenario_gives_none(tmp_path):
    run = base_run()
    plain = run.write(tmp_path / "plain.mcap", scenario_toml(coverage=False))
    bare = run.write(tmp_path / "bare.mcap", None)
    for path in (plain, bare):
        assert section(path) is None
        s = summarize(path)
        assert s["coverage"] is None and "coverage " not in format_summary(s)


def test_a_scenario_that_does_not_load_gives_an_error(tmp_path):
    path = base_run().write(tmp_path / "plugin.mcap", scenario_toml(plugin="no_such_coverage_plugin_module"))
    s = section(path)
    assert set(s) == {"error"} and "no_such_coverage_plugin_module" in s["error"]
    summary = summarize(path)
    assert summary["coverage"] == s
    assert f"coverage       {s['error']}" in format_summary(summary)
