"""`swarm demo`: the embedded scenario runs end to end with real processes and a real recording."""

import re
from pathlib import Path

from beaconswarm.agents import scenario as scn
from beaconswarm.launcher import scenarios
from beaconswarm.recordings import reader


def test_demo_runs_records_and_summarizes(swarm, tmp_path):
    out = tmp_path / "demo.mcap"
    result = swarm.run("demo", "--duration", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert f"recording: {out}" in result.stdout
    assert re.search(r"tick 20/20", result.stderr)  # progress reached the last tick
    demo = scenarios.demo()
    agents = set(scn.agent_ids(demo))
    hello, states, ticks = set(), {}, set()
    for key, sim_ns, _, message in reader.messages(out):
        kind = key.split("/")[2]
        if kind == "hello":
            hello.add(message.id)
        elif kind == "done" and message.state is not None:
            states.setdefault(message.state.id, []).append(message.state.tick)
        elif kind == "clock":
            ticks.add(message.tick)
            assert sim_ns == scn.tick_time_ns(demo, message.tick)
    assert agents | {"world", "launcher"} <= hello
    assert ticks == set(range(21))
    for robot in scn.agent_ids(demo, "robot"):
        assert states[robot] == list(range(21))  # one estimate per tick, in order
    for line in ("agents", "ticks", "real-time factor", "radio sent / delivered"):
        assert line in result.stdout
    # The run's summary and swarm inspect's give one figure each, under one definition.
    shown = swarm.run("inspect", str(out))
    assert re.search(rf"agents \(beacons \+ robots\)\s+{len(agents)}\n", result.stdout)
    assert re.search(r"ticks run\s+20 of 20\n", result.stdout)
    assert f"agents         {len(agents)} (beacons + robots: 4 + 2)" in shown.stdout
    assert "ticks          20 run (21 announced)" in shown.stdout


def test_demo_default_output_goes_to_out_folder(swarm, tmp_path):
    result = swarm.run("demo", "--duration", "0.5", "--seed", "5", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    expected = Path(tmp_path) / "out" / "demo-seed5.mcap"
    assert expected.is_file()
    assert "recording: out/demo-seed5.mcap" in result.stdout


def test_demo_over_an_existing_router(swarm, tmp_path):
    from beaconswarm.bus import session

    out = tmp_path / "connected.mcap"
    with session.router() as endpoint:
        result = swarm.run("demo", "--duration", "0.5", "--connect", endpoint, "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert any(r.key.endswith("/clock") for r in reader.records(out))
