"""``launcher.lab.experiments.thesis`` (``swarm experiment thesis``) in quick mode, run once into a temporary folder.

The report must list every chapter-6 figure (40-61) with an allowed verdict, give a reason for
every verdict but "reproduced", link only figures that exist, and its numbers must be the ones a
direct call of the science functions gives (checked independently for a few of them).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from beaconswarm.launcher.lab.experiments import thesis as rep
from beaconswarm.launcher.lab.thesis import claim, coverage


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("thesis")
    return out, rep.run(out, seed=0, quick=True)


def claims(result) -> dict[str, dict]:
    return {c["figure"]: c for c in result["claims"]}


SECTION_LABELS = ["§3.5.3", "App. A", "§4.3.1", "§5.4", "§5.5.2"]


def test_every_chapter6_figure_appears_once_with_its_sub_letters(report):
    _, result = report
    every = [c["figure"] for c in result["claims"]]
    assert len(every) == len(set(every))
    # section claims (no ch. 6 figure) come last, labelled by their section, with no figure number
    sections = [c for c in result["claims"] if c["kind"] == "section"]
    assert [c["figure"] for c in sections] == SECTION_LABELS == every[-len(SECTION_LABELS):]
    assert all(c["number"] is None and rep.figure_number(c["figure"]) is None for c in sections)
    labels = [c["figure"] for c in result["claims"] if c["kind"] == "figure"]
    assert all(re.fullmatch(r"\d+([a-z]| \(2nd\))?", label) for label in labels)
    numbers = {rep.figure_number(label) for label in labels}
    assert set(range(40, 62)) <= numbers
    for n in range(40, 62):
        suffixes = [label[len(str(n)):] for label in labels if rep.figure_number(label) == n]
        # the bare number once, or its sub-letters only, or (a duplicated caption) the number and "(2nd)"
        lettered = suffixes and all(re.fullmatch("[a-z]", s) for s in suffixes)
        assert suffixes in ([""], ["", " (2nd)"]) or lettered, (n, suffixes)


def test_verdicts_are_allowed_and_every_non_reproduced_one_has_a_reason(report):
    _, result = report
    for c in result["claims"]:
        assert c["verdict"] in rep.VERDICTS, c["figure"]
        if c["verdict"] != "reproduced":
            assert c["reason"].strip(), c["figure"]
        assert c["thesis"].strip() and c["section"].strip() and c["ours"].strip()
    assert result["counts"] == {v: sum(c["verdict"] == v for c in result["claims"]) for v in rep.VERDICTS}
    assert sum(result["counts"].values()) == len(result["claims"])


def test_json_on_disk_is_the_returned_result(report):
    out, result = report
    assert json.loads((out / rep.METRICS_FILE).read_text()) == json.loads(json.dumps(result))
    for name in rep.EXPERIMENTS:
        assert (out / name / "metrics.json").exists()


def test_report_links_only_figures_that_exist_and_lists_every_claim(report):
    out, result = report
    text = (out / rep.REPORT_FILE).read_text()
    links = re.findall(r"\]\(([^)]+)\)", text)
    assert links, "the quick run draws the coverage figures: some must be linked"
    for link in links:
        assert (out / link).is_file(), link
    rows = [line for line in text.splitlines() if line.startswith("| ") and not line.startswith("| Fig.")]
    assert [row.split("|")[1].strip() for row in rows] == [c["figure"] for c in result["claims"]]
    for c in result["claims"]:
        assert all((out / f).is_file() for f in c["figures"])
        assert not any((out / f).exists() for f in c["missing_figures"])


def test_beacon_variance_maps_are_what_variance_map_gives(report):
    from beaconswarm.agents.localization import params
    from beaconswarm.agents.localization.covariance import variance_map

    _, result = report
    xs = np.arange(0.0, 1.0 + params.MAP_STEP / 2, params.MAP_STEP)
    b = params.beacons_table1()
    medians = [float(np.median(variance_map(b, xs, xs, np.eye(3)[i] * params.BEACON_VAR, 0.0).mean)) for i in range(3)]
    c = claims(result)
    assert c["42b"]["numbers"]["medians"] == pytest.approx(medians, rel=1e-12)
    assert c["44"]["numbers"]["median_44"] == pytest.approx(float(np.median(variance_map(b, xs, xs, 0.0, 0.01).mean)), rel=1e-12)


def test_kalman_numbers_are_the_experiments_and_a_direct_replay(report):
    from beaconswarm.agents.localization import params
    from beaconswarm.launcher.lab.experiments.localization import position_errors, simulate_run

    out, result = report
    metrics = json.loads((out / "localization" / "metrics.json").read_text())
    n = claims(result)["48"]["numbers"]
    for name, value in n["rmse"].items():
        assert value == metrics["methods"][name]["rmse"]
    rng = np.random.default_rng(0)
    err = np.array([position_errors(simulate_run(rng, params.beacons_table2()))["dead_reckoning"] for _ in range(metrics["runs"])])
    assert n["replayed_rmse_dead_reckoning"] == pytest.approx(float(np.sqrt(np.mean(err**2))), rel=1e-12)
    assert n["replayed_rmse_dead_reckoning"] == pytest.approx(metrics["methods"]["dead_reckoning"]["rmse"], rel=1e-12)


def test_cells_visited_by_iteration_100_is_what_simulate_gives(report):
    from beaconswarm.agents.coverage import params as P
    from beaconswarm.agents.coverage.density import thesis_density
    from beaconswarm.agents.coverage.robot import CoverageContext
    from beaconswarm.agents.coverage.simulate import simulate
    from beaconswarm.agents.coverage.space import MissionSpace, grid
    from beaconswarm.agents.coverage.voronoi import tessellate

    _, result = report
    space = MissionSpace.unit_square()
    g = grid(space, P.DEFAULT.grid_spacing)
    tess = tessellate(g, P.DEFAULT.exploration.cells, np.random.default_rng(0), P.DEFAULT.exploration.lloyd_iterations)
    run = simulate([P.EXPLORATION_START], CoverageContext(space, g, tess, P.DEFAULT, "F3"), thesis_density, 100)
    visited = len({int(v) for v in run.visits[:, 0] if v >= 0})
    assert claims(result)["59"]["numbers"]["visited_at_100"] == visited
    assert claims(result)["58b"]["numbers"]["same_cells_as_experiment"] is True


def test_triangle_grid_numbers_are_the_deployment_experiments(report):
    out, result = report
    metrics = json.loads((out / "deployment" / "metrics.json").read_text())
    n = claims(result)["50"]["numbers"]
    assert n["grid_mean"] == metrics["selection"]["best"]["mean_variance"]
    assert n["algorithm5_regrown_matches"] is True


def test_section_claims_have_allowed_verdicts_and_the_direct_calls_numbers(report):
    from dataclasses import replace

    from beaconswarm.agents.coverage.params import DEFAULT, MotionParams, RadioEnergyParams
    from beaconswarm.agents.coverage.tradeoff import tradeoff_curve
    from beaconswarm.agents.deployment import params as DP
    from beaconswarm.agents.deployment.patterns import coverage_density, quality_versus_density
    from beaconswarm.agents.localization.quadrotor import monte_carlo

    _, result = report
    c = claims(result)
    for label in SECTION_LABELS:
        assert c[label]["verdict"] in ("reproduced", "differs"), label
        assert c[label]["figures"] == [] and c[label]["missing_figures"] == []
    sizes = rep.QUICK_OPTIONS["sections"]
    q = c["§3.5.3"]["numbers"]
    assert q["runs"] == sizes["quadrotor_runs"] < rep.FULL_OPTIONS["sections"]["quadrotor_runs"] == 300
    assert q["rmse"] == pytest.approx(monte_carlo(sizes["quadrotor_runs"], seed=0).rmse, rel=1e-12)
    t = c["App. A"]["numbers"]
    curve = tradeoff_curve(sizes["omega2"], np.array([[0.3, 0.35], [0.55, 0.5], [0.7, 0.7], [0.25, 0.7]]), 1.0,
                           sizes["ascent_steps"], energy=RadioEnergyParams(gamma=0.02, beta=1.0, n=2, eta=0.02),
                           params=replace(DEFAULT, motion=MotionParams(max_step=0.04, gain=0.1)))
    assert t["omega2"] == list(sizes["omega2"])
    assert t["F"] == pytest.approx(curve.F.tolist(), rel=1e-12) and t["G"] == pytest.approx(curve.G.tolist(), rel=1e-12)
    assert all(f"w2 {w:g}: F {f:.3f}" in c["App. A"]["ours"] for w, f in zip(curve.omega2, curve.F))
    p = c["§4.3.1"]["numbers"]
    assert p["coverage_density"][0] == coverage_density("triangle", DP.D_MAX)
    direct = quality_versus_density(densities=(claim.PATTERN_DENSITY,), per_side=claim.PATTERN_SAMPLES)
    assert p["U"] == pytest.approx(direct.U[:, 0].tolist(), rel=1e-12)
    # the verdicts follow the stated tests on those numbers
    assert (c["§3.5.3"]["verdict"] == "reproduced") == (q["rmse"]["ekf"] < min(q["rmse"]["dead_reckoning"], q["rmse"]["total"]))
    assert (c["App. A"]["verdict"] == "reproduced") == bool(np.all(np.diff(curve.F) <= 0) and np.all(np.diff(curve.G) <= 0))
    a = c["§5.4"]["numbers"]
    assert a["iterations"] == sizes["explore_iterations"]
    assert (c["§5.4"]["verdict"] == "reproduced") == all(
        a["adaptive"][s]["rank_per_area"] > a["uniform"][s]["rank_per_area"] for s in ("F2", "F3"))
    m = c["§5.5.2"]["numbers"]
    assert m["F_residual_controller_over_greedy"] == pytest.approx(m["F_residual_controller"] / m["F_residual_robots"], rel=1e-9)


def test_second_fig56_needs_its_figure(report):
    out, result = report
    c = claims(result)["56 (2nd)"]
    assert "coverage/weight_attenuated.png" in c["figures"] and (out / "coverage" / "weight_attenuated.png").is_file()
    assert c["numbers"]["figure_drawn"] is True
    missing = dict(c["numbers"], figure_drawn=False)
    assert coverage.judge_56b(missing).verdict == "differs" and "missing" in coverage.judge_56b(missing).reason
    assert coverage.judge_56b(c["numbers"]).verdict == c["verdict"]


def test_format_table_has_the_counts_and_one_line_per_figure(report):
    _, result = report
    table = rep.format_table(result).splitlines()
    assert table[0].startswith("thesis reproduction: ")
    assert all(f"{n} {v}" in table[0] for v, n in result["counts"].items())
    labels = [f"Fig. {c['figure']} " if c["kind"] == "figure" else f"{c['figure']} " for c in result["claims"]]
    assert len(table) == 1 + len(labels) and all(line.startswith(label) for line, label in zip(table[1:], labels))


def test_a_verdict_outside_the_set_or_without_a_reason_is_refused(tmp_path):
    ctx = rep.Context(tmp_path, 0, {}, {})
    bad = rep.Claim("99", "-", "-", lambda ctx: {}, lambda n: rep.Finding("differs", "-", " "))
    with pytest.raises(ValueError, match="needs a reason"):
        rep.evaluate(bad, ctx)
    odd = rep.Claim("99", "-", "-", lambda ctx: {}, lambda n: rep.Finding("maybe", "-", "why"))
    with pytest.raises(ValueError, match="not in"):
        rep.evaluate(odd, ctx)
