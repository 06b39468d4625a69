"""Scenario files: shipped examples load, bad ones are refused naming file and key, paths."""

import math
import textwrap
from pathlib import Path

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from beaconswarm.agents import scenario as sc
from beaconswarm.agents.scenario import ScenarioError
from beaconswarm.launcher import scenarios as shipped
from beaconswarm.launcher.errors import UsageError

SCENARIOS = Path(shipped.__file__).parent

BASE = """\
name = "base"
seed = 3
dt = 0.1
duration = 2.0
mission = [[0, 0], [1, 0], [1, 1], [0, 1]]

[[beacons]]
id = "b1"
position = [0.65, 0.76]
variance = 0.0001

[[beacons]]
id = "b2"
position = [0.65, 0.24]

[[beacons]]
id = "b3"
position = [0.2, 0.5]

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.path]
kind = "thesis"

[[robots]]
id = "r2"
pose = [0.5, 0.5, 0.0]
[robots.path]
kind = "waypoints"
points = [[0.9, 0.9]]

[sensors]
fov = 3.0

[radio]
range = 0.8
latency = 1
[radio.loss]
model = "bernoulli"
p = 0.1

[[radio.partitions]]
start = 0.5
end = 1.0
groups = [["r1"], ["r2", "b1"]]
"""


def edit(old: str, new: str, text: str = BASE) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_base_is_valid_and_defaults_fill_the_rest(tmp_path):
    s = sc.load(write(tmp_path, BASE))
    assert s.robots[0].path == sc.ThesisPath()
    assert s.robots[1].speed_noise == 0.01 and s.sensors.bearing_var == 0.001
    assert s.sensors.range == math.inf and s.radio.duplicate == 0.0
    assert s.localization == sc.Localization(trigger=0.02, method="best")


BAD = [
    ("unknown top-level key", edit('seed = 3', 'seed = 3\ncolour = "blue"'), "colour", "unknown key"),
    ("unknown nested key", edit("p = 0.1", "p = 0.1\nq = 2"), "radio.loss.q", "unknown key"),
    ("unknown key in array table", edit('id = "b2"', 'id = "b2"\nheight = 1.0'), "beacons[1].height", "unknown key"),
    ("missing name", edit('name = "base"\n', ""), "name", "required"),
    ("missing loss p", edit("p = 0.1\n", ""), "radio.loss.p", "required"),
    ("wrong type", edit("dt = 0.1", 'dt = "fast"'), "dt", "Expected `float`, got `str`"),
    ("bool seed", edit("seed = 3", "seed = true"), "seed", "got `bool`"),
    ("short pose", edit("pose = [0.0, 0.0, 0.0]", "pose = [0.0, 0.0]"), "robots[0].pose", "length 3"),
    ("probability > 1", edit("p = 0.1", "p = 1.5"), "radio.loss.p", "<= 1.0"),
    ("negative duplicate", edit("latency = 1", "latency = 1\nduplicate = -0.1"), "radio.duplicate", ">= 0.0"),
    ("negative variance", edit("variance = 0.0001", "variance = -1.0"), "beacons[0].variance", ">= 0.0"),
    ("zero dt", edit("dt = 0.1", "dt = 0"), "dt", ">= 1e-06"),  # MIN_DT: time is integer ns
    ("negative duration", edit("duration = 2.0", "duration = -3"), "duration", "> 0.0"),
    ("duration under a tick", edit("duration = 2.0", "duration = 0.05"), "duration", "shorter than one tick"),
    ("negative latency", edit("latency = 1", "latency = -1"), "radio.latency", ">= 0"),
    ("fov too wide", edit("fov = 3.0", "fov = 7.0"), "sensors.fov", "<= 6.28"),
    ("fov zero", edit("fov = 3.0", "fov = 0.0"), "sensors.fov", "> 0.0"),
    ("nan", edit("position = [0.2, 0.5]", "position = [nan, 0.5]"), "beacons[2].position[0]", "finite"),
    ("infinite position", edit("position = [0.2, 0.5]", "position = [0.2, inf]"), "beacons[2].position[1]", "finite"),
    ("unknown loss model", edit('model = "bernoulli"', 'model = "bursty"'), "radio.loss.model", "gilbert_elliott"),
    ("unknown path kind", edit('kind = "thesis"', 'kind = "spiral"'), "robots[0].path.kind", "waypoints"),
    ("bad method", edit("[radio]", '[localization]\nmethod = "mean"\n\n[radio]'), "localization.method", "mean"),
    ("duplicate id", edit('id = "r2"', 'id = "b1"'), "robots[1].id", "duplicate agent id 'b1'"),
    ("invalid id", edit('id = "r1"', 'id = "r/1"'), "robots[0].id", "valid key chunk"),
    ("reserved id", edit('id = "r1"', 'id = "world"'), "robots[0].id", "reserved"),
    ("invalid name", edit('name = "base"', 'name = "my run"'), "name", "valid key chunk"),
    ("beacon outside", edit("position = [0.65, 0.24]", "position = [1.65, 0.24]"), "beacons[1].position", "outside"),
    ("robot outside", edit("pose = [0.5, 0.5, 0.0]", "pose = [0.5, -0.1, 0.0]"), "robots[1].pose", "outside"),
    ("waypoint outside", edit("points = [[0.9, 0.9]]", "points = [[0.9, 0.9], [2, 2]]"), "robots[1].path.points[1]", "outside"),
    ("no waypoints", edit("points = [[0.9, 0.9]]", "points = []"), "robots[1].path.points", "at least one"),
    ("two vertices", edit("mission = [[0, 0], [1, 0], [1, 1], [0, 1]]", "mission = [[0, 0], [1, 1]]"), "mission", "at least 3"),
    ("bow tie", edit("mission = [[0, 0], [1, 0], [1, 1], [0, 1]]", "mission = [[0, 0], [1, 1], [1, 0], [0, 1.5]]"), "mission", "not simple"),
    ("collinear", edit("mission = [[0, 0], [1, 0], [1, 1], [0, 1]]", "mission = [[0, 0], [1, 1], [2, 2]]"), "mission", "zero area"),
    ("too few beacons", edit('[[beacons]]\nid = "b3"\nposition = [0.2, 0.5]\n', ""), "beacons", "at least 3 beacons"),
    ("partition end before start", edit("end = 1.0", "end = 0.5"), "radio.partitions[0].end", "after start"),
    ("partition unknown id", edit('groups = [["r1"], ["r2", "b1"]]', 'groups = [["r9"], ["r2"]]'), "radio.partitions[0].groups[0][0]", "unknown agent id 'r9'"),
    ("partition id twice", edit('groups = [["r1"], ["r2", "b1"]]', 'groups = [["r1"], ["r2", "r1"]]'), "radio.partitions[0].groups[1][1]", "already in"),
    ("partition empty group", edit('groups = [["r1"], ["r2", "b1"]]', 'groups = [["r1"], []]'), "radio.partitions[0].groups[1]", "empty"),
]


@pytest.mark.parametrize("text, key, reason", [case[1:] for case in BAD], ids=[case[0] for case in BAD])
def test_bad_scenario_names_file_key_and_reason(tmp_path, text, key, reason):
    path = write(tmp_path, text, "bad_scenario.toml")
    with pytest.raises(ScenarioError) as caught:
        sc.load(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: {key}: "), message
    assert reason in message


def test_no_agents_is_refused(tmp_path):
    path = write(tmp_path, 'name = "empty"\n')
    with pytest.raises(ScenarioError, match=r"case\.toml: robots: scenario has no agents"):
        sc.load(path)


def test_beacons_only_need_no_robot(tmp_path):
    s = sc.load(write(tmp_path, 'name = "b"\n[[beacons]]\nid = "x"\nposition = [0.5, 0.5]\n'))
    assert sc.agent_ids(s) == ["x"] and sc.agent_ids(s, "robot") == []


def test_robot_without_localization_needs_no_beacons(tmp_path):
    s = sc.load(write(tmp_path, 'name = "r"\n[[robots]]\nid = "x"\npose = [0.5, 0.5, 0]\nlocalize = false\n'))
    assert sc.agent_ids(s, "robot") == ["x"]


def test_unreadable_inputs_name_the_file(tmp_path):
    for path, reason in [
        (tmp_path / "missing.toml", "no such scenario file"),
        (tmp_path, "is a directory"),
        (write(tmp_path, "name = \n", "syntax.toml"), "invalid TOML"),
        (write(tmp_path, "[radio\n", "syntax2.toml"), "invalid TOML"),
    ]:
        with pytest.raises(ScenarioError) as caught:
            sc.load(path)
        assert str(caught.value).startswith(f"{path}: ") and reason in str(caught.value)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b'name = "\xff"\n')
    with pytest.raises(ScenarioError, match="binary.toml: not UTF-8"):
        sc.load(binary)


# --------------------------------------------------------------------------- shipped examples


def test_every_shipped_example_loads_and_round_trips():
    names = shipped.examples()
    assert {"demo", "lossy", "thesis_trajectory"} <= set(names)
    assert names == sorted(p.stem for p in SCENARIOS.glob("*.toml"))
    for name in names:
        s = sc.load(SCENARIOS / f"{name}.toml")
        assert s == shipped.example(name) and s.name == name
        assert sc.loads(sc.to_toml_bytes(s)) == s
    with pytest.raises(UsageError, match="no shipped scenario 'nope'"):
        shipped.example("nope")


def test_demo_is_the_shipped_demo_toml_and_fits_its_brief():
    s = shipped.demo()
    assert s == sc.load(SCENARIOS / "demo.toml")
    assert s.mission == ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
    # Table 1: centre (0.5, 0.5), radius 0.3, angles pi/3, -pi/3, pi; plus at least one more.
    table1 = [(0.5 + 0.3 * math.cos(a), 0.5 + 0.3 * math.sin(a)) for a in (math.pi / 3, -math.pi / 3, math.pi)]
    positions = [b.position for b in s.beacons]
    for expected in table1:
        assert min(math.dist(expected, p) for p in positions) < 1e-12
    assert len(s.beacons) >= 4
    kinds = {type(r.path) for r in s.robots}
    assert len(s.robots) >= 2 and kinds == {sc.ThesisPath, sc.WaypointPath}
    thesis = next(r for r in s.robots if isinstance(r.path, sc.ThesisPath))
    assert thesis.pose == (0.0, 0.0, 0.0)
    assert s.dt == 0.1 and 10 <= s.duration <= 20 and sc.n_ticks(s) == round(s.duration / s.dt)
    loss = s.radio.loss
    if isinstance(loss, sc.Bernoulli):
        mean_loss = loss.p
    else:
        assert isinstance(loss, sc.GilbertElliott)
        bad = loss.p_gb / (loss.p_gb + loss.p_bg)
        mean_loss = bad * loss.loss_bad + (1 - bad) * loss.loss_good
    assert 0 < mean_loss <= 0.2  # lossy, but modestly


# --------------------------------------------------------------------------- derived facts


def test_canonical_bytes_do_not_depend_on_formatting(tmp_path):
    explicit = sc.loads(sc.to_toml_bytes(sc.loads(BASE)))
    shuffled = edit("seed = 3\ndt = 0.1\n", "dt = 1e-1\nseed = 3\n")
    shuffled = edit("[[beacons]]", '[localization]\nmethod = "best"\n\n[[beacons]]', shuffled)
    assert sc.to_toml_bytes(sc.loads(shuffled)) == sc.to_toml_bytes(explicit)
    assert sc.to_toml_bytes(sc.loads(edit("seed = 3", "seed = 4"))) != sc.to_toml_bytes(explicit)
    assert b"range = inf" in sc.to_toml_bytes(explicit)  # sensors.range default


def test_overrides_n_ticks_and_ids():
    s = sc.loads(BASE)
    assert sc.n_ticks(s) == 20 and sc.tick_time_ns(s, 3) == 300_000_000
    t = sc.with_overrides(s, seed=99, duration=0.25)
    assert (t.seed, t.duration, sc.n_ticks(t)) == (99, 0.25, 3)
    assert sc.with_overrides(s) == s
    for bad in ({"duration": 0.0}, {"duration": math.nan}, {"seed": -1}, {"duration": 0.01}):
        with pytest.raises(ScenarioError):
            sc.with_overrides(s, **bad)
    assert sc.agent_ids(s) == ["b1", "b2", "b3", "r1", "r2"]
    assert sc.agent_ids(s, "beacon") == ["b1", "b2", "b3"] and sc.agent_ids(s, "robot") == ["r1", "r2"]
    meta = sc.describe(s)
    assert meta["scenario"] == "base" and meta["seed"] == "3" and meta["loss_model"] == "bernoulli"
    assert all(isinstance(v, str) for v in meta.values())


def test_structs_are_frozen():
    s = shipped.demo()
    with pytest.raises(AttributeError):
        s.seed = 1
    assert hash(s) == hash(shipped.demo())
    assert sc.with_behaviours(msgspec.convert(msgspec.to_builtins(s), sc.Scenario)) == s


def test_mission_contains_is_boundary_inclusive_and_handles_concave_polygons():
    s = sc.Scenario(name="concave", mission=((0, 0), (1, 0), (1, 1), (0.5, 0.3), (0, 1)))
    points = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.2], [0.5, 0.5], [0.97, 0.9], [1.0001, 0.5], [0.03, 0.9], [0.1, 0.9]])
    assert sc.mission_contains(s, points).tolist() == [True, True, True, False, True, False, True, False]


def test_the_module_docstring_example_is_a_valid_scenario():
    block = sc.schema.__doc__.split("looks like::")[1].split("Facts derived")[0]
    s = sc.loads(textwrap.dedent(block), "docstring")
    assert isinstance(s.radio.loss, sc.GilbertElliott) and len(s.radio.partitions) == 1
    assert sc.n_ticks(s) == 150 and sc.agent_ids(s, "robot") == ["r1", "r2"]


@settings(max_examples=60, deadline=None)
@given(
    positions=st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=3, max_size=6),
    variance=st.floats(0, 10),
    p=st.floats(0, 1),
    seed=st.integers(0, 2**63 - 1),
    dt=st.floats(1e-3, 1.0),
)
def test_canonical_bytes_round_trip_exactly(positions, variance, p, seed, dt):
    s = sc.Scenario(
        name="prop",
        seed=seed,
        dt=dt,
        duration=dt * 7,
        beacons=tuple(sc.Beacon(id=f"b{i}", position=xy, variance=variance) for i, xy in enumerate(positions)),
        radio=sc.Radio(loss=sc.Bernoulli(p=p)),
    )
    s = sc.with_behaviours(s)  # what loading does: every agent's behaviour resolved
    again = sc.loads(sc.to_toml_bytes(s))
    assert again == s and sc.to_toml_bytes(again) == sc.to_toml_bytes(s)


ROBOT = 'name = "x"\n[[robots]]\nid = "r"\npose = [0.5, 0.5, 0]\nlocalize = false\n'


@pytest.mark.parametrize("text, key, reason", [
    (ROBOT + 'body = "tank"\n', "robots[0].body", "unknown body model 'tank'"),
    (ROBOT + 'behaviour = {kind = "nope"}\n', "robots[0].behaviour.kind", "unknown behaviour 'nope' (known: "),
    (ROBOT + 'behaviour = {kind = "path_follower", drops = [-1]}\n', "robots[0].behaviour.drops[0]", ">= 0.0"),
    (ROBOT + 'behaviour = {kind = "path_follower", speed = 1}\n', "robots[0].behaviour.speed", "unknown key"),
    (ROBOT + 'behaviour = {every = 1}\n', "robots[0].behaviour.kind", "required key is missing"),
    (ROBOT + 'behaviour = "path_follower"\n', "robots[0].behaviour", "expected a table"),
    ('name = "x"\nplugins = ["no_such_module"]\n' + ROBOT.split("\n", 1)[1], "plugins", "cannot import plugin module 'no_such_module'"),
    ('name = "x"\n[[beacons]]\nid = "b"\nposition = [0.5, 0.5]\nbehaviour = {kind = "path_follower"}\n',
     "beacons[0].behaviour.kind", "is for robot agents, not a beacon"),
])
def test_bad_behaviour_tables_name_the_key(text, key, reason):
    with pytest.raises(ScenarioError) as caught:
        sc.loads(text, "b.toml")
    assert str(caught.value).startswith(f"b.toml: {key}: ") and reason in str(caught.value), str(caught.value)


def test_behaviours_resolve_to_their_params_and_defaults():
    s = sc.loads(ROBOT + '[robots.behaviour]\nkind = "path_follower"\ndrops = [1.5, 0.5]\n[[beacons]]\nid = "b"\nposition = [0.2, 0.2]\n')
    (robot,), (beacon,) = s.robots, s.beacons
    assert robot.behaviour.drops == (1.5, 0.5) and robot.body == "unicycle"
    assert beacon.behaviour.__struct_config__.tag == "position_server"
    assert sc.loads(sc.to_toml_bytes(s)) == s
