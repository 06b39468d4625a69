"""Our own algorithms under scripted faults, written as a user writes a fault-injection test (the
package's ``swarm`` fixture): localization with a displaced beacon, with 30 % of the beacons
killed and after a cold restart; the designers' consensus when a designer dies; coverage maps
after a partition."""

from __future__ import annotations

import msgspec
import numpy as np

import beaconswarm.agents.scenario as scn
from beaconswarm.launcher import scenarios


def after(rows: np.ndarray, t: float) -> np.ndarray:
    return rows[rows[:, 0] >= t - 1e-9]


def test_a_displaced_beacon_is_refused_by_the_robot_that_can_tell(swarm):
    # r2 sees all four beacons: its bearings over-determine its pose, and b1's contradict the
    # rest. The same run without the integrity check, for comparison: the gate alone rejects
    # the biased fixes, then resets onto them (they agree with each other). Measured: worst
    # error after the move 0.19 m with the check, 0.64 m without.
    faults = ["displace:b1@3,by=[0.2,0]"]
    view = swarm("demo", faults=faults)
    demo = scenarios.demo()
    unchecked = swarm(msgspec.structs.replace(demo, localization=msgspec.structs.replace(demo.localization, integrity=False)),
                      faults=faults)
    refused = view.events("r2", "fix_inconsistent")
    assert len(refused) >= 20 and min(e.sim_s for e in refused) >= 3.0
    assert all("b1" in e.data["beacons"] for e in refused)
    worst, worst_unchecked = (after(v.error("r2"), 3.0)[:, 1].max() for v in (view, unchecked))
    assert worst < 0.5 * worst_unchecked, (worst, worst_unchecked)
    assert not unchecked.events("r2", "fix_inconsistent")
    assert not swarm("demo").events("r2", "fix_inconsistent")  # no false alarm without the fault


def test_localization_continues_after_30_percent_of_the_beacons_are_killed(swarm):
    grid = [(x, y) for x in (0.1, 0.4, 0.7, 0.95) for y in (0.1, 0.5, 0.9)][:10]
    demo = scenarios.demo()
    beacons = tuple(scn.Beacon(id=f"b{i}", position=p, variance=1e-4) for i, p in enumerate(grid))
    s = msgspec.structs.replace(demo, name="ten", beacons=beacons, duration=12.0)
    view = swarm(s, faults=["kill:b1@4", "kill:b4@4", "kill:b7@4"])
    assert {c.process for c in view.crashes()} == {"b1", "b4", "b7"}
    for robot in view.robots:
        error = after(view.error(robot), 4.0)
        assert len(error) > 0 and error[:, 1].max() < 0.1, (robot, error[:, 1].max())
    # fixes keep being fused after the kill, from the beacons left
    from beaconswarm.recordings import reader

    fused = {r: 0 for r in view.robots}
    for d in reader.messages(view.path):
        m = d.message.state if d.key.split("/")[2] == "done" else None
        if m is not None and m.kind == "robot" and m.updated and m.sim_ns >= 4e9:
            fused[m.id] += 1
    assert all(n >= 5 for n in fused.values()), fused


def test_a_restarted_robot_relocalizes(swarm):
    view = swarm("demo", faults=["restart:r1@5,down=0.5"])
    error = view.error("r1")
    cold = after(error, 5.5)
    assert cold[0, 1] > 0.3  # the fresh process believes it is at its start
    resets = [e.sim_s for e in view.events("r1", "filter_reset")]
    assert resets and resets[0] > 5.5
    assert after(error, resets[0] + 1.0)[:, 1].max() < 0.1  # found again, and kept
    assert "r1" in view.alive_at_end()


def test_the_consensus_survives_a_killed_designer(swarm):
    # a dies at 0.7 s, inside its first agreements: without presuming it dead, every claim near it
    # waited for its vote and the growth stopped at one beacon
    view = swarm("deploy", faults=["kill:a@0.7"], duration=20.0)
    d = view.summary["deployment"]
    assert d["placed"] >= 10 and d["disagreements"] == 0, d
    dead = {e.data["beacon"] for e in view.events(kind="presumed_dead")}
    assert dead == {"a"}
    assert view.result.recording_complete and not view.result.problems()


def test_coverage_maps_converge_after_a_partition_and_a_cold_restart(swarm):
    # r1 restarts at 30 s with an empty map: its peers had its acknowledgement of their maps and
    # sent only what changed since; before the exchange restarted from a cold peer's ack, r1's
    # map never caught up (maps_agree False at 45 s)
    view = swarm("explore_partition", faults=["restart:r1@30,down=0.5"])
    left, right = {"r1", "r2"}, {"r3", "r4"}
    across = [d for d in view.decisions() if {d.src, d.dst} & left and {d.src, d.dst} & right]
    during = [d for d in across if 50 <= d.tick < 250]
    assert during and all(d.outcome in ("partition", "out_of_range") for d in during)
    assert any(d.outcome == "delivered" for d in across if d.tick >= 250)
    assert view.summary["coverage"]["maps_agree"]["all"]
    assert [j["id"] for j in view.summary["lifecycle"]["joined"]] == ["r1"]
