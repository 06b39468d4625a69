"""Scripted faults in the scenario: the ``--fault`` grammar, ``[[faults]]`` round trips, the
checks that refuse a fault before any process starts, and the tick arithmetic."""

from __future__ import annotations

import pytest

import beaconswarm.agents.scenario as scn
from beaconswarm.agents.scenario import faults
from beaconswarm.launcher import scenarios


@pytest.fixture(scope="module")
def demo() -> scn.Scenario:
    return scenarios.demo()


@pytest.mark.parametrize("spec, table", [
    ("kill:b2@5", {"kind": "kill", "agent": "b2", "at": 5}),
    ("hang:r1@3.5,wall=2", {"kind": "hang", "agent": "r1", "at": 3.5, "wall": 2}),
    ("displace:b1@6,by=[0.2, 0]", {"kind": "displace", "agent": "b1", "at": 6, "by": [0.2, 0]}),
    ("jam@4,center=[0.5,0.5],radius=0.3,duration=2",
     {"kind": "jam", "at": 4, "center": [0.5, 0.5], "radius": 0.3, "duration": 2}),
    ("corrupt@2,sender=b1,duration=1", {"kind": "corrupt", "at": 2, "sender": "b1", "duration": 1}),
    ('raise:r2@1,message="boom, twice"', {"kind": "raise", "agent": "r2", "at": 1, "message": "boom, twice"}),
    ("blind:r1@2,duration=1,sensor=bearings", {"kind": "blind", "agent": "r1", "at": 2, "duration": 1, "sensor": "bearings"}),
])
def test_the_grammar_gives_the_scenario_table(spec, table):
    assert faults.parse(spec) == table


@pytest.mark.parametrize("spec, message", [
    ("kill:b9@5", "--fault 'kill:b9@5': agent: unknown agent id 'b9'"),
    ("kill@5", "--fault 'kill@5': agent: required key is missing"),
    ("frob:b1@1", "--fault 'frob:b1@1': kind: unknown fault kind 'frob' (known: kill, restart"),
    ("kill:b1", "--fault 'kill:b1': expected KIND[:AGENT]@AT"),
    ("kill:b1@x", "--fault 'kill:b1@x': at: Expected `float`, got `str`"),
    ("kill:b1@1,at=2", "--fault 'kill:b1@1,at=2': at: given twice"),
    ("kill:b1@1,colour=2", "--fault 'kill:b1@1,colour=2': colour: unknown key"),
    ("kill:b1@0", "--fault 'kill:b1@0': at: Expected `float` > 0.0"),
    ("kill:b1@15", "--fault 'kill:b1@15': at: 15.0 s is not before the run ends (15.0 s)"),
    ("displace:r1@1,to=[0.5,0.5]", "agent: displace moves a beacon; 'r1' is a robot"),
    ("displace:b1@1", "displace needs exactly one of to = [x, y] or by = [dx, dy]"),
    ("displace:b1@1,to=[3,3]", "to: moves 'b1' to [3.0, 3.0], outside the mission polygon"),
    ("kidnap:b1@1,pose=[0.5,0.5,0]", "agent: kidnap is for a robot; 'b1' is a beacon"),
    ("kidnap:r1@1,pose=[-1,0.5,0]", "pose: [-1.0, 0.5] is outside the mission polygon"),
    ("blind:r1@1,duration=1,sensor=eyes", "sensor: unknown sensor 'eyes'"),
    ("slow:r1@1,duration=1,ms=0", "ms: Expected `float` > 0.0"),
    ("hang:r1@1,wall=601", "wall: Expected `float` <= 600.0"),
    ("corrupt@1,duration=1,receiver=zz", "receiver: unknown agent id 'zz'"),
    ("restart:r1@14.9,down=1", "down: the fresh process would join at tick 159, after the run ends"),
    ("jam@1,center=[0,0],radius=-1,duration=1", "radius: Expected `float` > 0.0"),
])
def test_a_bad_fault_is_refused_naming_the_spec_and_the_key(demo, spec, message):
    with pytest.raises(scn.ScenarioError) as exc:
        scn.with_faults(demo, [spec])
    assert message in str(exc.value)
    assert str(exc.value).startswith(f"--fault {spec!r}: ")


def test_a_bad_fault_in_a_file_names_the_file_and_the_entry(tmp_path, demo):
    path = tmp_path / "f.toml"
    text = scn.to_toml_bytes(demo).decode().replace("faults = []\n", "")
    text += '\n[[faults]]\nkind = "kill"\nat = 1.0\nagent = "nobody"\n'
    path.write_text(text)
    with pytest.raises(scn.ScenarioError, match=r"f\.toml: faults\[0\]\.agent: unknown agent id 'nobody'"):
        scn.load(path)
    path.write_text(text.replace('kind = "kill"', 'kind = "melt"'))
    with pytest.raises(scn.ScenarioError, match=r"f\.toml: faults\[0\]"):
        scn.load(path)


def test_faults_round_trip_through_the_canonical_toml(demo):
    specs = ["kill:b2@5", "restart:r1@4,down=0.5", "hang:r2@1,wall=0.5", "raise:r2@9", "displace:b1@6,by=[0.1,0]",
             "kidnap:r1@2,pose=[0.5,0.5,1]", "blind:r1@2,duration=1", "slip:r1@3,duration=2,bias=[0.1,0.02]",
             "jam@4,center=[0.5,0.5],radius=0.3,duration=2", "corrupt@2,sender=b1,duration=1", "slow:r2@1,duration=1,ms=5"]
    s = scn.with_faults(demo, specs)
    assert [type(f).__struct_config__.tag for f in s.faults] == [spec.split(":")[0].split("@")[0] for spec in specs]
    again = scn.loads(scn.to_toml_bytes(s))
    assert again.faults == s.faults
    # faults given on the command line come after the scenario's own
    more = scn.with_faults(s, ["kill:b3@1"])
    assert more.faults[:-1] == s.faults and more.faults[-1] == scn.KillFault(at=1.0, agent="b3")


def test_ticks_and_windows(demo):
    s = scn.with_faults(demo, ["kill:b2@0.05", "blind:r1@1.01,duration=0.3", "restart:r1@2,down=0", "restart:r2@2,down=0.25",
                               "slow:r1@3,duration=0.001,ms=1"])
    kill, blind, restart0, restart, slow = s.faults
    assert faults.fault_tick(s, kill) == 1  # at or after 0.05 s with dt = 0.1 s, never tick 0
    assert faults.fault_window(s, blind) == range(11, 14)  # [ceil(10.1), ceil(13.1))
    assert faults.rejoin_tick(s, restart0) == 21 and faults.rejoin_tick(s, restart) == 23
    assert faults.fault_window(s, slow) == range(30, 31)  # at least one tick
    assert faults.slowed(s, "r1") == {30: 0.001}
    t = scn.with_faults(demo, ["raise:r1@2", "raise:r1@5,message=again"])
    assert faults.raised(t, "r1") == {20: "injected fault", 50: "again"}
    assert faults.raised(t, "r1", from_tick=21) == {50: "again"}  # a restarted process does not throw the first again
