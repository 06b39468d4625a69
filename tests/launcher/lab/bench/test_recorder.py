"""Smoke run of the recorder benchmark: both sides measured, nothing lost."""

from beaconswarm.launcher.lab.bench._recorder import format_table, recorder_throughput


def test_recorder_throughput_smoke():
    result = recorder_throughput(publishers=2, seconds=0.3)
    assert result["recorder"]["published"] == result["bare"]["published"] > 0
    assert result["lost"] == result["recorder"]["lost"] == result["bare"]["lost"] == 0
    assert result["recorder_msgs_per_s"] > 0 and result["bare_msgs_per_s"] > 0
    assert result["ratio"] == result["recorder_msgs_per_s"] / result["bare_msgs_per_s"]
    assert "ratio recorder / bare" in format_table(result)
