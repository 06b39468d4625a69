"""``swarm bench replay --quick``: both ways deliver every message (the speeds are the bench's to print)."""

from beaconswarm.launcher.lab.bench import replay as bench_replay


def test_replay_and_bare_publisher_both_deliver_every_message():
    result = bench_replay.run(quick=True)
    # the replay's messages and its clock (one per simulated time), then the bare publisher's messages
    assert result["received"] > 2 * result["messages"] > 0
    assert result["replay_rtf"] > 0 and result["bare_rtf"] > 0
    assert "target >= 50" in bench_replay.format_table(result)
