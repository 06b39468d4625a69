"""The clock and agent protocol on the in-process transport: fast, exact, no Zenoh.

The toy behaviour of ``tests/plugins/ping_pong.py`` is loaded as a scenario plug-in (copied
beside the scenario file, as a user would keep it), so every count below follows from its rules.
"""

from __future__ import annotations

import shutil
from collections import Counter
from pathlib import Path

import pytest

from beaconswarm.agents import scenario as sc
from beaconswarm.launcher.inproc import execute_inproc
from beaconswarm.recordings import inspect, reader
from beaconswarm.recordings.digest import digest

PLUGIN = Path(__file__).parents[1] / "plugins" / "ping_pong.py"

PING_PONG = """
name = "pingpong"
seed = 5
dt = 0.1
duration = 3.0
plugins = ["ping_pong"]

[[beacons]]
id = "p1"
position = [0.2, 0.2]
behaviour = {kind = "ping_pong", peer = "p2", every = 5}

[[beacons]]
id = "p2"
position = [0.8, 0.8]
behaviour = {kind = "ping_pong"}

[[beacons]]
id = "p3"
position = [0.2, 0.8]
behaviour = {kind = "ping_pong", peer = "p2", every = 4, leave_at = 8, bad_spawn_at = 4}
"""


def ping_pong_scenario(folder: Path) -> Path:
    shutil.copy(PLUGIN, folder / "ping_pong.py")
    path = folder / "pingpong.toml"
    path.write_text(PING_PONG)
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("pingpong")
    s = sc.load(ping_pong_scenario(folder))
    result = execute_inproc(s, folder / "pingpong.mcap")
    assert result.stopped == "completed" and result.completed_ticks == 30
    return Path(result.path)


def expected_ticks(path: Path) -> dict[str, set[int]]:
    out: dict[str, set[int]] = {}
    for d in reader.messages(path):
        if d.key.endswith("/clock"):
            for agent in d.message.expected:
                out.setdefault(agent, set()).add(d.message.tick)
    return out


def test_agents_are_woken_only_by_their_timers_and_their_radio(recording):
    woken = expected_ticks(recording)
    # p1: its timer every 5 ticks (0..30) and the pongs to its pings, decided two ticks later.
    assert woken["p1"] == set(range(0, 31, 5)) | {2, 7, 12, 17, 22, 27}
    # p3: timer at 0, 4, 8 (it leaves after 8), pongs at 2 and 6; the pong to its last ping finds it gone.
    assert woken["p3"] == {0, 2, 4, 6, 8}
    # p2 has no timer: its first tick, the pings (decided one tick after they are sent), the last tick.
    assert woken["p2"] == {0, 30} | {1, 6, 11, 16, 21, 26} | {1, 5, 9}


def test_every_ping_is_answered_and_every_message_counted(recording):
    bodies = Counter()
    for d in reader.messages(recording):
        kind = d.key.split("/")[2]
        if kind == "radio":
            bodies[(d.message.src, d.message.body.__struct_config__.tag)] += 1
    assert bodies == {("p1", "toy_ping"): 7, ("p3", "toy_ping"): 3, ("p2", "toy_pong"): 6 + 3}


def test_leave_and_refused_spawn_are_recorded_and_the_run_goes_on(recording):
    records = [(d.key.split("/", 2)[2], d.message) for d in reader.messages(recording)]
    leaves = [m for k, m in records if k.startswith("leave/")]
    assert [(m.id, m.tick, m.reason) for m in leaves] == [("p3", 8, "done")]
    refused = [m for k, m in records if k == "control/refused"]
    assert len(refused) == 1 and refused[0].process == "p3" and "outside the mission" in refused[0].detail
    assert not [k for k, _ in records if k in ("control/crashed", "control/stalled")]
    done = {(m.agent, m.tick) for k, m in records if k.startswith("done/")}
    assert ("p3", 8) in done and not [t for a, t in done if a == "p3" and t > 8]
    stats = {m.process for k, m in records if k.startswith("stats/")}
    assert stats == {"p1", "p2", "p3", "world", "launcher"}
    summary = inspect.summarize(recording)
    assert summary["lifecycle"] == {"joined": [], "left": [{"id": "p3", "tick": 8, "reason": "done"}]}
    assert summary["control_plane"]["published"] == summary["control_plane"]["recorded"] > 0


def test_same_scenario_and_seed_give_the_same_digest_in_process(tmp_path, recording):
    s = sc.load(ping_pong_scenario(tmp_path))
    again = execute_inproc(s, tmp_path / "again.mcap")
    assert digest(Path(again.path)) == digest(recording)


def test_spawned_beacon_joins_at_the_next_tick_where_the_robot_really_is(tmp_path):
    from beaconswarm.launcher import scenarios

    s = scenarios.example("drop")
    result = execute_inproc(s, tmp_path / "drop.mcap")
    assert result.joined == 1 and result.agents == 6
    records = [(d.key.split("/", 2)[2], d.sim_ns, d.message) for d in reader.messages(Path(result.path))]
    (join,) = [m for k, _, m in records if k.startswith("join/")]
    drop_tick = round(2.0 / s.dt)
    assert (join.id, join.parent, join.tick, join.kind) == ("r1.1", "r1", drop_tick + 1, "beacon")
    truth = {m.tick: m.poses["r1"] for k, _, m in records if k == "truths" and "r1" in m.poses}
    assert join.pose[:2] == truth[drop_tick + 1][:2]  # dropped where r1 really is, not where it thinks
    replies = [(ns, m) for k, ns, m in records if k.startswith("radio/r1.1/")]
    assert replies and min(ns for ns, _ in replies) > 2.0e9
    known = [m.state.known_beacons for k, _, m in records if k == "done/r2" and m.state is not None]
    assert max(known) == 4  # r2 learned the new beacon's position over the radio
