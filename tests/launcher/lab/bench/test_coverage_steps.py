"""Smoke run of ``swarm bench coverage --quick``: structure and the linear-in-N cost model."""

from beaconswarm.launcher.lab.bench import _coverage_steps as bench


def test_quick_bench_structure_and_linear_local_gradient():
    result = bench.run(quick=True)
    assert [r["N"] for r in result["gradient"]] == [10, 30, 100]
    for row in result["gradient"]:
        assert row["local_s"] > 0
    checked = [r for r in result["gradient"] if "dense_s" in r]
    assert checked and all(r["max_abs_difference"] < 1e-9 for r in checked)  # local == dense
    work = [r["local_work_per_robot"] for r in result["gradient"]]
    # fixed density: the evaluations per robot level off (border robots have fewer neighbours)
    assert work[2] / work[1] < 1.5
    assert result["local_per_robot_ratio_largest_to_smallest"] < 10  # loose: the timing is noisy
    assert all(r["same_result"] for r in result["lloyd"])
    assert "per robot" in bench.format_table(result)
