import json
import math

import pytest

from beaconswarm.launcher.lab.bench import _design as bench
from beaconswarm.launcher.lab.experiments import deployment as experiment
from beaconswarm.agents.deployment.growth import STRATEGIES


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("deployment")
    # coarser maps and a smaller budget than the CLI (100 x 100, 150) to stay fast
    return out, experiment.run(out, seed=0, per_side=40, budget=60)


def _u(m):
    return math.inf if m["U"] is None else m["U"]


def test_metrics_file_has_every_strategy(result):
    out, metrics = result
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk == metrics
    assert set(metrics["strategies"]) == set(STRATEGIES)
    for m in metrics["strategies"].values():
        assert {"beacons", "U", "mean_variance", "fraction_below_0.1", "max_hops"} <= set(m)
    for name in ("variance_maps", "algorithm5_steps", "quality_vs_beacons", "consensus_traces", "selection", "hops"):
        assert (out / f"{name}.png").stat().st_size > 10_000


def test_algorithm5_beats_random_and_max_with_the_same_beacons(result):
    _, metrics = result
    matched = metrics["matched"]["strategies"]
    n = metrics["matched"]["beacons"]
    assert n == metrics["strategies"]["algorithm5"]["beacons"]
    a5 = matched["algorithm5"]
    assert a5["covered"] == 1.0
    for rival in ("random", "max"):
        assert matched[rival]["beacons"] == n
        assert _u(a5) < _u(matched[rival])
        assert a5["fraction_below_0.1"] > matched[rival]["fraction_below_0.1"]
        assert a5["mean_variance"] < matched[rival]["mean_variance"]


def test_self_configured_candidates_avoid_the_circle(result):
    _, metrics = result
    for alg in ("algorithm4", "algorithm5"):
        c = metrics["candidates"][alg]
        assert c["designs"] >= 20
        assert c["min_distance_to_circle"] > 0.05 * metrics["parameters"]["d_max"]


def test_the_triangle_lattice_is_the_density_minimum(result):
    _, metrics = result
    s = metrics["strategies"]
    grid, lattice = s["triangle_grid"], s["equilateral"]
    assert grid["covered"] == lattice["covered"] == 1.0
    for name, m in s.items():
        if m["covered"] == 1.0 and name != "equilateral":
            assert grid["beacons"] <= m["beacons"] + 2, name  # at most the border's slack
            # grown pair by pair (Figs. 52-53), the lattice with its border clipped needs fewer still
            assert lattice["beacons"] < m["beacons"], name
    # what the extra beacons buy: the adaptive designs are better localized
    assert s["algorithm5"]["fraction_below_0.1"] > grid["fraction_below_0.1"]


def test_best_selection_beats_closest_at_the_borders(result):
    _, metrics = result
    sel = metrics["selection"]
    assert sel["best"]["fraction_below_0.1"] > sel["closest"]["fraction_below_0.1"]
    assert sel["best"]["mean_variance"] < sel["closest"]["mean_variance"]


def test_consensus_agrees_exactly_under_loss(result):
    _, metrics = result
    for p in ("0", "0.2", "0.5"):
        c = metrics["consensus"][p]
        assert c["max_disagreement"] <= 1e-9
        assert c["max_error_from_average"] <= 1e-9
    assert metrics["consensus"]["0.5"]["naive_mean_error_from_average"] > 0.01
    assert metrics["consensus"]["0.5"]["mean_ticks"] > metrics["consensus"]["0"]["mean_ticks"]


def test_uncertainty_grows_with_hops(result):
    _, metrics = result
    mc = metrics["hops"]["monte_carlo_algorithm5"]
    hops = sorted(int(h) for h in mc)
    first, last = mc[str(hops[1])], mc[str(hops[-1])]
    assert hops[-1] >= 5
    assert last["empirical_mse"] > 2 * first["empirical_mse"]
    assert mc["0"]["empirical_mse"] == pytest.approx(mc["0"]["predicted"], rel=0.2)


def test_format_table_lists_strategies(result):
    _, metrics = result
    table = experiment.format_table(metrics)
    for name in STRATEGIES:
        assert name in table


def test_bench_quick_smoke():
    r = bench.run(quick=True)
    for alg in ("algorithm4", "algorithm5"):
        assert r[f"algorithm{alg[-1]}"]["design_ms"] > 0
        assert r[f"algorithm{alg[-1]}"]["evaluations"] > 100
        # the coarse-to-fine design is at least as good as the brute-force lattice
        assert r[alg]["objective"] <= r[alg]["brute_force_objective"] * (1 + 1e-4)
    assert r["experiment_s"] > 0
    assert "algorithm5" in bench.format_table(r)
