"""Smoke run of ``swarm bench coverage --quick``: the shape of the result and its numbers' sanity.

Never a timing threshold: only that every part was measured, agrees with itself (the same
digest over processes and in one process, ratios that are the quotients they claim) and is
printed. The merge comparison is cut to one seed of 10 s to keep the test short.
"""

from __future__ import annotations

import math

import pytest

from beaconswarm.agents import scenario as scn
from beaconswarm.launcher.lab.bench import coverage as bench_coverage
from beaconswarm.launcher.commands.bench import parser_for


@pytest.fixture(scope="module")
def result():
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(bench_coverage, "MERGE_SEEDS_QUICK", (1,))
        mp.setattr(bench_coverage, "MERGE_DURATION_QUICK", 10.0)
        yield bench_coverage.run(quick=True)


def test_the_cli_runs_this_bench():
    parser, module = parser_for("coverage")
    assert module is bench_coverage and parser.prog == "swarm bench coverage"


def test_swarm_scenario_is_the_shipped_one_at_its_robot_density_with_perfect_holonomic_robots():
    s = bench_coverage.swarm_scenario(50, 10.0)
    base = bench_coverage.example("coverage")
    side = bench_coverage.swarm_side(50)
    assert side == pytest.approx((50 / 4) ** 0.5)  # the shipped 4 robots per m^2
    assert s.mission == ((0.0, 0.0), (side, 0.0), (side, side), (0.0, side))
    assert [r.id for r in s.robots] == [f"r{i:02d}" for i in range(1, 51)]
    assert len({r.pose[:2] for r in s.robots}) == 50
    assert all(0 < r.pose[0] < side and 0 < r.pose[1] < side for r in s.robots)
    assert {r.body for r in s.robots} == {"holonomic"}
    assert {r.behaviour.__struct_config__.tag for r in s.robots} == {"coverage"}
    assert s.coverage.localization == "perfect" and s.coverage.settle == base.coverage.settle
    assert s.radio.range == 0.4 and s.radio.loss == scn.Bernoulli(p=0.2)
    assert s.duration == 10.0 and s.seed == base.seed and s.beacons == ()
    assert s.coverage.strategy == base.coverage.strategy and s.coverage.grid == bench_coverage.SWARM_GRID
    assert s.coverage.cells == round(base.coverage.cells * side * side)  # cells per m^2 kept
    for bump, shipped in zip(s.coverage.density.bumps, base.coverage.density.bumps):
        assert bump.centre == pytest.approx((shipped.centre[0] * side, shipped.centre[1] * side))
        assert bump.spread == pytest.approx(shipped.spread * side)


def test_library_part(result):
    assert result["quick"] is True
    assert {"gradient", "lloyd"} <= set(result["library_bench"])
    steps = {st["N"]: st for st in result["step"]}
    assert set(steps) == {10, 50}
    for n, st in steps.items():
        assert st["ms_per_robot_step"] > 0 and st["ms_per_robot_step_no_merge"] > 0
        assert st["floor_ms_per_tick"] == pytest.approx(n * st["ms_per_robot_step"])
        assert st["floor_rtf_one_core"] == pytest.approx(100.0 / st["floor_ms_per_tick"])  # dt = 0.1 s


def test_swarm_part_over_processes_and_in_one_process(result):
    sw = result["swarm"]
    assert (sw["robots"], sw["beacons"], sw["duration"], sw["ticks"]) == (10, 0, 2.0, 20)
    assert sw["localization"] == "perfect" and sw["bodies"] == ["holonomic"] and sw["radio_range"] == 0.4
    assert 0 < sw["stepping_ticks"] < sw["ticks"]  # the shipped settle, cut to a fifth of the run
    runs = [sw["inproc"], sw["processes"]]
    for r in runs:
        assert "error" not in r, r.get("error")
        assert r["stopped"] == "completed" and r["failures"] == 0
        assert r["sim_s"] == pytest.approx(2.0)
        assert r["rtf"] == pytest.approx(r["sim_s"] / r["recording_wall_s"])
        assert r["messages"] > 0 and r["radio_sent"] > 0
        assert 0 < r["map_bytes"] <= r["full_map_bytes"]
        assert r["delta_ratio"] == pytest.approx(r["map_bytes"] / r["full_map_bytes"])
        assert 0 < r["visited"] <= 1
        assert r["step_failed"] == 0
        assert r["wall_over_floor"] == pytest.approx(r["wall_s"] / sw["floor_s"])
    assert sw["same_digest"] is True
    assert runs[0]["messages"] == runs[1]["messages"] and runs[0]["map_bytes"] == runs[1]["map_bytes"]
    assert sw["floor_s"] == pytest.approx(result["step"][0]["ms_per_robot_step"] * 1e-3 * 10 * sw["stepping_ticks"])


def test_merging_part(result):
    m = result["merging"]
    assert m["seeds"] == [1] and m["duration"] == 10.0 and m["robots"] == 4
    assert m["localization"] == "estimated" and m["radio_range"] == 0.6
    (row,) = m["rows"]
    for key in ("merge", "no_merge", "library_merge", "library_no_merge"):
        cell = row[key]
        assert "error" not in cell, cell.get("error")
        assert cell["never"] is (cell["all_visited_at"] is None)
        assert 0 < cell["counted_s"] <= m["duration"]
        assert cell["counted_s"] == (m["duration"] if cell["never"] else cell["all_visited_at"])
    assert row["ratio"] == pytest.approx(row["merge"]["counted_s"] / row["no_merge"]["counted_s"])
    assert row["library_ratio"] == pytest.approx(row["library_merge"]["counted_s"] / row["library_no_merge"]["counted_s"])
    assert m["median_ratio"] == row["ratio"] and m["library_median_ratio"] == row["library_ratio"]
    assert row["library_merge"]["iterations"] == 100
    # merging changes what the robots know, so the runs differ; without merging no map crosses the radio
    assert row["no_merge"]["map_bytes"] == 0 < row["merge"]["map_bytes"]
    assert all(math.isfinite(row[k]["rtf"]) for k in ("merge", "no_merge"))


def test_table_shows_every_part(result):
    text = bench_coverage.format_table(result)
    for needle in ("per robot (us)", "ms per robot-step", "processes", "inproc", "same digest over processes and in one process: yes",
                   "merging pays", "median ratio merge / no merge", "target <= 0.6", "counted as the duration"):
        assert needle in text, needle
