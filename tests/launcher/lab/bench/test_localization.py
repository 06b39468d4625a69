"""Smoke run of ``swarm bench localization --quick``: structure and self-consistency, no timing thresholds."""

from beaconswarm.launcher.lab.bench import localization as bench


def test_quick_bench_reports_ratios_measured_side_by_side():
    result = bench.run(quick=True)
    assert result["total_numpy_blocked_s"] > 0 and result["total_numpy_unblocked_s"] > 0
    assert result["total_ratio_unblocked_to_blocked"] == result["total_numpy_unblocked_s"] / result["total_numpy_blocked_s"]
    assert result["variance_map_points"] == 300 * 300
    text = bench.format_table(result)
    assert "ToTal" in text and "variance map" in text
