"""The localization experiment: metrics.json layout and the thesis's expected outcome."""

import json

import numpy as np

from beaconswarm.launcher.lab.experiments import localization as experiment
from beaconswarm.agents.localization.params import SLIP_STEPS, beacons_table2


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
    assert 0.0 <= m["ekf_covariance_trigger"]["worse_than_dead_reckoning_before_slip"] <= 0.03
    assert "localization" in experiment.format_table(metrics)


def test_wheel_slip_hurts_dead_reckoning_not_total():
    from beaconswarm.agents.localization.params import beacons_table2

    slip = experiment.position_errors(experiment.simulate_run(np.random.default_rng(3), beacons_table2(), slip=True))
    clean = experiment.position_errors(experiment.simulate_run(np.random.default_rng(3), beacons_table2(), slip=False))
    after = SLIP_STEPS[-1]
    assert slip["dead_reckoning"][after:].mean() > clean["dead_reckoning"][after:].mean() + 0.1
    np.testing.assert_array_equal(slip["total"], clean["total"])


def _worse_before_slip(runs: int, seed: int) -> int:
    rng = np.random.default_rng(seed)
    beacons = beacons_table2()
    return sum(experiment.excess_over_dead_reckoning(experiment.simulate_run(rng, beacons)) > experiment.WORSE_MARGIN
               for _ in range(runs))


def test_covariance_triggered_ekf_is_rarely_worse_than_dead_reckoning_before_the_slip():
    """Thesis Sec. 6.1.3: near the circle, trust odometry. Measured, 1000 runs, seed 7: 0 runs
    more than 0.1 m worse than dead reckoning before the slip (first-order R and every rejection
    counting towards a reset: 86 / 1000; seed 0, 300 runs: 37 / 300)."""
    runs = 1000
    assert _worse_before_slip(runs, seed=7) <= 0.01 * runs


def test_the_old_rules_fail_the_same_figure(monkeypatch):
    """The figure can fail: with the first-order covariance and the unguarded reset, ~9-12 %."""
    from beaconswarm.agents.localization import ekf, total_covariance

    monkeypatch.setattr(experiment, "total_covariance_unscented", total_covariance)
    init = ekf.IntermittentEKF.__init__

    def unguarded(self, *args, **kwargs):
        kwargs.setdefault("reset_precision", None)
        init(self, *args, **kwargs)

    monkeypatch.setattr(ekf.IntermittentEKF, "__init__", unguarded)
    assert _worse_before_slip(200, seed=0) > 0.05 * 200
