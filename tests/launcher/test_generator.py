"""``swarm new`` and ``swarm run --beacons/--robots`` (launcher/generator.py): every option value
writes a scenario the loader accepts, with its agents where they belong; a representative subset
runs; 1000 agents load and run; same options same bytes; bad options exit 2 writing nothing."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

import beaconswarm.agents.scenario as scn
from beaconswarm.agents import polygon
from beaconswarm.launcher import generator
from beaconswarm.launcher.cli import main
from beaconswarm.launcher.errors import UsageError
from beaconswarm.launcher.testing import run as run_scenario
from beaconswarm.recordings import inspect

SWARM = Path(sys.executable).with_name("swarm")
#: A room with a pillar (JSON) and a T-shaped hall (TOML, no obstacles): the mission files.
ROOM = {"mission": [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]], "obstacles": [[[1.5, 1.0], [2.5, 1.0], [2.5, 2.0], [1.5, 2.0]]]}
HALL = [[0.0, 0.0], [3.0, 0.0], [3.0, 1.0], [2.0, 1.0], [2.0, 3.0], [1.0, 3.0], [1.0, 1.0], [0.0, 1.0]]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, str]:
    """The mission files the tests use: ``room.json`` (with an obstacle), ``hall.toml``, plain
    ``hall.json`` (a bare polygon) and ``bowtie.json`` (edges that cross: not simple)."""
    folder = tmp_path_factory.mktemp("missions")
    (folder / "room.json").write_text(json.dumps(ROOM))
    (folder / "hall.toml").write_text("# a T-shaped hall\nmission = " + json.dumps(HALL) + "\n")
    (folder / "hall.json").write_text(json.dumps(HALL))
    (folder / "bowtie.json").write_text(json.dumps([[0, 0], [1, 1], [1, 0], [0, 1]]))
    return {name: str(folder / name) for name in ("room.json", "hall.toml", "hall.json", "bowtie.json")}


def write(options: generator.Options, path: Path) -> scn.Scenario:
    """Generate, write the commented TOML to ``path`` and load it back as ``swarm run`` would."""
    path.write_text(generator.render(generator.generate(options)))
    return scn.load(path)


def obstacles_of(s: scn.Scenario) -> list[np.ndarray]:
    return [np.asarray(o) for o in s.sensors.occluders]


def free(s: scn.Scenario, points: np.ndarray) -> np.ndarray:
    """Inside the mission and outside every obstacle: (P,) bool."""
    ok = scn.mission_contains(s, points)
    for o in obstacles_of(s):
        ok &= ~polygon.contains(o, points)
    return ok


def check(s: scn.Scenario, o: generator.Options) -> None:
    """What every generated scenario must hold, measured on the loaded scenario."""
    o = generator.resolve(o)
    beacons = np.asarray([b.position for b in s.beacons]).reshape(-1, 2)
    starts = np.asarray([r.pose[:2] for r in s.robots]).reshape(-1, 2)
    assert (len(beacons), len(starts)) == (o.beacons, o.robots)
    assert free(s, beacons).all() and free(s, starts).all()
    area = polygon.area(np.asarray(s.mission)) - sum(polygon.area(p) for p in obstacles_of(s))
    if len(beacons) and len(starts):
        # Never closer than the last relaxation step before none (CLEARANCE / 4 of the pitch).
        pitch = math.sqrt(area / len(beacons))
        assert cKDTree(beacons).query(starts)[0].min() >= generator.CLEARANCE * pitch / 4 - 1e-6
    assert all(r.localize == (o.beacons >= 3) or (s.coverage is not None and s.coverage.localization == "perfect")
               for r in s.robots)
    if len(beacons) >= 3:  # every point of the mission has 3 beacons within sensing range
        raster = polygon.sample(np.asarray(s.mission), 40)
        raster = raster[free(s, raster)]
        seen = cKDTree(beacons).query_ball_point(raster, s.sensors.range, return_length=True)
        assert seen.min() >= 3, (seen.min(), s.sensors.range)
        assert s.radio.range == s.sensors.range
    if len(beacons) >= 2:
        nearest = cKDTree(beacons).query(beacons, k=2)[0][:, 1]
        if o.layout == "triangle":  # a lattice: every beacon's nearest neighbour one side away
            assert nearest.min() >= 0.999 * np.median(nearest)
        elif o.layout == "jittered":  # +-0.3 pitch per axis: never closer than 0.4 pitch
            assert nearest.min() >= 0.39 * np.median(nearest)
    for r in s.robots:
        if o.paths == "waypoints":
            assert isinstance(r.path, scn.WaypointPath) and r.path.loop and len(r.path.points) == generator.WAYPOINTS
            assert free(s, np.asarray(r.path.points)).all()
        elif o.paths == "thesis":
            assert isinstance(r.path, scn.ThesisPath) and r.behaviour.__struct_config__.tag == "path_follower"
        else:
            assert r.behaviour.__struct_config__.tag == "coverage"
    assert (s.coverage is not None) == (o.paths == "coverage")
    assert (s.deployment is not None) == o.deployment
    if o.deployment:
        assert s.deployment.budget >= 1 and all(b.behaviour.__struct_config__.tag == "designer" for b in s.beacons)
    expected = {"ideal": "none", "lossy": "bernoulli", "bursty": "gilbert_elliott", "partitioned": "none"}[o.radio]
    assert scn.loss_model(s.radio.loss) == expected
    if o.radio == "partitioned":
        (part,) = s.radio.partitions
        west, east = part.groups
        assert abs(len(west) - len(east)) <= 1 and set(west) | set(east) == set(scn.agent_ids(s))
        x = {b.id: b.position[0] for b in s.beacons} | {r.id: r.pose[0] for r in s.robots}
        assert max(x[a] for a in west) <= min(x[a] for a in east)
        assert part.start == pytest.approx(s.duration / 3, abs=1e-6) and part.end == pytest.approx(2 * s.duration / 3, abs=1e-6)
    else:
        assert s.radio.partitions == ()


def grid() -> list[dict]:
    """Every layout x path kind x mission, the radio presets, sizes and --deployment cycling
    through them; and the corner cases of few beacons."""
    cases = []
    missions = ["square", "L", "corridor", "room.json", "hall.toml"]
    sizes = [None, 2.5, 8.0]
    for i, (layout, paths, mission) in enumerate(itertools.product(generator.LAYOUTS, generator.PATHS, missions)):
        case = {"beacons": 8 + i % 5, "robots": 1 + i % 3, "layout": layout, "paths": paths, "mission": mission,
                "radio": generator.RADIOS[i % 4], "deployment": i % 3 == 0, "seed": i}
        if mission in generator.MISSIONS:
            case["size"] = sizes[i % 3]
        cases.append(case)
    cases += [
        {"beacons": 0, "robots": 3},  # no beacons: robots do not localize
        {"beacons": 2, "robots": 2, "paths": "coverage", "mission": "L"},  # coverage on the truth
        {"beacons": 5, "robots": 0, "layout": "random"},
        {"beacons": 3, "robots": 1, "deployment": True, "coverage": True, "size": 1.0},
        {"beacons": 1, "robots": 0, "radio": "ideal"},
        {"beacons": 40, "robots": 10, "mission": "hall.json", "layout": "jittered", "radio": "partitioned"},
    ]
    return cases


@pytest.mark.parametrize("case", grid(), ids=lambda c: "-".join(f"{v}" for v in c.values()))
def test_every_option_value_writes_a_scenario_the_loader_accepts(case, files, tmp_path):
    case = {**case, "mission": files.get(case.get("mission", "square"), case.get("mission", "square"))}
    options = generator.Options(**case)
    s = write(options, tmp_path / "gen.toml")
    check(s, options)


def test_the_loaded_file_is_the_generated_scenario(files, tmp_path):
    for options in (generator.Options(beacons=7, robots=3, paths="waypoints", radio="partitioned", deployment=True),
                    generator.Options(beacons=6, robots=2, mission=files["room.json"], coverage=True, radio="bursty")):
        made = generator.generate(options)
        path = tmp_path / "gen.toml"
        path.write_text(generator.render(made))
        assert scn.load(path) == scn.validate(scn.with_behaviours(made.scenario))
        assert generator.scenario(options) == scn.load(path)  # what swarm run --beacons runs


#: One in-process run per option value (layouts, paths, missions, radios, --deployment, --coverage).
RUNS = [
    {"layout": "triangle", "paths": "thesis", "mission": "square", "radio": "lossy"},
    {"layout": "random", "paths": "waypoints", "mission": "L", "radio": "bursty", "deployment": True},
    {"layout": "jittered", "paths": "coverage", "mission": "corridor", "radio": "partitioned"},
    {"layout": "triangle", "paths": "waypoints", "mission": "room.json", "radio": "ideal", "coverage": False},
    {"layout": "random", "paths": "thesis", "mission": "hall.toml", "radio": "partitioned", "deployment": True},
    {"layout": "jittered", "coverage": True, "mission": "room.json", "radio": "lossy"},
]


@pytest.mark.parametrize("case", RUNS, ids=lambda c: "-".join(f"{v}" for v in c.values()))
def test_a_generated_scenario_runs(case, files, tmp_path):
    case = {**case, "mission": files.get(case["mission"], case["mission"])}
    options = generator.Options(beacons=6, robots=2, duration=0.5, seed=3, **case)
    path = tmp_path / "gen.toml"
    s = write(options, path)
    view = run_scenario(path, tmp_path / "run.mcap", inproc=True)
    assert view.result.completed_ticks == 5 and not view.result.problems()
    kinds = [a["kind"] for a in inspect.summarize(tmp_path / "run.mcap")["agents"]]
    assert kinds.count("robot") == 2
    # Deployment may place beacons within the run; the anchors are all there.
    assert kinds.count("beacon") == 6 + len(inspect.summarize(tmp_path / "run.mcap")["lifecycle"]["joined"])
    assert len(s.beacons) == 6


def test_a_thousand_agents(tmp_path, capsys):
    started = time.perf_counter()
    options = generator.Options(beacons=700, robots=300)
    made = generator.generate(options)
    text = generator.render(made)
    generated = time.perf_counter() - started
    path = tmp_path / "k.toml"
    path.write_text(text)
    s = scn.load(path)
    check(s, options)
    # The bench's density (one beacon per 0.25 m^2, range 1 m): a 13.3 m square, a range near 1 m.
    assert s.mission[2] == (13.3, 13.3) and 1.0 <= s.sensors.range <= 1.2
    pitch = math.sqrt(13.3**2 / 700)
    beacons = np.asarray([b.position for b in s.beacons])
    starts = np.asarray([r.pose[:2] for r in s.robots])
    assert cKDTree(beacons).query(starts)[0].min() >= generator.CLEARANCE * pitch - 1e-6  # no relaxation needed
    assert cKDTree(starts).query(starts, k=2)[0][:, 1].min() >= generator.CLEARANCE * math.sqrt(13.3**2 / 300) - 1e-6
    started = time.perf_counter()
    view = run_scenario(path, tmp_path / "k.mcap", inproc=True, duration=0.3)
    ran = time.perf_counter() - started
    kinds = [a["kind"] for a in inspect.summarize(tmp_path / "k.mcap")["agents"]]
    assert (kinds.count("beacon"), kinds.count("robot")) == (700, 300)
    assert view.result.completed_ticks == 3 and not view.result.problems()
    with capsys.disabled():
        print(f"\n1000 agents: generated and rendered in {generated:.2f} s ({len(text)} bytes), "
              f"3 ticks in one process in {ran:.2f} s")


def test_the_largest_swarm_the_bounds_admit_validates():
    options = generator.Options(beacons=3000, robots=1096)
    s = scn.validate(scn.with_behaviours(generator.generate(options).scenario))
    assert len(s.beacons) + len(s.robots) == scn.MAX_AGENTS


def test_same_options_same_bytes_another_seed_other_positions():
    for layout in generator.LAYOUTS:
        options = generator.Options(beacons=12, robots=4, layout=layout, paths="waypoints", seed=5)
        first = generator.render(generator.generate(options))
        assert generator.render(generator.generate(options)) == first
        other = generator.generate(generator.Options(beacons=12, robots=4, layout=layout, paths="waypoints", seed=6)).scenario
        again = generator.generate(options).scenario
        assert [r.pose for r in other.robots] != [r.pose for r in again.robots]
        assert [r.path.points for r in other.robots] != [r.path.points for r in again.robots]
        moved = [b.position for b in other.beacons] != [b.position for b in again.beacons]
        assert moved == (layout != "triangle")  # a lattice does not depend on the seed


def test_the_file_parses_as_toml_with_a_header_naming_the_options(tmp_path):
    argv = ["--beacons", "5", "--robots", "2", "--layout", "jittered", "--paths", "waypoints", "--mission", "L",
            "--size", "3", "--radio", "bursty", "--deployment", "--seed", "4", "--duration", "2", "--name", "mine"]
    assert main(["new", *argv, "-o", str(tmp_path / "a.toml")]) == 0
    text = (tmp_path / "a.toml").read_text()
    raw = tomllib.loads(text)
    assert raw["name"] == "mine" and len(raw["beacons"]) == 5 and raw["deployment"]["budget"] == 150
    header = [line for line in text.splitlines() if line.startswith("# Generated by: swarm new ")]
    assert len(header) == 1
    for named in ("--beacons 5", "--robots 2", "--layout jittered", "--paths waypoints", "--mission L", "--size 3.0",
                  "--radio bursty", "--deployment", "--seed 4", "--duration 2.0", "--name mine"):
        assert f" {named} " in f"{header[0]} ", named
    comments = [line for line in text.splitlines() if line.startswith("#")]
    for word in ("mission", "beacons", "Robots", "Bearing sensors", "Radio", "anchors", "Gilbert-Elliott"):
        assert any(word in line for line in comments), word
    assert max(len(line) for line in comments if not line.startswith("# Generated by:")) <= 100
    # The header's command writes the same bytes.
    command = header[0].removeprefix("# Generated by: swarm new ").split()
    assert main(["new", *command, "-o", str(tmp_path / "b.toml")]) == 0
    assert (tmp_path / "b.toml").read_bytes() == text.encode()


BAD = [
    (["--beacons", "-1"], "--beacons"),
    (["--robots", "-2"], "--robots"),
    (["--beacons", "0", "--robots", "0"], "--beacons/--robots"),
    (["--size", "0"], "--size"),
    (["--size", "-3"], "--size"),
    (["--size", "nan"], "--size"),
    (["--mission", "nowhere.json"], "--mission"),
    (["--mission", "bowtie.json"], "not a simple polygon"),
    (["--mission", "plan.txt"], "--mission"),
    (["--mission", "hall.json", "--size", "3"], "--size"),
    (["--beacons", "4000", "--robots", "100"], "--beacons/--robots"),
    (["--beacons", "4000", "--robots", "96", "--deployment"], "--beacons/--robots"),
    (["--beacons", "2", "--deployment"], "--deployment"),
    (["--robots", "0", "--coverage"], "--coverage"),
    (["--robots", "0", "--paths", "coverage"], "--paths coverage"),
    (["--coverage", "--paths", "thesis"], "--coverage"),
    (["--layout", "hexagonal"], "--layout"),
    (["--paths", "zigzag"], "--paths"),
    (["--radio", "noisy"], "--radio"),
    (["--beacons", "1", "--robots", "0", "--radio", "partitioned"], "--radio partitioned"),
    (["--name", "a/b"], "--name"),
    (["--name", "x" * 65], "--name"),
    (["--duration", "0.01"], "--duration"),
    (["--duration", "0"], "--duration"),
    (["--seed", "-1"], "--seed"),
    (["--beacons", "many"], "--beacons"),
]


@pytest.mark.parametrize("argv, named", BAD, ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_a_bad_option_exits_2_naming_it_and_writes_nothing(argv, named, files, tmp_path, capsys):
    argv = [files.get(a, a) for a in argv]
    out = tmp_path / "never.toml"
    try:
        code = main(["new", *argv, "-o", str(out)])
    except SystemExit as exc:  # argparse's own refusals (a type it cannot convert)
        code = exc.code
    assert code == 2
    assert named in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_an_existing_file_is_replaced_only_with_force(tmp_path, capsys):
    out = tmp_path / "gen.toml"
    out.write_text("mine")
    assert main(["new", "-o", str(out)]) == 2
    assert "--force" in capsys.readouterr().err and out.read_text() == "mine"
    assert main(["new", "-o", str(out), "--force"]) == 0
    assert scn.load(out).name == "square-b9-r3"
    assert main(["new"]) == 0  # stdout
    assert capsys.readouterr().out == out.read_text()


def test_the_module_raises_usage_errors():
    with pytest.raises(UsageError, match="--beacons"):
        generator.generate(generator.Options(beacons=-1))
    with pytest.raises(UsageError, match="--deployment"):
        generator.resolve(generator.Options(beacons=2, deployment=True))


def test_run_takes_a_file_or_generator_options_never_both_nor_neither(tmp_path, capsys):
    path = tmp_path / "gen.toml"
    assert main(["new", "--beacons", "4", "--robots", "1", "-o", str(path)]) == 0
    capsys.readouterr()
    for argv, named in ((["run"], "no scenario"), (["run", str(path), "--beacons", "4"], "not both"),
                        (["run", str(path), "--layout", "random"], "--layout"), (["run", "--robots", "-1"], "--robots")):
        assert main(argv) == 2
        assert named in capsys.readouterr().err


def test_run_with_generator_options_records_the_digest_of_new_then_run(tmp_path):
    options = ["--beacons", "6", "--robots", "2", "--duration", "0.5"]

    def swarm(*argv: str) -> str:
        result = subprocess.run([str(SWARM), *argv], capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert result.returncode == 0, result.stderr
        return result.stdout

    swarm("run", *options, "--inproc", "--out", str(tmp_path / "generated.mcap"))
    swarm("new", *options, "-o", str(tmp_path / "gen.toml"))
    swarm("run", str(tmp_path / "gen.toml"), "--inproc", "--out", str(tmp_path / "file.mcap"))
    digests = {swarm("inspect", "--digest", str(tmp_path / name)).strip() for name in ("generated.mcap", "file.mcap")}
    assert len(digests) == 1 and len(digests.pop()) == 64
    assert [a["kind"] for a in inspect.summarize(tmp_path / "generated.mcap")["agents"]].count("beacon") == 6
