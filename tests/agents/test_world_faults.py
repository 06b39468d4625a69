"""Every fault kind in one process (the same cores as the multi-process run): what it does,
against the same run without it, and the same digest twice for the same scenario, faults and seed.

Runs use the package's own pytest plugin (``swarm`` fixture, :mod:`launcher.testing`).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from beaconswarm.bus import keys
from beaconswarm.launcher import scenarios
from beaconswarm.recordings import reader

DURATION = 6.0
DT = 0.1


def messages_of(view, kind: str) -> list:
    """Every decoded message of one key kind, in log-time order."""
    return [d.message for d in reader.messages(view.path) if d.key.split("/")[2] == kind]


def by_tick(view, kind: str, agent: str) -> dict[int, object]:
    return {m.tick: m for m in messages_of(view, kind) if getattr(m, "agent", getattr(m, "id", None)) == agent}


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """The demo without faults (the reference every fault is compared with)."""
    from beaconswarm.launcher.testing import run

    return run("demo", tmp_path_factory.mktemp("plain") / "plain.mcap", duration=DURATION)


def twice(swarm, faults):
    """The run with ``faults``, and its digest equal to a second run's (the determinism contract)."""
    first = swarm("demo", faults=faults, duration=DURATION)
    second = swarm("demo", faults=faults, duration=DURATION)
    assert first.digest == second.digest
    assert first.result.recording_complete and not first.result.problems()
    return first


def test_kill_takes_the_agent_out_at_its_tick(swarm, plain):
    view = twice(swarm, ["kill:b2@2"])
    assert [(f.kind, f.agent, f.sim_s) for f in view.faults()] == [("kill", "b2", 2.0)]
    assert [(c.verb, c.process, c.sim_s) for c in view.crashes()] == [("killed", "b2", 2.0)]
    # b2 (a beacon, woken when asked) answered before tick 20 and never again; no Stats (a
    # killed process sends none), though the plain run's b2 answers after tick 20
    dones = [m.tick for m in messages_of(view, keys.DONE) if m.agent == "b2"]
    assert dones and max(dones) < 20
    assert max(m.tick for m in messages_of(plain, keys.DONE) if m.agent == "b2") > 20
    assert not [m for m in messages_of(view, keys.STATS) if m.process == "b2"]
    assert "b2" not in view.alive_at_end() and {"b1", "b3", "b4", "r1", "r2"} <= view.alive_at_end()
    # nobody hears from b2 after the kill
    assert not [d for d in view.decisions(src="b2") if d.tick > 20]


def test_restart_brings_a_fresh_process_with_cold_state(swarm):
    view = twice(swarm, ["restart:r1@2,down=0.5"])
    joins = messages_of(view, keys.JOIN)
    assert [(j.id, j.tick) for j in joins] == [("r1", 25)]
    hellos = [m for m in messages_of(view, keys.HELLO) if m.id == "r1"]
    assert len(hellos) == 2
    states = view.states("r1")
    after = states[states[:, 0] >= 2.5 - 1e-9]
    first = after[0]
    demo_pose = scenarios.demo().robots[0].pose
    # cold state: the fresh process believes it is at its scenario pose, where it is not
    assert np.allclose(first[1:4], demo_pose, atol=0.05)
    truth = view.truth("r1")
    true_then = truth[np.argmin(abs(truth[:, 0] - first[0]))]
    assert np.hypot(*(true_then[1:3] - first[1:3])) > 0.1
    assert not any(s_ > 2.0 and s_ < 2.5 - 1e-9 for s_ in states[:, 0])  # down: no state while gone
    assert "r1" in view.alive_at_end()


def test_raise_records_the_traceback_and_the_crash(swarm):
    view = twice(swarm, ["raise:r2@2,message=boom"])
    (event,) = view.events("r2", "exception")
    assert event.data["type"] == "InjectedFault" and event.data["message"] == "boom"
    assert event.data["frames"][0].startswith("bus/lockstep.py:") and event.tick == 20
    verbs = {(c.verb, c.process) for c in view.crashes()}
    assert verbs == {("exited", "r2"), ("crashed", "r2")}
    assert view.result.expected_crashes == ["r2"] and not view.result.problems()
    assert "r2" not in view.alive_at_end()


def test_displace_moves_the_truth_not_the_belief(swarm, plain):
    view = twice(swarm, ["displace:b1@3,by=[0.1,-0.05]"])
    before, after = view.truth("b1")[0], view.truth("b1")[-1]
    assert after[0] == pytest.approx(3.0) and np.allclose(after[1:3] - before[1:3], [0.1, -0.05])
    # the beacon's own belief (its State) and what it tells robots are unchanged
    assert np.allclose(view.states("b1")[:, 1:3], plain.states("b1")[:, 1:3])
    # robots' bearings to b1 now point at the moved beacon: different from the plain run from tick 30 on
    bearings = {t: m for t, m in by_tick(view, keys.SENSE, "r2").items()}
    reference = by_tick(plain, keys.SENSE, "r2")
    angle = lambda m: [b.angle for b in m.bearings if b.beacon == "b1"]  # noqa: E731
    assert all(angle(bearings[t]) == angle(reference[t]) for t in range(1, 30))
    assert any(angle(bearings[t]) != angle(reference[t]) for t in range(30, 60))


def test_kidnap_jumps_the_true_pose_only(swarm):
    view = twice(swarm, ["kidnap:r2@4,pose=[0.5,0.5,1.0]"])
    truth = view.truth("r2")
    at = truth[np.isclose(truth[:, 0], 4.0)][0]
    assert np.allclose(at[1:4], [0.5, 0.5, 1.0])
    error = view.error("r2")
    just_after = error[np.isclose(error[:, 0], 4.0)][0, 1]
    assert just_after > 0.1  # the estimate did not jump


def test_blind_empties_the_readings_for_its_window(swarm, plain):
    view = twice(swarm, ["blind:r1@2,duration=1,sensor=bearings", "blind:r2@2,duration=0.5"])
    r1, r2 = by_tick(view, keys.SENSE, "r1"), by_tick(view, keys.SENSE, "r2")
    ref1 = by_tick(plain, keys.SENSE, "r1")
    assert all(not r1[t].bearings and r1[t].odometry is not None for t in range(20, 30))
    assert all(r1[t] == ref1[t] for t in range(1, 20))  # nothing changed before
    assert r1[30].bearings  # sees again after the window
    assert all(r2[t].odometry is None and not r2[t].bearings for t in range(20, 25))
    assert r2[25].bearings and r2[25].odometry is not None


def test_slip_biases_odometry_by_exactly_the_bias(swarm, plain):
    view = twice(swarm, ["slip:r1@2,duration=1,bias=[0.05,-0.01]"])
    got, ref = by_tick(view, keys.SENSE, "r1"), by_tick(plain, keys.SENSE, "r1")
    for t in range(20, 30):
        assert np.allclose(np.subtract(got[t].odometry, ref[t].odometry), [0.05, -0.01], atol=1e-12)
    assert all(got[t] == ref[t] for t in range(1, 20))


def test_jam_drops_every_link_with_an_end_in_the_circle(swarm, plain):
    # b1 at (0.65, 0.76): a jammer of 0.1 m around it silences b1 and only b1
    view = twice(swarm, ["jam@1,center=[0.65,0.76],radius=0.1,duration=3"])
    jammed = view.dropped("jam")
    assert jammed and all((d.src == "b1" or d.dst == "b1") and 10 <= d.tick < 40 for d in jammed)
    # outside the window the decisions are the plain run's
    plain_outside = [d for d in plain.decisions() if d.tick < 10]
    assert [d for d in view.decisions() if d.tick < 10] == plain_outside
    # inside the window every decision involving b1 is a jam drop
    assert all(d.outcome == "jam" for d in view.decisions() if 10 <= d.tick < 40 and "b1" in (d.src, d.dst)
               and d.outcome != "out_of_range")


def test_corrupt_damages_what_the_link_delivers_and_the_receiver_counts_it(swarm):
    view = twice(swarm, ["corrupt@0.5,sender=r1,duration=5"])
    damaged = defaultdict(int)
    for d in view.decisions(src="r1"):
        if d.outcome == "delivered" and 5 <= d.tick < 55 and d.due is not None and d.due <= 60:
            damaged[d.dst] += d.copies
    assert sum(damaged.values()) > 0
    stats = {m.process: m for m in messages_of(view, keys.STATS)}
    for receiver, n in damaged.items():
        assert stats[receiver].malformed == n  # each damaged copy is one malformed message, dropped


def entries_without_faults(view) -> list:
    """The digest's entries but the fault records (and the world's count of them)."""
    import json

    from beaconswarm.recordings.digest import canonical_entries

    out = []
    for sim_ns, key, payload in canonical_entries((r.sim_ns, r.key, r.data) for r in reader.records(view.path)):
        if key.startswith("control/fault"):
            continue
        if key == "stats/world":
            stats = json.loads(payload)
            stats["published"].pop("control/fault", None)
            payload = json.dumps(stats, sort_keys=True).encode()
        out.append((sim_ns, key, payload))
    return out


def test_hang_and_slow_change_nothing_but_their_records(swarm, plain):
    view = twice(swarm, ["hang:r1@1,wall=0.2", "slow:r2@1,duration=0.3,ms=20"])
    assert [f.kind for f in view.faults()] == ["hang", "slow"]
    assert entries_without_faults(view) == entries_without_faults(plain)


def test_a_fault_on_an_agent_already_gone_is_recorded_as_not_applied(swarm):
    view = twice(swarm, ["kill:b2@1", "kill:b2@3", "raise:r2@1", "slow:r2@2,duration=1,ms=1", "displace:b2@2,by=[0.1,0]"])
    details = {(f.kind, f.agent, f.sim_s): f.detail for f in view.faults()}
    assert details[("kill", "b2", 1.0)] == "b2 at tick 10"
    assert details[("kill", "b2", 3.0)].endswith("not applied: b2 is down already")
    assert details[("slow", "r2", 2.0)].endswith("not applied: r2 is not in the run at tick 20")
    # a killed beacon's body is still there (robots still see it): it can be moved
    assert "true pose [0.65, 0.240192, 0.0] -> [0.75, 0.240192, 0.0]" in details[("displace", "b2", 2.0)]
