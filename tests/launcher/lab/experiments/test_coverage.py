"""The §6.3 experiment with a fixed seed: the outcomes the thesis reports (Figs. 57-61)."""

import json

import pytest

from beaconswarm.launcher.lab.experiments import coverage as experiment
from beaconswarm.agents.coverage.voronoi import hexagonal_bound


@pytest.fixture(scope="module")
def metrics(tmp_path_factory):
    out = tmp_path_factory.mktemp("coverage")
    m = experiment.run(out, seed=0, lloyd_restarts=2, lloyd_grid=100)
    return out, m


def test_metrics_file_and_figures(metrics):
    out, m = metrics
    assert json.loads((out / "metrics.json").read_text()) == json.loads(json.dumps(m))
    for key in ("gradient", "F2", "F3", "bound_t_star", "lloyd"):
        assert key in m
    assert set(m["lloyd"]) == {"4", "16", "64"}
    assert {"final_F", "converged_to"} <= set(m["gradient"])
    for name in ("gradient_paths", "weight_attenuated", "rhat_F3", "rhat_gradient_robot1", "exploration_paths", "visit_graph", "visited_cells", "lloyd", "mixed"):
        assert (out / f"{name}.png").stat().st_size > 5000
    table = experiment.format_table(m)
    assert "F3" in table and "N*H" in table


def test_local_gradient_stops_at_local_maxima_and_misses_the_global_one(metrics):
    _, m = metrics
    configurations = m["gradient"]["configurations"]
    for c in configurations:
        assert c["stopped"]
        assert max(c["distance_to_it"]) < 0.06  # each robot sits on a local maximum of F
        assert c["nearest_local_maximum"][0] != c["nearest_local_maximum"][1]  # two different ones
    # from at least one start the global maximum (0.8, 0.8) is never reached
    assert any(not any(c["reached_global"]) for c in configurations)
    assert len(m["single_robot_local_maxima"]) == 3


def test_f2_and_f3_visit_every_cell_within_the_bound_and_f3_travels_less(metrics):
    _, m = metrics
    for name in ("F2", "F3"):
        assert m[name]["all_visited_at"] is not None
        assert m[name]["all_visited_at"] <= m["bound_t_star"]
        assert m[name]["all_visited_at"] <= m["bound_t_star_with_travel"][name]
        assert m[name]["model_known_fraction"] == 1.0  # visiting every cell sensed all of Omega
        assert all(v > 0 for v in m[name]["visits"])
    assert m["F3"]["travel"] < m["F2"]["travel"]
    # two robots merging maps on encounter finish sooner, and each ends up knowing every visit
    team = m["F3_two_robots"]
    assert team["all_visited_at"] < m["F3"]["all_visited_at"]
    assert team["visited_known_to_each"] == [m["F3"]["cells"]] * 2 and team["merge_commutes"]
    # Eq. 41 (F1), whose interest does not grow, settles on a peak and leaves cells unvisited
    assert m["F1"]["all_visited_at"] is None and m["F1"]["visited_cells"] < m["F1"]["cells"]


def test_second_fig56_weight_is_attenuated_where_the_neighbour_is(metrics):
    """Robot 1 ends its first local-gradient run on P2; with a neighbour placed on P2 (within D)
    the weight R-hat (1 - p_k) drawn in weight_attenuated.png has its minimum there."""
    _, m = metrics
    a = m["attenuation"]
    assert a["distance"] < a["D"] and a["neighbour"] == [0.4, 0.5]
    assert a["rhat_at_peak"] > 0.95 * a["rhat_disk_max"]
    assert a["weight_at_peak"] < 1e-3 * a["rhat_at_peak"]
    assert a["weight_at_peak"] <= a["weight_disk_min"] + 1e-3 * a["rhat_at_peak"] < a["weight_disk_max"]


def test_lloyd_anchors(metrics):
    _, m = metrics
    for n, nh in m["lloyd"].items():
        assert nh == pytest.approx(1 / 6, rel=0.03), n
        assert nh >= hexagonal_bound()


def test_mixed_coverage_meets_the_threshold(metrics):
    _, m = metrics
    assert m["mixed"]["min_coverage_informative"] >= m["mixed"]["C_th"]
    assert 0 < m["mixed"]["residual_mass_fraction"] < 1
    # the robots take the less informative rest of the mission space
    assert all(r <= m["mixed"]["R_MIN"] for r in m["mixed"]["R_hat_at_robots"])


def test_bad_options_raise(tmp_path):
    with pytest.raises(ValueError, match="iterations"):
        experiment.run(tmp_path, seed=0, iterations=0)
