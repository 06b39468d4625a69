"""``recordings.view.RunView``: a real demo recording viewed and checked against what the mcap
package itself reads from the file, and against ``inspect.summarize`` / ``digest``; a synthetic
recording for the control plane (faults, crashes, kills), events and agents that stop short."""

import json
import math
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

import beaconswarm.agents.scenario as scn
from beaconswarm.bus import codec, keys, messages
from beaconswarm.launcher import scenarios
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings.digest import digest
from beaconswarm.recordings.errors import RecordingError
from beaconswarm.recordings.inspect import summarize
from beaconswarm.recordings.view import DELIVERED, ControlRecord, Decision, FaultRecord, RunView
from beaconswarm.recordings.writer import RecordingWriter

S = 100_000_000  # one tick of 0.1 s in ns


def raw(path: Path) -> dict[str, list[tuple[int, dict]]]:
    """``kind/name`` -> ``[(log_time, payload)]`` read by the mcap package alone, CRCs checked."""
    out: dict[str, list[tuple[int, dict]]] = defaultdict(list)
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f, validate_crcs=True).iter_messages(log_time_order=False):
            out[channel.topic.split("/", 2)[2]].append((message.log_time, json.loads(message.data)))
    return out


def states_of(topics: dict[str, list[tuple[int, dict]]], agent: str) -> list[tuple[int, dict]]:
    """``agent``'s estimates, carried in its ``done`` messages, as ``(log_time, state)``."""
    return [(t, p["state"]) for t, p in topics[f"{keys.DONE}/{agent}"] if p.get("state") is not None]


def truth_of(topics: dict[str, list[tuple[int, dict]]], agent: str) -> list[tuple[int, dict]]:
    """``agent``'s rows of the world's batched ``truths``, as ``(log_time, {"pose": ...})``."""
    return [(t, {"pose": p["poses"][agent]}) for t, p in topics[keys.TRUTHS] if agent in p["poses"]]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    path = tmp_path_factory.mktemp("view") / "demo.mcap"
    s = scn.with_overrides(scenarios.demo(), duration=2.0)
    execute_inproc(s, path)
    return s, path, RunView.open(path), raw(path)


def test_agents_and_scenario_are_the_runs(demo):
    s, _path, view, _raw = demo
    assert view.beacons == scn.agent_ids(s, "beacon") and view.robots == scn.agent_ids(s, "robot")
    assert set(view.agents) == set(view.beacons) | set(view.robots)
    assert view.scenario == scn.with_behaviours(s)
    assert view.final_tick == scn.n_ticks(s)


def test_poses_are_every_recorded_truth_and_state_in_time_order(demo):
    _s, _path, view, topics = demo
    for agent in view.agents:
        truth = sorted(truth_of(topics, agent), key=lambda r: r[0])
        got = view.truth(agent)
        assert got.shape == (len(truth), 4)
        assert np.array_equal(got[:, 0], [t / 1e9 for t, _ in truth])
        assert np.array_equal(got[:, 1:], [p["pose"] for _, p in truth])
        states = sorted(states_of(topics, agent), key=lambda r: r[0])
        width = 4 if view.agents[agent] == "robot" else 3
        assert view.states(agent).shape == (len(states), width)
        assert np.array_equal(view.states(agent)[:, 1:], [p["pose"] for _, p in states])
        assert np.array_equal(view.covariances(agent), [p["covariance"] for _, p in states])
        assert view.covariances(agent).shape == (len(states), width - 1, width - 1)
    # robots move: truth every tick 0..20
    assert np.allclose(view.truth("r1")[:, 0], np.arange(21) * 0.1)


def test_error_is_the_distance_to_truth_at_the_same_sim_time(demo):
    _s, _path, view, topics = demo
    for robot in view.robots:
        truth = {t: p["pose"] for t, p in truth_of(topics, robot)}
        states = sorted(states_of(topics, robot), key=lambda r: r[0])
        error = view.error(robot)
        assert error.shape == (len(states), 2)
        for i in (0, 7, len(states) - 1):
            t, state = states[i]
            x, y = truth[t][0], truth[t][1]
            assert error[i, 0] == t / 1e9
            assert error[i, 1] == pytest.approx(math.hypot(state["pose"][0] - x, state["pose"][1] - y), abs=1e-15)


def test_radio_decisions_are_every_channel_report_entry(demo):
    _s, _path, view, topics = demo
    delivered: Counter[str] = Counter()
    dropped: Counter[tuple[str, str]] = Counter()
    for name, rows in topics.items():
        if name.startswith(f"{keys.CHANNEL}/"):
            for _t, report in rows:
                delivered[report["receiver"]] += len(report["delivered"])
                dropped.update((report["receiver"], reason) for _src, _seq, reason in report["dropped"])
    total_dropped = sum(dropped.values())
    assert len(view.decisions()) == sum(delivered.values()) + total_dropped > 0
    assert view.delivered_ratio() == sum(delivered.values()) / (sum(delivered.values()) + total_dropped)
    for receiver in view.agents:
        mine = delivered[receiver] + sum(n for (r, _), n in dropped.items() if r == receiver)
        expected = delivered[receiver] / mine if mine else None
        got = view.delivered_ratio(dst=receiver)
        assert (math.isnan(got) and expected is None) or got == expected
    for reason in {reason for _, reason in dropped}:
        assert len(view.dropped(reason)) == sum(n for (_, r), n in dropped.items() if r == reason)
    assert len(view.dropped()) == total_dropped
    assert all(d.outcome == DELIVERED and d.copies >= 1 and d.due >= d.tick for d in view.decisions() if d not in view.dropped())
    assert math.isnan(view.delivered_ratio(src="nobody"))


def test_figures_are_inspect_and_digest(demo):
    _s, path, view, _raw = demo
    assert view.summary == summarize(path)
    assert view.metrics == view.summary["localization"]["robots"] and set(view.metrics) == set(view.robots)
    assert view.digest == digest(path) == view.summary["digest"]
    for robot in view.robots:
        assert view.metrics[robot]["rmse"] == pytest.approx(float(np.sqrt(np.mean(view.error(robot)[:, 1] ** 2))))


def test_a_clean_run_has_every_agent_alive_and_no_faults(demo):
    _s, _path, view, _raw = demo
    assert view.alive_at_end() == set(view.agents)
    assert [c.verb for c in view.controls()] == ["end", "stop"]
    assert view.controls("stop") == [ControlRecord(2.0, "stop", "", "")]
    assert view.faults() == [] and view.crashes() == [] and view.events() == []


def test_what_is_not_a_recording_raises_the_readers_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        RunView.open(tmp_path / "missing.mcap")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        RunView.open(bad)


# -- a synthetic recording ---------------------------------------------------------------------
def synthetic(path: Path) -> None:
    """Two ticks: b2 is killed by a fault at tick 1, r1 stalls, b1.1 joins; written out of order."""
    def k(kind: str, name: str | None = None) -> str:
        return keys.key("syn", kind, name)

    rows = [
        (k(keys.HELLO, "world"), 0, messages.Hello(sim_ns=0, id="world", kind="world", pid=1)),
        *[(k(keys.HELLO, a), 0, messages.Hello(sim_ns=0, id=a, kind=kind, pid=2))
          for a, kind in (("b1", "beacon"), ("b2", "beacon"), ("r1", "robot"), ("r2", "robot"))],
        (k(keys.CLOCK), 0, messages.Tick(sim_ns=0, tick=0, expected=["b1", "b2", "r1", "r2"])),
        (k(keys.CONTROL, "fault"), S, messages.Control(sim_ns=S, verb="fault", process="b2", detail="kill: b2 killed at tick 1")),
        (k(keys.CONTROL, "fault"), S, messages.Control(sim_ns=S, verb="fault", process="world", detail="partition")),
        (k(keys.CONTROL, "killed"), S, messages.Control(sim_ns=S, verb="killed", process="b2", detail="at tick 1")),
        (k(keys.JOIN, "b1.1"), S, messages.Join(sim_ns=S, tick=1, id="b1.1", kind="beacon", behaviour="static",
                                                 parent="r2", spec={}, pose=(0.5, 0.0, 0.0))),
        (k(keys.EVENT, "r2"), S, messages.Event(sim_ns=S, tick=1, agent="r2", kind="placed", data={"id": "b1.1"})),
        (k(keys.STATE, "r2"), 2 * S, messages.State(sim_ns=2 * S, tick=2, id="r2", kind="robot", pose=[0.2, 0.0, 0.0],
                                                     covariance=[[2, 0, 0], [0, 2, 0], [0, 0, 2]])),
        (k(keys.STATE, "r2"), S, messages.State(sim_ns=S, tick=1, id="r2", kind="robot", pose=[0.1, 0.0, 0.0],
                                                 covariance=[[1, 0, 0], [0, 1, 0], [0, 0, 1]])),
        (k(keys.STATE, "b1"), S, messages.State(sim_ns=S, tick=1, id="b1", kind="beacon", pose=[1.0, 1.0],
                                                 covariance=[[0.5, 0], [0, 0.5]])),
        (k(keys.TRUTH, "r2"), S, messages.Truth(sim_ns=S, tick=1, id="r2", pose=(0.1, 0.1, 0.0))),
        (k(keys.TRUTH, "r2"), 2 * S, messages.Truth(sim_ns=2 * S, tick=2, id="r2", pose=(0.2, 0.3, 0.0))),
        (k(keys.CHANNEL, "r2"), S, messages.ChannelReport(sim_ns=S, tick=1, receiver="r2", delivered=[("b1", 0, 1, 1)],
                                                           dropped=[("b2", 0, "loss"), ("r1", 0, "out_of_range")])),
        (k(keys.CONTROL, "stalled"), 2 * S, messages.Control(sim_ns=2 * S, verb="stalled", process="r1", detail="no done for tick 2")),
        (k(keys.CLOCK), 2 * S, messages.Tick(sim_ns=2 * S, tick=2, expected=["b1", "b1.1", "r2"], final=True)),
        *[(k(keys.DONE, a), 2 * S, messages.Done(sim_ns=2 * S, tick=2, agent=a)) for a in ("b1", "b1.1", "r2")],
        (k(keys.DONE, "r1"), S, messages.Done(sim_ns=S, tick=1, agent="r1")),
        (k(keys.CONTROL, "exited"), 0, messages.Control(sim_ns=0, verb="exited", process="b2", detail="killed by signal 9")),
    ]
    with RecordingWriter(path) as writer:
        for key, sim_ns, message in rows:
            writer.add(key, sim_ns, 1000 + sim_ns, codec.encode(message))


@pytest.fixture
def syn(tmp_path) -> RunView:
    synthetic(tmp_path / "syn.mcap")
    return RunView.open(tmp_path / "syn.mcap")


def test_faults_and_crashes_of_the_control_plane(syn):
    assert syn.faults() == [FaultRecord(0.1, "kill", "b2", "b2 killed at tick 1"), FaultRecord(0.1, "partition", "world", "")]
    assert [(c.verb, c.process) for c in syn.crashes()] == [("exited", "b2"), ("killed", "b2"), ("stalled", "r1")]
    assert syn.controls("stalled") == [ControlRecord(0.2, "stalled", "r1", "no done for tick 2")]
    assert [c.verb for c in syn.controls()] == ["exited", "fault", "fault", "killed", "stalled"]


def test_agents_alive_at_the_end_answered_the_final_tick(syn):
    assert syn.agents == {"b1": "beacon", "b1.1": "beacon", "b2": "beacon", "r1": "robot", "r2": "robot"}
    assert syn.final_tick == 2
    assert syn.alive_at_end() == {"b1", "b1.1", "r2"}


def test_events_states_and_decisions_of_a_synthetic_recording(syn):
    [event] = syn.events()
    assert (event.sim_s, event.agent, event.kind, event.data) == (0.1, "r2", "placed", {"id": "b1.1"})
    assert syn.events(agent="r1") == [] and syn.events(kind="placed") == [event]
    assert np.array_equal(syn.states("r2"), [[0.1, 0.1, 0.0, 0.0], [0.2, 0.2, 0.0, 0.0]])  # sorted by sim time
    assert np.array_equal(syn.covariances("r2")[:, 0, 0], [1, 2])
    assert syn.states("b1").shape == (1, 3) and syn.covariances("b1").shape == (1, 2, 2)
    assert np.allclose(syn.error("r2"), [[0.1, 0.1], [0.2, 0.3]])
    assert syn.decisions() == [Decision(1, "b1", "r2", 0, DELIVERED, 1, 1), Decision(1, "b2", "r2", 0, "loss"),
                               Decision(1, "r1", "r2", 0, "out_of_range")]
    assert syn.delivered_ratio() == pytest.approx(1 / 3) and syn.delivered_ratio(src="b1") == 1.0
    assert syn.scenario is None  # nothing attached
