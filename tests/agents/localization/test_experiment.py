"""The localization experiment: metrics.json layout and the thesis's expected outcome."""

import json

import numpy as np

from agents.localization import experiment
from agents.localization.params import SLIP_STEPS


def test_covariance_triggered_ekf_beats_dead_reckoning_and_total(tmp_path):
    metrics = experiment.run(tmp_path, seed=1, runs=100)
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk["runs"] == 100
    m = on_disk["methods"]
    for name in ("dead_reckoning", "total", "ekf_error_trigger", "ekf_covariance_trigger"):
        assert {"rmse", "final_error"} <= set(m[name])
    assert m["ekf_covariance_trigger"]["rmse"] < m["dead_reckoning"]["rmse"]
    assert m["ekf_covariance_trigger"]["rmse"] < m["total"]["rmse"]
    # intermittent: far fewer updates than steps, but some
    assert 1 <= m["ekf_covariance_trigger"]["updates"] < 30
    assert m["ekf_error_trigger"]["updates"] >= 1
    for name in metrics["figures"]:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "best_method" in metrics["multi_beacon"]
    assert "localization" in experiment.format_table(metrics)


def test_wheel_slip_hurts_dead_reckoning_not_total():
    from agents.localization.params import beacons_table2

    slip = experiment.position_errors(experiment.simulate_run(np.random.default_rng(3), beacons_table2(), slip=True))
    clean = experiment.position_errors(experiment.simulate_run(np.random.default_rng(3), beacons_table2(), slip=False))
    after = SLIP_STEPS[-1]
    assert slip["dead_reckoning"][after:].mean() > clean["dead_reckoning"][after:].mean() + 0.1
    np.testing.assert_array_equal(slip["total"], clean["total"])
